"""MEPOL data generation: task-agnostic exploration by policy gradient on a k-NN estimate of
the state-visitation entropy (Mutti, Pratissoli, Restelli, arXiv 2007.04640), after the authors' code.

Each epoch collects ``num_traj`` trajectories of ``traj_len`` steps with the behavioural policy, fits
a k-NN model on the visited states and then takes off-policy gradient steps on the target policy.
The objective is the importance-weighted k-NN (Kozachenko-Leonenko) entropy estimate

    H = -sum_i (W_i / k) log(W_i / (V_i + eps) + eps) + log k - psi(k)

where ``W_i`` sums the self-normalised per-particle importance weights of the k neighbours of
particle i and ``V_i`` is the volume of the ball reaching its k-th neighbour.  Steps stop when the
k-NN estimate of KL(behavioural || target) exceeds ``kl_threshold`` (that step is undone, and with
backtracking the learning rate is divided by ``backtrack_coeff`` and the step retried) or after
``max_off_iters`` steps; the last target policy within the trust region becomes the behavioural one.

Then a dataset of ``n_samples`` transitions is collected with the learnt (stochastic) policy, in
parallel over ``n_jobs`` environments.  Box observation and action spaces only.

The pieces live in :mod:`stages.data.mepol_policy` (the Gaussian policy) and :mod:`stages.data.mepol_algorithm`
(:func:`run_mepol`); this module holds the stage and the block, and re-exports the public names.
"""

import numpy as np
from joblib import Parallel, delayed

from arlo_dag import BlockOutput, Capabilities, Categorical, DataGeneration, Integer, Real, stage
from arlo_dag.core.errors import ArloValueError
from arlo_dag.core.seeding import spawn_seeds
from arlo_dag.core.threads import one_torch_thread, use_one_torch_thread
from arlo_dag.units.environment import build_env

from .generation import dataset_from_env, generate_samples
from .mepol_algorithm import collect_particles, knn_entropy, run_mepol
from .mepol_policy import GaussianPolicy, MEPOLPolicy, torch_module

__all__ = ["DataGenerationMEPOL", "GaussianPolicy", "MEPOLPolicy", "mepol_stage", "run_mepol",
           "knn_entropy", "collect_particles"]


@stage(version="2")
def mepol_stage(params, data, env, seed):
    """Learn a maximum-entropy exploration policy with :func:`run_mepol`, then collect
    ``params['n_samples']`` transitions with it over ``block_n_jobs`` environments."""
    torch_module()  # imported, so that one_torch_thread() sets its thread count
    with one_torch_thread():
        state, history = run_mepol(env, params, seed)
    probe = build_env(env)
    low = np.broadcast_to(probe.action_space.low, probe.action_space.shape).astype(float).ravel()
    high = np.broadcast_to(probe.action_space.high, probe.action_space.shape).astype(float).ravel()
    policy = MEPOLPolicy(state, int(np.prod(probe.observation_space.shape)), len(low), params["hidden_sizes"],
                         params["activation"], low, high, seed=seed)
    n_samples, n_jobs = int(params["n_samples"]), max(1, int(params["block_n_jobs"]))
    sizes = [len(c) for c in np.array_split(np.arange(n_samples), n_jobs) if len(c)]
    seeds = spawn_seeds(seed + 7, len(sizes))
    jobs = [(n, s, MEPOLPolicy(state, policy.num_features, policy.action_dim, policy.hidden_sizes,
                               policy.activation, low, high, seed=s)) for n, s in zip(sizes, seeds)]
    if len(jobs) == 1:
        parts = [_extract(env, *jobs[0])]
    else:
        backend = "threading" if params["block_job_type"] == "thread" else "loky"
        parts = Parallel(n_jobs=len(jobs), backend=backend)(delayed(_extract)(env, n, s, p) for n, s, p in jobs)
    arrays = [np.concatenate([p[i] for p in parts]) for i in range(6)]
    dataset = dataset_from_env(env, arrays, f"{params['block_obj_name']}_dataset", seed)
    extras = {"mepol_history": history, "mepol_policy": policy}
    return BlockOutput(obj_name=params["block_obj_name"], train_data=dataset, env=env, extras=extras)


def _extract(env, n, seed, policy):
    use_one_torch_thread()  # a joblib worker of its own: one thread each
    return generate_samples(env, n, seed, policy=policy)


