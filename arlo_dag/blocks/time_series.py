"""The rolling time-series metric: :class:`TimeSeriesRollingAverageDiscountedReward`.

Inside a plan the metric is real nodes (see :meth:`TimeSeriesRollingAverageDiscountedReward.plan_nodes`):
for each window ``i``, ``window_i/env`` (the window's training and evaluation environments),
for offline blocks the data generation's nodes (``window_i/data``), the block's own nodes learning
afresh on the window (``window_i/learn``) and ``window_i`` (the evaluation of that policy on the
window's unseen steps); then one node averages the windows.  Each is cached like any stage, so a
rerun hits them all.
"""

import copy
from dataclasses import replace
from typing import Any

import numpy as np
from joblib import Parallel, delayed

from arlo_dag.blocks.kinds import DataGeneration
from arlo_dag.blocks.metrics import DiscountedReward
from arlo_dag.core.errors import ArloTypeError, ArloValueError, StageError
from arlo_dag.engine.dag import UPSTREAM, NodeSpec, PlanContext, Source, graft_specs, plan_of_specs
from arlo_dag.engine.executor import SerialExecutor
from arlo_dag.engine.metric import Metric, SomeSpecificMetric, _check_n
from arlo_dag.engine.output import BlockOutput, stage
from arlo_dag.units.dataset import BaseDataSet
from arlo_dag.units.environment import as_env_spec, build_env

__all__ = ["TimeSeriesRollingAverageDiscountedReward", "window_env_stage", "window_evaluation_stage",
           "rolling_average_stage", "TIME_STEP_MEMBERS"]

TIME_STEP_MEMBERS = ("min_time_step_for_time_series_evaluation", "max_time_step_for_time_series_evaluation")


def check_time_series_env(env: Any, owner: str) -> tuple[Any, Any, int]:
    """``(lower_bound, upper_bound, horizon)`` of ``env``'s time series.

    Raises:
        ArloValueError: ``env`` lacks one of :data:`TIME_STEP_MEMBERS` (the message names ``owner``).
    """
    built = build_env(env)
    missing = [m for m in TIME_STEP_MEMBERS if not hasattr(built, m)]
    if missing:
        raise ArloValueError(f"{owner}: environment '{getattr(built, 'obj_name', type(built).__name__)}' has no "
                             f"member(s) {missing}: it must bound the time step reset() starts from with "
                             f"{list(TIME_STEP_MEMBERS)}.")
    return getattr(built, TIME_STEP_MEMBERS[0]), getattr(built, TIME_STEP_MEMBERS[1]), int(built.horizon)


def window_bounds(idx: int, n_episodes_train: int, n_episodes_eval: int, lower_bound: int,
                  horizon: int) -> tuple[int, int, int, int]:
    """``(train_lb, train_ub, eval_lb, eval_ub)`` of rolling window ``idx``."""
    n_train = n_episodes_train + n_episodes_eval * idx
    return (lower_bound, lower_bound + horizon * n_train, 1 + lower_bound + horizon * n_train,
            1 + lower_bound + horizon * (n_train + n_episodes_eval))


def _bounded(spec, lower, upper):
    return spec.with_params(**{TIME_STEP_MEMBERS[0]: lower, TIME_STEP_MEMBERS[1]: upper})


@stage(version="1")
def window_env_stage(params: dict[str, Any], data: Any, env: Any, seed: int) -> BlockOutput:
    """Window ``params['window']``'s training environment (the output's ``env``) and, in ``extras``,
    its bounds and evaluation environment, from the environment entering the evaluation."""
    if env is None:
        raise ArloValueError(f"{params['owner']} needs an environment.")
    spec = as_env_spec(env)
    lower, _, horizon = check_time_series_env(spec, params["owner"])
    bounds = window_bounds(params["window"], params["n_episodes_train"], params["n_episodes_eval"], lower, horizon)
    return BlockOutput(obj_name=f"{params['owner_name']}_window_{params['window']}", env=_bounded(spec, *bounds[:2]),
                       extras={"bounds": bounds, "eval_env": _bounded(spec, *bounds[2:])})


