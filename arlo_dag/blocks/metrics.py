"""Metrics: :class:`DiscountedReward` and :class:`TDError` (the rolling time-series metric is in
:mod:`arlo_dag.blocks.time_series`; the :class:`~arlo_dag.engine.metric.Metric` base, the
``SomeSpecificMetric`` placeholder and the evaluation stage in :mod:`arlo_dag.engine.metric`).

Every metric declares ``requires_dataset`` / ``requires_env`` (checked against input loaders and
pipelines before work), sets ``eval_mean`` / ``eval_var`` (and ``single_episode_evals``) when it
evaluates, and says which of two evaluations is better with :meth:`Metric.which_one_is_better`.
"""

import warnings
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from joblib import Parallel, delayed

from arlo_dag.core.errors import ArloTypeError, ArloValueError, StageError
from arlo_dag.core.seeding import spawn_seeds
from arlo_dag.engine.metric import Metric, _check_n
from arlo_dag.engine.output import BlockOutput
from arlo_dag.units.dataset import BaseDataSet, TabularDataSet
from arlo_dag.units.environment import as_env_spec, build_env
from arlo_dag.units.policy import Q_REGRESSOR_TYPES

__all__ = ["DiscountedReward", "TDError", "batch_actions", "BatchEvaluationWarning"]


class BatchEvaluationWarning(UserWarning):
    """Batch evaluation was asked of a policy without an approximator: non-batch mode is used."""



class DiscountedReward(Metric):
    """The average discounted return of a policy over ``n_episodes``.  Higher is better.

    Args:
        obj_name (str): name of the metric.
        n_episodes (int): episodes to evaluate (>= 1).
        env_dict_of_params (dict, None): members of the environment set only for evaluation
            (e.g. ``{'is_eval_phase': True}`` for LQG's controller noise).
        batch (bool, False): roll all episodes out in lock-step, one ``predict`` on every episode's
            state per step (needs a policy with an approximator; otherwise a warning and the
            non-batch mode).  Non-batch mode splits the episodes over ``n_jobs``.
        seeder (int, 2), and the other :class:`~arlo_dag.core.unit.AbstractUnit` arguments (``log_mode``,
            ``checkpoint_log_path``, ``verbosity``, ``n_jobs``, ``job_type``) by keyword, passed on as
            ``**unit_args``.

    Episode ``i`` always runs on an environment seeded from ``(seeder, i)``, so both modes see the
    same episodes.

    Raises:
        ArloValueError: ``n_episodes`` < 1, or ``env_dict_of_params`` not a dict.
    """

    requires_env = True

    def __init__(self, obj_name: str, n_episodes: int, env_dict_of_params: dict[str, Any] | None = None,
                 batch: bool = False, seeder: int = 2, **unit_args: Any) -> None:
        super().__init__(obj_name=obj_name, seeder=seeder, **unit_args)
        _check_n(n_episodes, "n_episodes", f"DiscountedReward '{obj_name}'")
        if env_dict_of_params is not None and not isinstance(env_dict_of_params, dict):
            raise ArloValueError(f"DiscountedReward '{obj_name}': 'env_dict_of_params' must be a dict or None.")
        self.n_episodes = int(n_episodes)
        self.env_dict_of_params = dict(env_dict_of_params or {})
        self.batch = bool(batch)

    def config(self) -> dict[str, Any]:
        return {"n_episodes": self.n_episodes, "env_dict_of_params": self.env_dict_of_params, "batch": self.batch}

    # -- environments -------------------------------------------------------------------------------------
    def _make_env(self, env, seed):
        new = build_env(env, seed)
        if self.env_dict_of_params:
            new.set_params(dict(self.env_dict_of_params))
        return new

    # -- evaluation ---------------------------------------------------------------------------------------
    def evaluate(self, block_res: Any, block: Any = None, train_data: BaseDataSet | None = None,
                 env: Any = None) -> float:
        """Evaluate the policy in ``block_res`` on ``env`` (default: ``block_res.env``).

        Returns:
            float: the mean discounted return; ``eval_var`` and ``single_episode_evals`` are set too.

        Raises:
            ArloTypeError: ``block_res`` is not a BlockOutput with a policy.
            ArloValueError: there is no environment.
        """
        if not isinstance(block_res, BlockOutput) or block_res.policy is None:
            raise ArloTypeError(f"DiscountedReward '{self.obj_name}': 'block_res' must be a BlockOutput with a policy.")
        env = env if env is not None else block_res.env
        if env is None:
            raise ArloValueError(f"DiscountedReward '{self.obj_name}' needs an environment.")
        env = as_env_spec(env)
        returns = self.episode_returns(block_res.policy, env, batch=self.batch, n_jobs=self.n_jobs)
        self.single_episode_evals = returns.tolist()
        self.eval_mean = float(np.mean(returns))
        self.eval_var = float(np.var(returns))
        return self.eval_mean

    def episode_returns(self, policy: Any, env: Any, batch: bool | None = None,
                        n_jobs: int | None = None) -> np.ndarray:
        """The discounted return of each of the ``n_episodes`` episodes (a float array).

        Args:
            policy (BasePolicy): the policy; batch mode needs ``policy.approximator``.
            env (EnvSpec or BaseEnvironment): the environment.
            batch (bool, None): default ``self.batch``; without an approximator a
                :class:`BatchEvaluationWarning` is issued and non-batch mode used.
            n_jobs (int, None): default ``self.n_jobs`` (non-batch mode only).
        """
        batch = self.batch if batch is None else batch
        n_jobs = self.n_jobs if n_jobs is None else n_jobs
        seeds = spawn_seeds(self.seeder, self.n_episodes)
        if batch and getattr(policy, "approximator", None) is None:
            msg = (f"DiscountedReward '{self.obj_name}': batch evaluation needs a policy with an approximator; "
                   f"'{getattr(policy, 'obj_name', policy)}' has none: using non-batch evaluation.")
            self.logger.warning(msg)
            warnings.warn(msg, BatchEvaluationWarning, stacklevel=3)
            batch = False
        if batch:
            returns = self._batch_eval(policy, env, seeds)
        else:
            returns = self._non_batch_eval(policy, env, seeds, n_jobs)
        returns = np.asarray(returns, dtype=float)
        if not np.all(np.isfinite(returns)):
            raise StageError(f"DiscountedReward '{self.obj_name}': an episode's return is NaN or inf (the policy or "
                             "the environment produced non-finite values).")
        return returns

    def _evaluate_some_episodes(self, policy, env, seeds):
        out = []
        for seed in seeds:
            e = self._make_env(env, seed)
            inner = getattr(policy, "policy", policy)
            if hasattr(inner, "set_local_prng"):
                inner.set_local_prng(seed)
            np.random.seed(seed % 2**32)  # MushroomRL policies draw from numpy's global generator
            out.append(_rollout(policy, e))
        return out

    def _non_batch_eval(self, policy, env, seeds, n_jobs=None):
        n_jobs = min(self.n_jobs if n_jobs is None else n_jobs, len(seeds))
        if n_jobs == 1:
            return self._evaluate_some_episodes(policy, env, seeds)
        chunks = [list(c) for c in np.array_split(np.array(seeds, dtype=object), n_jobs)]
        parts = Parallel(n_jobs=n_jobs, backend=self.backend)(
            delayed(self._evaluate_some_episodes)(policy, env, c) for c in chunks)
        return [r for part in parts for r in part]

    def _batch_eval(self, policy, env, seeds):
        envs = [self._make_env(env, s) for s in seeds]
        n = len(envs)
        gamma, horizon = envs[0].gamma, envs[0].horizon
        states = [np.asarray(e.reset()) for e in envs]
        returns, discount = np.zeros(n), np.ones(n)
        active = np.ones(n, dtype=bool)
        rng = np.random.default_rng(self.seeder)
        step_together(envs, states, lambda idx: batch_actions(policy, np.stack([states[i].ravel() for i in idx]), rng),
                      gamma, horizon, returns, discount, active)
        return returns.tolist()