class DataGenerationMEPOL(DataGeneration):
    """Task-agnostic exploration data (arXiv 2007.04640).  Box observation and action spaces only.

    Args:
        eval_metric (Metric), obj_name (str), seeder (int, 2),
        algo_params (dict, None): flat dict of hyper-parameters; default (the reference's):
            ``n_samples`` 10000, ``train_steps`` 100, ``batch_size`` 5000,
            ``create_policy_learning_rate`` 0.00025, ``state_filter`` None (or a list of state
            indices the entropy is computed on), ``zero_mean_start`` 1, ``hidden_sizes`` [300, 300],
            ``activation`` torch.nn.ReLU, ``log_std_init`` -0.5, ``eps`` 1e-15, ``k`` 30,
            ``kl_threshold`` 0.1, ``max_off_iters`` 20, ``use_backtracking`` 1, ``backtrack_coeff`` 2,
            ``max_backtrack_try`` 10, ``learning_rate`` 1e-3, ``num_traj`` 20, ``traj_len`` 500,
            ``num_epochs`` 100, ``optimizer`` torch.optim.Adam, ``full_entropy_traj_scale`` 2.
        n_jobs (int, 1): the final dataset is collected in parallel over this many environments.

    Members:
        full_entropy_k (int, 4): neighbours of the 'full entropy' reported for the initial and final
            policies (``output.extras['mepol_history']``).  ``algo_params`` may also give it, as
            ARLO's code reads it there (``'full_entropy_k': Integer(...)``): that value is used then.

    Raises (in ``learn()``, before work):
        CapabilityError: a Discrete observation or action space.
        ArloValueError: no env, or a ``state_filter`` index outside the observation space.
    """

    capabilities = Capabilities(online=False, offline=True, discrete_actions=False, discrete_observations=False)
    stage_function = staticmethod(mepol_stage)

    def __init__(self, eval_metric, obj_name, seeder=2, algo_params=None, **unit_args):
        self.full_entropy_k = 4
        super().__init__(eval_metric=eval_metric, obj_name=obj_name, seeder=seeder, algo_params=algo_params,
                         **unit_args)

    # ARLO's code reads full_entropy_k from algo_params; here it is a member, which such a value sets
    extra_params = ("full_entropy_k",)

    def stage_settings(self):
        given = self.algo_params.get("full_entropy_k") if isinstance(self.algo_params, dict) else None
        value = self.full_entropy_k if given is None else given.current_actual_value
        return {**super().stage_settings(), "block_full_entropy_k": int(value)}

    def stage_params(self):
        """The stage's params; an ``algo_params['full_entropy_k']`` reaches it as ``block_full_entropy_k``."""
        params = super().stage_params()
        params.pop("full_entropy_k", None)
        return params

    def default_algo_params(self):
        torch = torch_module()
        n = self.obj_name

        def hp(cls, name, value, **kw):
            return cls(hp_name=name, current_actual_value=value, obj_name=f"{name}_{n}", **kw)

        return {
            "n_samples": hp(Integer, "n_samples", 10000, range_of_values=[1, 10**7]),
            "train_steps": hp(Integer, "train_steps", 100, range_of_values=[0, 10000]),
            "batch_size": hp(Integer, "batch_size", 5000, range_of_values=[1, 100000]),
            "create_policy_learning_rate": hp(Real, "create_policy_learning_rate", 0.00025,
                                              range_of_values=[1e-6, 1.0]),
            "state_filter": hp(Categorical, "state_filter", None),
            "zero_mean_start": hp(Categorical, "zero_mean_start", 1, possible_values=[0, 1]),
            "hidden_sizes": hp(Categorical, "hidden_sizes", [300, 300]),
            "activation": hp(Categorical, "activation", torch.nn.ReLU),
            "log_std_init": hp(Real, "log_std_init", -0.5, range_of_values=[-10.0, 2.0]),
            "eps": hp(Real, "eps", 1e-15, range_of_values=[0.0, 1e-3]),
            "k": hp(Integer, "k", 30, range_of_values=[1, 500]),
            "kl_threshold": hp(Real, "kl_threshold", 0.1, range_of_values=[1e-6, 10.0]),
            "max_off_iters": hp(Integer, "max_off_iters", 20, range_of_values=[1, 1000]),
            "use_backtracking": hp(Categorical, "use_backtracking", 1, possible_values=[0, 1]),
            "backtrack_coeff": hp(Real, "backtrack_coeff", 2.0, range_of_values=[1.0, 100.0]),
            "max_backtrack_try": hp(Integer, "max_backtrack_try", 10, range_of_values=[0, 100]),
            "learning_rate": hp(Real, "learning_rate", 1e-3, range_of_values=[1e-6, 1.0]),
            "num_traj": hp(Integer, "num_traj", 20, range_of_values=[1, 10000]),
            "traj_len": hp(Integer, "traj_len", 500, range_of_values=[1, 100000]),
            "num_epochs": hp(Integer, "num_epochs", 100, range_of_values=[0, 100000]),
            "optimizer": hp(Categorical, "optimizer", torch.optim.Adam),
            "full_entropy_traj_scale": hp(Integer, "full_entropy_traj_scale", 2, range_of_values=[1, 100]),
        }

    def check_inputs(self, train_data, env):
        super().check_inputs(train_data, env)
        values = {k: hp.current_actual_value for k, hp in self.algo_params.items()}
        if values["num_traj"] * values["traj_len"] <= values["k"]:
            raise ArloValueError(f"MEPOL block '{self.obj_name}': num_traj * traj_len must exceed k "
                                 f"({values['k']}) for the k-NN entropy estimate.")
        flt = values["state_filter"]
        if flt is not None:
            dim = int(np.prod(build_env(env).observation_space.shape))
            if not list(flt) or any(int(i) < 0 or int(i) >= dim for i in flt):
                raise ArloValueError(f"MEPOL block '{self.obj_name}': 'state_filter' {flt!r} must list state "
                                     f"indices in [0, {dim}).")
