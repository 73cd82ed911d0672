"""Common parts of the offline model generation blocks: :class:`ModelGenerationMushroomOffline`
and the helpers every offline stage uses (seeding, Q-approximator shapes, NaN checks, the output)."""

import copy

import numpy as np

from arlo_dag import BasePolicy, BlockOutput, Capabilities, Integer, ModelGeneration
from arlo_dag.core.errors import ArloTypeError, ArloValueError, StageError

__all__ = ["ModelGenerationMushroomOffline", "OFFLINE_REGRESSOR_TYPES", "seed_global_generators",
           "q_approximator_params", "check_finite_q", "check_finite_data", "start_q_stage", "q_policy_output"]

# The regressor types MushroomRL's batch TD algorithms (FQI, DoubleFQI, LSPI) work with: they need
# the Q-value of every action; a 'generic_regressor' cannot give it.
OFFLINE_REGRESSOR_TYPES = ("action_regressor", "q_regressor")

def seed_global_generators(seed):
    """MushroomRL draws from numpy's (and torch's) global generators: seed them for the stage."""
    np.random.seed(seed % 2**32)
    try:
        import torch

        torch.manual_seed(seed)
    except ImportError:  # pragma: no cover
        pass


def q_approximator_params(regressor_type, data, block_name):
    """MushroomRL ``Regressor`` shapes for a Q-function on ``data``'s spaces.

    Raises:
        ArloValueError: 'generic_regressor' (a Q-iteration needs Q-values for every action).
    """
    n_actions = int(data.action_space.n)
    input_shape = tuple(data.observation_space.shape)
    if regressor_type == "action_regressor":
        return {"input_shape": input_shape, "n_actions": n_actions, "output_shape": (1,)}
    if regressor_type == "q_regressor":
        return {"input_shape": input_shape, "n_actions": n_actions, "output_shape": (n_actions,)}
    raise ArloValueError(f"Block '{block_name}': regressor_type {regressor_type!r} cannot represent the Q-function "
                         "of every action; use 'action_regressor' or 'q_regressor'.")


def check_finite_q(approximator, states, algo, name):
    """Raise :class:`StageError` when the learnt Q-function predicts NaN or inf on ``states``."""
    check = np.asarray(approximator.predict(states[: min(len(states), 256)]), dtype=float)
    if not np.all(np.isfinite(check)):
        raise StageError(f"{algo} block '{name}' learnt a Q-function that predicts NaN or inf (check the rewards, "
                         "the regressor and its parameters).")


def check_finite_data(data, algo, name):
    """Raise :class:`StageError` before learning when the dataset holds NaN or inf."""
    for col, arr in zip(("states", "actions", "rewards", "next_states"), data.parse_data()[:4]):
        if not np.all(np.isfinite(np.asarray(arr, dtype=float))):
            raise StageError(f"{algo} block '{name}': the dataset's {col} hold NaN or inf; learning would produce "
                             "NaN.")


def start_q_stage(params, data, seed, algo):
    """The start of a Q-learning stage: seed the global generators (:func:`seed_global_generators`) and
    check the dataset (:func:`check_finite_data`); returns the block's name (``params['block_obj_name']``).

    Raises:
        StageError: NaN or inf in the dataset (``algo`` and the name in the message).
    """
    seed_global_generators(seed)
    name = params["block_obj_name"]
    check_finite_data(data, algo, name)
    return name


def q_policy_output(name, algo, regressor_type, policy, approximator, data, env):
    """The output of a Q-learning stage: a BasePolicy of ``policy`` and ``approximator``, once
    :func:`check_finite_q` has found the learnt Q-function finite on ``data``'s states.

    Raises:
        StageError: the Q-function predicts NaN or inf (``algo`` and ``name`` in the message).
    """
    check_finite_q(approximator, data.get_states(), algo, name)
    out_policy = BasePolicy(policy=policy, regressor_type=regressor_type, approximator=approximator,
                            obj_name=f"{name}_policy")
    return BlockOutput(obj_name=name, train_data=data, env=env, policy=out_policy)