@stage(version="1")
def window_evaluation_stage(params: dict[str, Any], data: Any, env: Any, seed: int) -> BlockOutput:
    """The discounted return of the window's learnt policy (``params['upstream']``) on the window's
    evaluation environment (from its ``window_env_stage`` input), with ``params['metric']``
    (a :class:`DiscountedReward`; in batch when the policy has an approximator)."""
    (window,) = params["inputs"].values()
    policy = params["upstream"].policy
    if policy is None:
        raise StageError(f"{params['owner']}: window {params['window']}'s block produced no policy.")
    metric = copy.deepcopy(params["metric"])
    batch = getattr(policy, "approximator", None) is not None
    returns = metric.episode_returns(policy, window.extras["eval_env"], batch=batch, n_jobs=1)
    return BlockOutput(obj_name=metric.obj_name, policy_eval={
        "eval_mean": float(np.mean(returns)), "eval_var": float(np.var(returns)), "per_episode": returns.tolist()},
        extras={"bounds": window.extras["bounds"]})


def _average(windows, owner):
    means = np.array([w.policy_eval["eval_mean"] for w in windows], dtype=float)
    if not np.all(np.isfinite(means)):
        raise StageError(f"{owner}: a window's evaluation is not finite ({means.tolist()}).")
    return {"eval_mean": float(means.mean()), "eval_var": float(means.var()), "per_episode": means.tolist()}


@stage(version="1")
def rolling_average_stage(params: dict[str, Any], data: Any, env: Any, seed: int) -> BlockOutput:
    """The rolling average over the windows' evaluations (``params['inputs']``, in window order)."""
    windows = list(params["inputs"].values())
    return BlockOutput(obj_name=f"{params['owner_name']}_evaluation", policy_eval=_average(windows, params["owner"]),
                       extras={"windows": [tuple(w.extras["bounds"]) for w in windows],
                               "window_vars": [w.policy_eval["eval_var"] for w in windows]})


