"""Feature engineering blocks: a dataset and/or an environment enter, modified ones exit.

:class:`FeatureEngineeringRFS`, :class:`FeatureEngineeringFSCMI` and
:class:`FeatureEngineeringNystroemMap` fit their transformation once, on the entering dataset or,
when only an environment enters, on a dataset drawn from it by ``data_gen_block_for_env_wrap``.
The environment leaves as ``env.wrapped(<observation wrapper>, <fitted state>)``: an
:class:`arlo_dag.EnvSpec` recipe, so the wrapped environment rebuilds identically on any worker and
only *applies* the fitted transformation at each step.  One-dimensional observation spaces pass
through unchanged, as the reference says.
"""

import copy
from dataclasses import replace

import numpy as np

from arlo_dag import (
    BlockOutput,
    Capabilities,
    Categorical,
    DataGeneration,
    FeatureEngineering,
    Integer,
    Real,
    stage,
)
from arlo_dag.core.errors import ArloTypeError, ArloValueError
from arlo_dag.core.spaces import make_box
from arlo_dag.engine.dag import NodeSpec, graft_specs
from arlo_dag.engine.run import run_blocks
from arlo_dag.units.environment import env_info

from ..data.generation import DataGenerationRandomUniformPolicy
from ..data.preparation import identity_data_stage
from .selection import mixed_mutual_info_forward_fs, recursive_feature_selection
from .wrappers import NystroemObservationWrapper, SelectedStateFeaturesWrapper, nystroem_space

__all__ = ["FeatureEngineeringIdentity", "FeatureEngineeringFitted", "FeatureEngineeringRFS",
           "FeatureEngineeringFSCMI", "FeatureEngineeringNystroemMap", "SelectedStateFeaturesWrapper",
           "NystroemObservationWrapper", "rfs_stage", "fscmi_stage", "nystroem_stage"]


class FeatureEngineeringIdentity(FeatureEngineering):
    """Return the dataset and the environment as they are.  No parameters.

    Args:
        eval_metric (Metric), obj_name (str), seeder (int, 2), and the other unit arguments by keyword:
            see :class:`arlo_dag.FeatureEngineering` (its initialiser is this block's).

    Its stage is :func:`stages.data.preparation.identity_data_stage`, the one identity stage; a node's
    key names the block's class too, so its entries are never another block's.
    """

    capabilities = Capabilities(online=True, offline=True)
    is_parametrised = False
    stage_function = staticmethod(identity_data_stage)

    def _feature_engineer_env(self, old_env):
        return old_env

    def _feature_engineer_data(self, old_data):
        return old_data


# -- the common base -------------------------------------------------------------------------------------------
def _obs_dim(space):
    return int(np.prod(space.shape))


DATA_GEN_NODE = "data_gen"


def fitting_data(params, data, env, seed):
    """The dataset a block fits on: ``data`` when given, else the one its data-generation node drew
    from ``env`` (``params['inputs']['data_gen']``, see :meth:`FeatureEngineeringFitted.plan_nodes`).

    Raises:
        ArloValueError: neither is there (the stage was called outside a plan).
    """
    if data is not None:
        return data
    drawn = (params.get("inputs") or {}).get(DATA_GEN_NODE)
    if drawn is None or drawn.train_data is None:
        raise ArloValueError(f"Block '{params['block_obj_name']}': no dataset entered and no data-generation node "
                             "drew one from the environment; run the block with learn() or inside a pipeline.")
    return drawn.train_data


def select_states_in_data(data, selected):
    """A new dataset keeping only the ``selected`` state variables (states, next states, space)."""
    space = data.observation_space
    low = np.broadcast_to(space.low, space.shape).ravel()[selected]
    high = np.broadcast_to(space.high, space.shape).ravel()[selected]
    states = data.get_states().reshape(len(data), -1)[:, selected]
    next_states = data.get_next_states().reshape(len(data), -1)[:, selected]
    return data.copy_with(states=states, next_states=next_states, observation_space=make_box(low, high))


def selection_output(params, data, env, selected, extras):
    """The BlockOutput of a state selection: the selected data and/or the wrapped env spec.

    An empty selection is the reference's failure case: the inputs are returned unchanged.
    """
    name = params["block_obj_name"]
    if not selected:
        return BlockOutput(obj_name=name, train_data=data, env=env, extras={**extras, "selection_failed": True})
    new_data = select_states_in_data(data, selected) if data is not None else None
    new_env = None
    if env is not None:
        new_env = env.wrapped(SelectedStateFeaturesWrapper, selected_state_features=list(selected),
                              obj_name=f"{name}_wrapper")
    return BlockOutput(obj_name=name, train_data=new_data, env=new_env, extras=extras)