def step_together(envs: list[Any], states: list[np.ndarray], act: Callable[[np.ndarray], Sequence[Any]], gamma: float,
                  horizon: float, returns: np.ndarray, discount: np.ndarray, active: np.ndarray,
                  dtype: Any = None) -> None:
    """Step many episodes in lockstep until each is absorbed or ``horizon`` steps have passed.

    Args:
        envs (list), states (list of arrays): the environments and their current states (updated in place).
        act (callable): ``act(idx)`` -> the actions of the still-active episodes ``idx`` (one batch per step).
        gamma (float), horizon (int): the discount and the episode length.
        returns, discount, active (arrays): per episode, updated in place.
        dtype (None or dtype): the dtype states are kept in (None: as the environment returns them).
    """
    for _ in range(int(horizon)):
        idx = np.flatnonzero(active)
        if idx.size == 0:
            break
        actions = act(idx)
        for j, i in enumerate(idx):
            state, reward, absorbing, _ = envs[i].step(actions[j])
            states[i] = np.asarray(state, dtype=dtype)
            returns[i] += discount[i] * reward
            discount[i] *= gamma
            if absorbing:
                active[i] = False


def batch_actions(policy: Any, states: np.ndarray, rng: np.random.Generator) -> list[np.ndarray]:
    """Greedy actions for many states with one ``predict`` call: the policy's
    :meth:`~arlo_dag.BasePolicy.greedy_actions` (argmax of the Q-values with random tie-breaking
    from ``rng`` for Q-regressor policies, the approximator's output for 'generic_regressor' ones).

    Raises:
        ArloTypeError: ``policy`` is not a :class:`~arlo_dag.BasePolicy` (has no ``greedy_actions``).
        ArloValueError: the policy has no approximator.
    """
    greedy = getattr(policy, "greedy_actions", None)
    if greedy is None:
        raise ArloTypeError(f"batch_actions: the policy must be a BasePolicy, got {type(policy).__name__}.")
    return greedy(states, rng)