class TimeSeriesRollingAverageDiscountedReward(Metric):
    """The average discounted return over rolling windows of a time series.  Higher is better.

    Window ``i`` (``i = 0 .. n_evaluations-1``) learns the block from scratch on the first
    ``n_train_i = n_episodes_train + i * n_episodes_eval`` episodes of the series — the environment's
    ``[min_time_step_for_time_series_evaluation, lb + horizon * n_train_i]`` — and evaluates it with
    :class:`DiscountedReward` (``n_episodes_eval`` episodes, ``env_dict_of_params``, batch when the
    policy has an approximator) on the unseen steps ``[1 + lb + horizon * n_train_i,
    1 + lb + horizon * (n_train_i + n_episodes_eval)]``, where ``lb`` is the environment's original
    ``min_time_step_for_time_series_evaluation``.  Online blocks learn on the environment
    (``n_episodes`` set to ``n_train_i``, ``n_episodes_per_fit`` to ``n_episodes_per_fit``, ``n_steps``
    and ``n_steps_per_fit`` to None when the block has them); offline blocks learn on a dataset drawn
    by ``data_gen_block`` from the training window.

    In a plan each window is nodes of its own (see :meth:`plan_nodes`); :meth:`evaluate` runs the
    same nodes without a cache, the windows in parallel over ``n_jobs`` (``job_type``).

    ``eval_mean`` is the mean of the windows' mean returns, ``eval_var`` their variance,
    ``single_episode_evals`` the windows' means and ``windows`` the bounds used.

    The environment must have the members ``min_time_step_for_time_series_evaluation`` and
    ``max_time_step_for_time_series_evaluation`` bounding the time step ``reset()`` starts from.

    Args:
        obj_name (str).
        n_episodes_train (int >= 1): episodes of the first training window.
        n_evaluations (int >= 1): number of rolling windows.
        n_episodes_eval (int >= 1): evaluation episodes per window (and the window's stride).
        n_episodes_per_fit (int, None): for online blocks (required for them).
        data_gen_block (DataGeneration, None): for offline blocks (required for them).
        env_dict_of_params (dict, None): as :class:`DiscountedReward`.
        batch (bool, False): kept for the reference's signature; as in the reference, each window is
            evaluated in batch whenever the learnt policy has an approximator.
        seeder (int, 2), and the other :class:`AbstractUnit` arguments (``log_mode``,
            ``checkpoint_log_path``, ``verbosity``, ``n_jobs``, ``job_type``) by keyword, passed on as
            ``**unit_args``.

    Raises:
        ArloValueError: a count < 1, ``env_dict_of_params`` not a dict.
        ArloTypeError: ``data_gen_block`` not a DataGeneration block.
    """

    requires_dataset = False
    requires_env = True
    requires_block = True

    def __init__(self, obj_name: str, n_episodes_train: int, n_evaluations: int, n_episodes_eval: int,
                 n_episodes_per_fit: int | None = None,
                 data_gen_block: DataGeneration | None = None, env_dict_of_params: dict[str, Any] | None = None,
                 batch: bool = False, seeder: int = 2, **unit_args: Any) -> None:
        super().__init__(obj_name=obj_name, seeder=seeder, **unit_args)
        owner = self._owner_text()
        self.n_episodes_train = _check_n(n_episodes_train, "n_episodes_train", owner)
        self.n_evaluations = _check_n(n_evaluations, "n_evaluations", owner)
        self.n_episodes_eval = _check_n(n_episodes_eval, "n_episodes_eval", owner)
        self.n_episodes_per_fit = None if n_episodes_per_fit is None else _check_n(
            n_episodes_per_fit, "n_episodes_per_fit", owner)
        if data_gen_block is not None and not isinstance(data_gen_block, DataGeneration):
            raise ArloTypeError(f"{owner}: 'data_gen_block' must be a DataGeneration block, got "
                                f"{type(data_gen_block).__name__}.")
        if env_dict_of_params is not None and not isinstance(env_dict_of_params, dict):
            raise ArloValueError(f"{owner}: 'env_dict_of_params' must be a dict or None.")
        self.data_gen_block = data_gen_block
        self.env_dict_of_params = dict(env_dict_of_params or {})
        self.batch = bool(batch)
        self.windows: list[tuple[Any, ...]] | None = None
        self.window_vars: list[Any] | None = None

    def _owner_text(self) -> str:
        return f"TimeSeriesRollingAverageDiscountedReward '{self.obj_name}'"

    def config(self) -> dict[str, Any]:
        return {"n_episodes_train": self.n_episodes_train, "n_evaluations": self.n_evaluations,
                "n_episodes_eval": self.n_episodes_eval, "n_episodes_per_fit": self.n_episodes_per_fit,
                "data_gen_block": self.data_gen_block, "env_dict_of_params": self.env_dict_of_params,
                "batch": self.batch}

    def check_block(self, block: Any) -> None:
        """Raise before learning when ``block`` cannot be evaluated by this metric.

        Raises:
            ArloValueError: no block, an offline block without ``data_gen_block``, or an online block
                without ``n_episodes_per_fit``.
        """
        owner = self._owner_text()
        if block is None:
            raise ArloValueError(f"{owner} relearns the block in each window: it needs 'block'.")
        if block.pipeline_type == "offline" and self.data_gen_block is None:
            raise ArloValueError(f"{owner}: block '{block.obj_name}' is offline: a 'data_gen_block' must draw its "
                                 "training data from the environment.")
        if block.pipeline_type == "online" and self.n_episodes_per_fit is None:
            raise ArloValueError(f"{owner}: block '{block.obj_name}' is online: 'n_episodes_per_fit' is needed.")

    def check_env(self, env: Any) -> tuple[Any, Any, int]:
        """Raise when ``env`` lacks the two time-step members; return its original bounds and horizon.

        Raises:
            ArloValueError: a member is missing.
        """
        return check_time_series_env(env, self._owner_text())

    def window_bounds(self, idx: int, lower_bound: int, horizon: int) -> tuple[int, int, int, int]:
        """``(train_lb, train_ub, eval_lb, eval_ub)`` of rolling window ``idx``."""
        return window_bounds(idx, self.n_episodes_train, self.n_episodes_eval, lower_bound, horizon)

    # -- nodes ----------------------------------------------------------------------------------------------
    def _window_block(self, block, idx, pipeline_type):
        """The block as window ``idx`` learns it: a copy with no metric of its own and, online, the window's
        episode counts."""
        local = copy.deepcopy(block).in_pipeline(pipeline_type)
        local.set_metric(SomeSpecificMetric(obj_name=f"{self.obj_name}_inner", verbosity=0))
        local.update_verbosity(min(self.verbosity, local.verbosity))
        if pipeline_type == "online":
            params = local.get_params()
            n_train = self.n_episodes_train + self.n_episodes_eval * idx
            for name, value in (("n_episodes", n_train), ("n_episodes_per_fit", self.n_episodes_per_fit),
                                ("n_steps", None), ("n_steps_per_fit", None)):
                if name in params:
                    params[name].current_actual_value = value
            local.set_params(params)
        return local

    def window_specs(self, idx: int, block: Any, pipeline_type: str) -> list[NodeSpec]:
        """The node specs of window ``idx`` (local names ``window_<idx>/...``; the last, ``window_<idx>``,
        is its evaluation)."""
        name = f"window_{idx}"
        specs = [NodeSpec(f"{name}/env", window_env_stage, {
            "window": idx, "n_episodes_train": self.n_episodes_train, "n_episodes_eval": self.n_episodes_eval,
            "owner": self._owner_text(), "owner_name": self.obj_name}, seed=self.seeder, owner=type(self),
            label=f"{type(self).__name__}({self.obj_name}/{name}/env)")]
        learn_from = f"{name}/env"
        if pipeline_type == "offline":
            gen = self.data_gen_block.in_pipeline("offline")  # type: ignore[union-attr]  # check_block: set offline
            drawn = graft_specs(gen.plan_nodes(PlanContext("offline", has_env=True)), f"{name}/data", learn_from)
            specs += [replace(s, label=s.label or f"{type(gen).__name__}({gen.obj_name}/{name})") for s in drawn]
            learn_from = f"{name}/data"
        local = self._window_block(block, idx, pipeline_type)
        ctx = PlanContext(pipeline_type, has_data=pipeline_type == "offline", has_env=True)
        learnt = graft_specs(local.plan_nodes(ctx), f"{name}/learn", learn_from)
        specs += [replace(s, label=s.label or f"{type(local).__name__}({local.obj_name}/{name})") for s in learnt]
        inner = DiscountedReward(obj_name=f"{self.obj_name}_window_{idx}", n_episodes=self.n_episodes_eval,
                                 env_dict_of_params=self.env_dict_of_params, seeder=self.seeder + idx, verbosity=0,
                                 n_jobs=1, job_type=self.job_type)
        specs.append(NodeSpec(name, window_evaluation_stage, {"metric": inner, "window": idx,
                                                              "owner": self._owner_text()},
                              seed=self.seeder + idx, upstream=f"{name}/learn", inputs=(f"{name}/env",),
                              owner=type(self), label=f"{type(self).__name__}({self.obj_name}/{name})",
                              inject_upstream=True))
        return specs

    def plan_nodes(self, ctx: PlanContext, block: Any = None) -> list[NodeSpec]:
        """The windows' nodes (:meth:`window_specs`, each reading the environment that enters the
        evaluation) and a last node averaging them into the evaluated output's ``policy_eval``."""
        self.check_block(block)
        specs = [s for i in range(self.n_evaluations) for s in self.window_specs(i, block, ctx.pipeline_type)]
        specs.append(NodeSpec("", rolling_average_stage, {"owner": self._owner_text(), "owner_name": self.obj_name},
                              seed=self.seeder, upstream=UPSTREAM,
                              inputs=tuple(f"window_{i}" for i in range(self.n_evaluations)), owner=type(self),
                              label=f"{type(self).__name__}({self.obj_name})", merge_into_upstream=True))
        return specs

    # -- direct evaluation ----------------------------------------------------------------------------------
    def evaluate(self, block_res: Any, block: Any = None, train_data: BaseDataSet | None = None,
                 env: Any = None) -> float:
        """Learn ``block`` afresh in each window and return the mean of the windows' returns.

        ``block_res`` only supplies the environment when ``env`` is None.  The windows' nodes run
        without a cache.

        Raises:
            ArloValueError: no block / environment, an environment without the time-step members,
                or the errors of :meth:`check_block`.
        """
        if block is not None:
            block = block.in_pipeline(block.pipeline_type)
        self.check_block(block)
        env = env if env is not None else getattr(block_res, "env", None)
        if env is None:
            raise ArloValueError(f"{self._owner_text()} needs an environment.")
        spec = as_env_spec(env)
        self.check_env(spec)
        source = Source(env=spec, key=None, unhashable_reason="a direct evaluate() runs without a cache")
        n_jobs = min(self.n_jobs, self.n_evaluations)

        def run_window(idx):
            plan = plan_of_specs(self, f"window_{idx}", self.window_specs(idx, block, block.pipeline_type), source)
            return SerialExecutor(progress=False).run(plan, None).output

        if n_jobs == 1:
            windows = [run_window(i) for i in range(self.n_evaluations)]
        else:
            windows = Parallel(n_jobs=n_jobs, backend=self.backend)(
                delayed(run_window)(i) for i in range(self.n_evaluations))
        result = _average(windows, self._owner_text())
        self.windows = [tuple(w.extras["bounds"]) for w in windows]
        self.window_vars = [w.policy_eval["eval_var"] for w in windows]
        self.single_episode_evals = result["per_episode"]
        self.eval_mean, self.eval_var = result["eval_mean"], result["eval_var"]
        return self.eval_mean