class FeatureEngineeringFitted(FeatureEngineering):
    """Common parts of the feature engineering blocks that fit a transformation.

    It works on a dataset, on an environment, or on both.  With a dataset it fits on that dataset;
    with only an environment, ``data_gen_block_for_env_wrap`` draws one first, as a node of its own
    (``'<i>:<obj_name>/data_gen'``, see :meth:`plan_nodes`): cached, and reused by every pipeline
    that draws the same data from the same environment.

    Args:
        eval_metric (Metric), obj_name (str), seeder (int, 2), algo_params (dict, None),
        data_gen_block_for_env_wrap (DataGeneration, None): draws the fitting dataset from an
            environment; default ``DataGenerationRandomUniformPolicy`` with 100000 samples (with this
            block's ``seeder``, ``n_jobs``, ``job_type`` and ``verbosity``).
        the other unit arguments (``log_mode``, ``checkpoint_log_path``, ``verbosity``, ``n_jobs``,
            ``job_type``) by keyword, passed on as ``**unit_args``.

    Raises:
        ArloTypeError: ``data_gen_block_for_env_wrap`` is not a DataGeneration block (at construction).
        CapabilityError: a Discrete observation space (in ``learn()``, before work).
    """

    capabilities = Capabilities(online=True, offline=True, discrete_observations=False)
    default_env_wrap_samples = 100000

    def __init__(self, eval_metric, obj_name, seeder=2, algo_params=None, data_gen_block_for_env_wrap=None,
                 **unit_args):
        super().__init__(eval_metric=eval_metric, obj_name=obj_name, seeder=seeder, algo_params=algo_params,
                         **unit_args)
        if data_gen_block_for_env_wrap is None:
            # the default block shares the seed and the parallel and verbosity settings (not the log ones)
            data_gen_block_for_env_wrap = DataGenerationRandomUniformPolicy(
                eval_metric=eval_metric, obj_name=f"{obj_name}_data_gen_for_env_wrap", seeder=self.seeder,
                n_jobs=self.n_jobs, job_type=self.job_type, verbosity=self.verbosity)
            hp = data_gen_block_for_env_wrap.get_params()
            hp["n_samples"] = hp["n_samples"].with_value(self.default_env_wrap_samples)
            data_gen_block_for_env_wrap.set_params(hp)
        if not isinstance(data_gen_block_for_env_wrap, DataGeneration):
            raise ArloTypeError(f"FeatureEngineering block '{obj_name}' ({type(self).__name__}): "
                                "'data_gen_block_for_env_wrap' must be a DataGeneration block, got "
                                f"{type(data_gen_block_for_env_wrap).__name__}.")
        self.data_gen_block_for_env_wrap = data_gen_block_for_env_wrap
        self.algo_params_upon_instantiation = copy.deepcopy(self.algo_params)

    def plan_nodes(self, ctx):
        """One node when a dataset reaches the block; else a data-generation node (the
        ``data_gen_block_for_env_wrap``'s own nodes, on the entering environment) and the feature
        node, which fits on that node's dataset (``params['inputs']['data_gen']``)."""
        if ctx.has_data:
            return super().plan_nodes(ctx)
        gen = self.data_gen_block_for_env_wrap.in_pipeline("offline")
        drawn = graft_specs(gen.plan_nodes(ctx.replace(pipeline_type="offline")), DATA_GEN_NODE)
        drawn = [replace(s, label=s.label or f"{type(gen).__name__}({gen.obj_name})") for s in drawn]
        return [*drawn, NodeSpec("", self.stage_function, self.stage_params(), seed=self.seeder,
                                 inputs=(DATA_GEN_NODE,))]

    def check_inputs(self, train_data, env):
        # Works on a dataset, on an environment or on both (learn() already refuses both None).
        if train_data is None and env is not None:
            if not isinstance(self.data_gen_block_for_env_wrap, DataGeneration):
                raise ArloTypeError(f"FeatureEngineering block '{self.obj_name}': 'data_gen_block_for_env_wrap' "
                                    "must be a DataGeneration block.")
            self.data_gen_block_for_env_wrap.pre_learn_check(env=env)

    def _fit_transform(self, train_data=None, env=None):
        """Fit on these inputs through the engine, without a cache: ``(new_data, new_env_spec, extras)``."""
        out = run_blocks([self], train_data=train_data, env=env, store=False).output
        return out.train_data, out.env, out.extras

    def _feature_engineer_data(self, old_data):
        return self._fit_transform(train_data=old_data)[0]

    def _feature_engineer_env(self, old_env):
        return self._fit_transform(env=old_env)[1]