class ModelGenerationMushroomOffline(ModelGeneration):
    """Common parts of the offline MushroomRL blocks.

    Args:
        eval_metric (Metric), obj_name (str), regressor_type (str, 'action_regressor'), seeder (int, 2),
        algo_params (dict, None): as :class:`arlo_dag.ModelGeneration`; the other unit arguments
            (``log_mode``, ``checkpoint_log_path``, ``verbosity``, ``n_jobs``, ``job_type``) by keyword.
        n_train_samples (Integer, None): used by the ``LoadDifferentSizeForEachBlock`` input loaders;
            default ``Integer(10000, range [100, 1000000])``.  It is part of :meth:`get_params`, so a
            tuner can tune it.
    """

    capabilities = Capabilities(online=False, offline=True, box_actions=False)
    supported_regressor_types = OFFLINE_REGRESSOR_TYPES

    def __init__(self, eval_metric, obj_name, regressor_type="action_regressor", n_train_samples=None, seeder=2,
                 algo_params=None, **unit_args):
        """Raises: ArloValueError on a ``regressor_type`` this algorithm cannot use ('generic_regressor'
        or an unknown one); ArloTypeError when ``n_train_samples`` is not an Integer."""
        if n_train_samples is None:
            n_train_samples = Integer(hp_name="n_train_samples", current_actual_value=10000,
                                      range_of_values=[100, 1000000], obj_name=f"n_train_samples_{obj_name}")
        if not isinstance(n_train_samples, Integer):
            raise ArloTypeError(f"Block '{obj_name}': 'n_train_samples' must be an Integer hyper-parameter.")
        self.n_train_samples = n_train_samples
        super().__init__(eval_metric=eval_metric, obj_name=obj_name, regressor_type=regressor_type, seeder=seeder,
                         algo_params=algo_params, **unit_args)
        self._check_regressor_type()

    def _check_regressor_type(self):
        if self.regressor_type not in self.supported_regressor_types:
            raise ArloValueError(f"Block '{self.obj_name}' ({type(self).__name__}): regressor_type "
                                 f"{self.regressor_type!r} is not supported; use one of "
                                 f"{self.supported_regressor_types} (the algorithm needs the Q-value of every "
                                 "action).")

    def check_inputs(self, train_data, env):
        """Besides the kind's checks: the regressor type, and the hyper-parameters every offline
        algorithm reads (``policy``; :attr:`positive_int_params`), before any work.

        Raises:
            ArloValueError: an unsupported ``regressor_type``; an iteration count below 1.
            ArloTypeError: a ``policy`` that is not a MushroomRL TD policy (EpsGreedy, Boltzmann...).
        """
        super().check_inputs(train_data, env)
        self._check_regressor_type()
        self._check_policy()
        for name in self.positive_int_params:
            self._check_positive_int(name)

    # the integer hyper-parameters that must be >= 1
    positive_int_params = ()

    def _value(self, name):
        hp = self.algo_params.get(name)
        return getattr(hp, "current_actual_value", hp)

    def _check_policy(self):
        from mushroom_rl.policy import TDPolicy

        policy = self._value("policy")
        if not isinstance(policy, TDPolicy):
            raise ArloTypeError(f"Block '{self.obj_name}' ({type(self).__name__}): hyper-parameter 'policy' must be a "
                                "MushroomRL TD policy object, e.g. EpsGreedy(epsilon=Parameter(value=0)), got "
                                f"{type(policy).__name__} {policy!r:.60}.")

    def _check_positive_int(self, name):
        value = self._value(name)
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
            raise ArloValueError(f"Block '{self.obj_name}' ({type(self).__name__}): hyper-parameter '{name}' must be "
                                 f"an int >= 1, got {value!r}.")

    def _hp(self, cls, name, value, **kw):
        """A default hyper-parameter ``cls`` named ``name`` with ``value``, owned by this block."""
        return cls(hp_name=name, current_actual_value=value, obj_name=f"{name}_{self.obj_name}", **kw)

    def get_params(self):
        return {**super().get_params(), "n_train_samples": copy.deepcopy(self.n_train_samples)}

    def set_params(self, new_params):
        new_params = dict(new_params)
        if "n_train_samples" in new_params:
            self.n_train_samples = copy.deepcopy(new_params.pop("n_train_samples"))
        return super().set_params(new_params)