def _rollout(policy, env):
    state = env.reset()
    total, discount = 0.0, 1.0
    for _ in range(int(env.horizon)):
        action = policy.draw_action(np.asarray(state))
        state, reward, absorbing, _ = env.step(action)
        total += discount * reward
        discount *= env.gamma
        if absorbing:
            break
    return total


class TDError(Metric):
    """The squared TD error of a Q-function on a dataset.  Smaller is better.

    For every transition ``delta = r + gamma * (1 - absorbing) * max_a' Q(s', a') - Q(s, a)``; each
    episode (split at the dataset's ``last`` flags, the last transition included) scores the mean
    of its ``delta**2``; the metric is the average over episodes (``eval_var`` their variance,
    ``single_episode_evals`` the per-episode values).  Vectorised: one ``predict`` on all states
    and one on all next states, so ``n_jobs`` has no effect.

    Only for 'action_regressor' / 'q_regressor' policies with an approximator (a Q-function).

    Args:
        obj_name (str), and the :class:`AbstractUnit` arguments.
    """

    requires_dataset = True
    requires_env = False
    higher_is_better = False

    def check_block(self, block: Any) -> None:
        """Raise before learning when ``block`` will output a policy without a Q-function.

        Raises:
            ArloValueError: ``block.regressor_type`` is 'generic_regressor'.
        """
        if getattr(block, "regressor_type", None) == "generic_regressor":
            raise ArloValueError(f"TDError '{self.obj_name}' needs a Q-function, but block '{block.obj_name}' has "
                                 "regressor_type 'generic_regressor'; use DiscountedReward.")

    def evaluate(self, block_res: Any, block: Any = None, train_data: BaseDataSet | None = None,
                 env: Any = None) -> float:
        """The mean per-episode squared TD error of ``block_res.policy`` on ``train_data``.

        Args:
            block_res (BlockOutput): with a Q-regressor policy.
            train_data (TabularDataSet, None): default ``block_res.train_data``.

        Raises:
            ArloTypeError: ``block_res`` is not a BlockOutput with a policy, or ``train_data`` is not a
                TabularDataSet.
            ArloValueError: no dataset, an empty one, or a policy without a Q-function
                ('generic_regressor' or no approximator).
        """

        if not isinstance(block_res, BlockOutput) or block_res.policy is None:
            raise ArloTypeError(f"TDError '{self.obj_name}': 'block_res' must be a BlockOutput with a policy.")
        data = train_data if train_data is not None else block_res.train_data
        if data is None:
            raise ArloValueError(f"TDError '{self.obj_name}' needs a dataset ('train_data').")
        if not isinstance(data, TabularDataSet):
            raise ArloTypeError(f"TDError '{self.obj_name}': 'train_data' must be a TabularDataSet, got "
                                f"{type(data).__name__}.")
        policy = block_res.policy
        if getattr(policy, "regressor_type", None) not in Q_REGRESSOR_TYPES:
            raise ArloValueError(f"TDError '{self.obj_name}': the policy's regressor_type is "
                                 f"{getattr(policy, 'regressor_type', None)!r}; TDError needs a Q-function "
                                 "('action_regressor' or 'q_regressor').")
        if getattr(policy, "approximator", None) is None:
            raise ArloValueError(f"TDError '{self.obj_name}': the policy has no approximator (no Q-function).")
        if len(data) == 0:
            raise ArloValueError(f"TDError '{self.obj_name}': the dataset is empty.")
        states, actions, rewards, next_states, absorbing, last = data.parse_data()
        n = len(rewards)
        if not hasattr(policy, "predict_q"):
            raise ArloTypeError(f"TDError '{self.obj_name}': the policy must be a BasePolicy, got "
                                f"{type(policy).__name__}.")
        q = policy.predict_q(states)
        q_next = policy.predict_q(next_states)
        a = np.asarray(actions).reshape(n, -1)[:, 0].astype(int)
        q_sa = q[np.arange(n), a]
        target = np.asarray(rewards, dtype=float) + data.gamma * (1.0 - np.asarray(absorbing, dtype=float)) * \
            q_next.max(axis=1)
        sq = (target - q_sa) ** 2
        ends = np.flatnonzero(np.asarray(last, dtype=bool))
        bounds = np.concatenate([[0], ends + 1]) if len(ends) else np.array([0])
        if bounds[-1] != n:
            bounds = np.concatenate([bounds, [n]])
        per_episode = np.array([sq[i:j].mean() for i, j in zip(bounds[:-1], bounds[1:]) if j > i])
        if not np.all(np.isfinite(per_episode)):
            raise StageError(f"TDError '{self.obj_name}': the Q-function predicts NaN or inf.")
        self.single_episode_evals = per_episode.tolist()
        self.eval_mean = float(per_episode.mean())
        self.eval_var = float(per_episode.var())
        return self.eval_mean