def _passthrough_if_one_dimensional(params, data, env):
    space = data.observation_space if data is not None else env_info(env).observation_space
    if _obs_dim(space) <= 1:
        return BlockOutput(obj_name=params["block_obj_name"], train_data=data, env=env,
                           extras={"one_dimensional_passthrough": True})
    return None


# -- RFS -------------------------------------------------------------------------------------------------------
@stage(version="1")
def rfs_stage(params, data, env, seed):
    """Recursive feature selection of the state variables with ``params['feature_selector']``.

    Fits on ``data`` (or a dataset drawn from ``env``); returns the data with the selected state
    variables and/or the env wrapped by :class:`SelectedStateFeaturesWrapper`.  Action variables are
    never removed (a policy must still act on the whole action space); the important ones are
    reported in ``extras['selected_action_features']``.
    """
    same = _passthrough_if_one_dimensional(params, data, env)
    if same is not None:
        return same
    fit = fitting_data(params, data, env, seed)
    selector = copy.deepcopy(params["feature_selector"])
    if hasattr(selector, "get_params") and "random_state" in selector.get_params():
        if selector.get_params()["random_state"] is None:
            selector.set_params(random_state=int(seed) % 2**31)
    selected, selected_actions, n_fits = recursive_feature_selection(
        fit.get_states(), fit.get_actions(), fit.get_rewards(), fit.get_next_states(), selector,
        threshold=float(params["threshold"]), n_recursions=int(params["n_recursions"]))
    extras = {"selected_state_features": selected, "selected_action_features": selected_actions,
              "n_fits": n_fits}
    return selection_output(params, data, env, selected, extras)


class FeatureEngineeringRFS(FeatureEngineeringFitted):
    """Recursive feature selection: reward first, then the next values of the selected states.

    Args:
        algo_params (dict, None): ``threshold`` Real(0.1), ``n_recursions`` Integer(100),
            ``feature_selector`` Categorical(XGBRegressor(n_jobs=n_jobs, random_state=seeder)).
        data_gen_block_for_env_wrap (DataGeneration, None): see :class:`FeatureEngineeringFitted`.

    Discrete action spaces are accepted (their actions are features, never removed); Discrete
    observation spaces are refused with CapabilityError.
    """

    capabilities = Capabilities(online=True, offline=True, discrete_observations=False)
    stage_function = staticmethod(rfs_stage)

    def default_algo_params(self):
        from xgboost import XGBRegressor  # imported when the default is built, not with the library

        n = self.obj_name
        return {
            "threshold": Real(hp_name="threshold", current_actual_value=0.1, range_of_values=[0.0, 1.0],
                              obj_name=f"threshold_{n}"),
            "n_recursions": Integer(hp_name="n_recursions", current_actual_value=100, range_of_values=[1, 1000],
                                    obj_name=f"n_recursions_{n}"),
            "feature_selector": Categorical(hp_name="feature_selector",
                                            current_actual_value=XGBRegressor(n_jobs=self.n_jobs,
                                                                              random_state=self.seeder),
                                            obj_name=f"feature_selector_{n}"),
        }


# -- FSCMI -----------------------------------------------------------------------------------------------------
@stage(version="1")
def fscmi_stage(params, data, env, seed):
    """Forward selection of the state variables by conditional mutual information with the next
    state and the reward (mixed k-NN estimator); the state is selected as in :func:`rfs_stage`.
    The candidates of each step are scored over ``block_n_jobs`` processes."""
    same = _passthrough_if_one_dimensional(params, data, env)
    if same is not None:
        return same
    fit = fitting_data(params, data, env, seed)
    states = fit.get_states().reshape(len(fit), -1)
    target = np.column_stack([fit.get_next_states().reshape(len(fit), -1), fit.get_rewards()])
    order, scores = mixed_mutual_info_forward_fs(states, target, threshold=float(params["threshold"]),
                                                 k=int(params["k"]), n_jobs=max(1, int(params["block_n_jobs"])))
    extras = {"selected_state_features": sorted(order), "selection_order": order, "cmi_scores": scores}
    return selection_output(params, data, env, sorted(order), extras)


class FeatureEngineeringFSCMI(FeatureEngineeringFitted):
    """Forward feature selection by conditional mutual information (arXiv 1907.07384).

    Args:
        algo_params (dict, None): ``threshold`` Real(0.1, nats), ``k`` Integer(5).
        data_gen_block_for_env_wrap (DataGeneration, None): see :class:`FeatureEngineeringFitted`.

    Members:
        ordered_features (list, None): after a :meth:`learn` of the block or of a pipeline holding
            it, the selected state indices in the order they were selected (ARLO's member; also
            ``extras['selection_order']`` of the output).
            None before learning and for a one-dimensional observation space (passed through).

    Discrete observation spaces are refused with CapabilityError.
    """

    capabilities = Capabilities(online=True, offline=True, discrete_observations=False)
    stage_function = staticmethod(fscmi_stage)

    def __init__(self, *args, **kwargs):
        self.ordered_features = None
        super().__init__(*args, **kwargs)

    def take_output(self, output):
        """Set :attr:`ordered_features` from the output (after any run of the block: its learn(), a pipeline's)."""
        order = output.extras.get("selection_order")
        self.ordered_features = None if order is None else [int(i) for i in order]

    def default_algo_params(self):
        n = self.obj_name
        return {
            "threshold": Real(hp_name="threshold", current_actual_value=0.1, range_of_values=[-10.0, 10.0],
                              obj_name=f"threshold_{n}"),
            "k": Integer(hp_name="k", current_actual_value=5, range_of_values=[1, 100], obj_name=f"k_{n}"),
        }


# -- Nystroem --------------------------------------------------------------------------------------------------
@stage(version="1")
def nystroem_stage(params, data, env, seed):
    """Fit scikit-learn's ``Nystroem`` on the states (of ``data``, or drawn from ``env``) and map
    states and next states (or wrap the env with :class:`NystroemObservationWrapper`)."""
    from sklearn.kernel_approximation import Nystroem

    name = params["block_obj_name"]
    fit = fitting_data(params, data, env, seed)
    states = fit.get_states().reshape(len(fit), -1).astype(float)
    n_components = min(int(params["n_components"]), len(states))
    kwargs = {k: params[k] for k in ("kernel", "gamma", "coef0", "degree", "kernel_params") if k in params}
    random_state = params.get("random_state")
    nystroem = Nystroem(n_components=n_components, random_state=int(seed) if random_state is None else random_state,
                        n_jobs=params.get("n_jobs"), **kwargs).fit(states)
    extras = {"nystroem": nystroem}
    new_data, new_env = None, None
    if data is not None:
        new_data = data.copy_with(states=nystroem.transform(states),
                                  next_states=nystroem.transform(data.get_next_states().reshape(len(data), -1)),
                                  observation_space=nystroem_space(nystroem))
    if env is not None:
        new_env = env.wrapped(NystroemObservationWrapper, nystroem=nystroem, obj_name=f"{name}_wrapper")
    return BlockOutput(obj_name=name, train_data=new_data, env=new_env, extras=extras)


class FeatureEngineeringNystroemMap(FeatureEngineeringFitted):
    """An approximate kernel feature map of the state built on a subset of the data.

    Args:
        algo_params (dict, None): ``kernel`` Categorical('rbf'), ``gamma`` Real(0.1),
            ``n_components`` Integer(100), ``random_state`` Integer(seeder), ``n_jobs`` Integer(n_jobs)
            (scikit-learn ``Nystroem`` arguments; ``coef0``, ``degree`` and ``kernel_params`` may be
            added: every argument of ``Nystroem`` is taken, as ARLO's code passes them all).
        data_gen_block_for_env_wrap (DataGeneration, None): see :class:`FeatureEngineeringFitted`.

    Discrete observation spaces are refused with CapabilityError.  ``n_components`` is capped at
    the number of fitting samples.
    """

    capabilities = Capabilities(online=True, offline=True, discrete_observations=False)
    stage_function = staticmethod(nystroem_stage)
    extra_params = ("coef0", "degree", "kernel_params")  # optional Nystroem arguments

    def default_algo_params(self):
        n = self.obj_name
        return {
            "kernel": Categorical(hp_name="kernel", current_actual_value="rbf",
                                  possible_values=["rbf", "laplacian", "poly", "sigmoid", "cosine", "linear"],
                                  obj_name=f"kernel_{n}"),
            "gamma": Real(hp_name="gamma", current_actual_value=0.1, range_of_values=[1e-6, 100.0],
                          obj_name=f"gamma_{n}"),
            "n_components": Integer(hp_name="n_components", current_actual_value=100,
                                    range_of_values=[1, 100000], obj_name=f"n_components_{n}"),
            "random_state": Integer(hp_name="random_state", current_actual_value=self.seeder,
                                    obj_name=f"random_state_{n}"),
            "n_jobs": Integer(hp_name="n_jobs", current_actual_value=self.n_jobs, obj_name=f"n_jobs_{n}"),
        }

    def check_inputs(self, train_data, env):
        super().check_inputs(train_data, env)
        if "n_components" in self.algo_params and int(self.algo_params["n_components"].current_actual_value) < 1:
            raise ArloValueError(f"Block '{self.obj_name}': 'n_components' must be >= 1.")
