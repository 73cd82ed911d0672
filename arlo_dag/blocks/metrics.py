"""Metrics (§24): :class:`DiscountedReward`, :class:`TDError`,
:class:`TimeSeriesRollingAverageDiscountedReward`, :class:`SomeSpecificMetric`, and the evaluation
stage that runs a metric on a block's output inside the DAG.

Every metric declares ``requires_dataset`` / ``requires_env`` (checked against input loaders and
pipelines before work), sets ``eval_mean`` / ``eval_var`` (and ``single_episode_evals``) when it
evaluates, and says which of two evaluations is better with :meth:`Metric.which_one_is_better`.
"""

import copy
import warnings

import numpy as np
from joblib import Parallel, delayed

from arlo_dag.blocks.kinds import DataGeneration
from arlo_dag.core.errors import ArloTypeError, ArloValueError, StageError
from arlo_dag.core.seeding import spawn_seeds
from arlo_dag.engine.metric import Metric, SomeSpecificMetric, _check_n
from arlo_dag.engine.output import BlockOutput
from arlo_dag.units.dataset import TabularDataSet
from arlo_dag.units.environment import EnvSpec, as_env_spec, build_env
from arlo_dag.units.policy import Q_REGRESSOR_TYPES, greedy_from_q

__all__ = ["DiscountedReward", "TDError", "TimeSeriesRollingAverageDiscountedReward", "batch_actions",
           "BatchEvaluationWarning"]


class BatchEvaluationWarning(UserWarning):
    """Batch evaluation was asked of a policy without an approximator: non-batch mode is used."""


_episode_seeds = spawn_seeds


class DiscountedReward(Metric):
    """The average discounted return of a policy over ``n_episodes`` (§24.3).  Higher is better.

    Args:
        obj_name (str): name of the metric.
        n_episodes (int): episodes to evaluate (>= 1).
        env_dict_of_params (dict, None): members of the environment set only for evaluation
            (e.g. ``{'is_eval_phase': True}`` for LQG's controller noise).
        batch (bool, False): roll all episodes out in lock-step, one ``predict`` on every episode's
            state per step (needs a policy with an approximator; otherwise a warning and the
            non-batch mode).  Non-batch mode splits the episodes over ``n_jobs``.

    Episode ``i`` always runs on an environment seeded from ``(seeder, i)``, so both modes see the
    same episodes.

    Raises:
        ArloValueError: ``n_episodes`` < 1, or ``env_dict_of_params`` not a dict.
    """

    requires_env = True

    def __init__(self, obj_name, n_episodes, env_dict_of_params=None, batch=False, seeder=2, log_mode="console",
                 checkpoint_log_path=None, verbosity=3, n_jobs=1, job_type="process"):
        super().__init__(obj_name=obj_name, seeder=seeder, log_mode=log_mode,
                         checkpoint_log_path=checkpoint_log_path, verbosity=verbosity, n_jobs=n_jobs,
                         job_type=job_type)
        _check_n(n_episodes, "n_episodes", f"DiscountedReward '{obj_name}'")
        if env_dict_of_params is not None and not isinstance(env_dict_of_params, dict):
            raise ArloValueError(f"DiscountedReward '{obj_name}': 'env_dict_of_params' must be a dict or None.")
        self.n_episodes = int(n_episodes)
        self.env_dict_of_params = dict(env_dict_of_params or {})
        self.batch = bool(batch)

    def config(self):
        return {"n_episodes": self.n_episodes, "env_dict_of_params": self.env_dict_of_params, "batch": self.batch}

    # -- environments -------------------------------------------------------------------------------------
    def _make_env(self, env, seed):
        new = build_env(env, seed)
        if self.env_dict_of_params:
            new.set_params(dict(self.env_dict_of_params))
        return new

    # -- evaluation ---------------------------------------------------------------------------------------
    def evaluate(self, block_res, block=None, train_data=None, env=None):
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

    def episode_returns(self, policy, env, batch=None, n_jobs=None):
        """The discounted return of each of the ``n_episodes`` episodes (an array).

        Args:
            policy (BasePolicy): the policy; batch mode needs ``policy.approximator``.
            env (EnvSpec or BaseEnvironment): the environment.
            batch (bool, None): default ``self.batch``; without an approximator a
                :class:`BatchEvaluationWarning` is issued and non-batch mode used.
            n_jobs (int, None): default ``self.n_jobs`` (non-batch mode only).
        """
        batch = self.batch if batch is None else batch
        n_jobs = self.n_jobs if n_jobs is None else n_jobs
        seeds = _episode_seeds(self.seeder, self.n_episodes)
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
        for _ in range(int(horizon)):
            idx = np.flatnonzero(active)
            if idx.size == 0:
                break
            actions = batch_actions(policy, np.stack([states[i].ravel() for i in idx]), rng)
            for j, i in enumerate(idx):
                state, reward, absorbing, _ = envs[i].step(actions[j])
                states[i] = np.asarray(state)
                returns[i] += discount[i] * reward
                discount[i] *= gamma
                if absorbing:
                    active[i] = False
        return returns.tolist()


def batch_actions(policy, states, rng):
    """Greedy actions for many states with one ``predict`` call.

    Q-regressor policies ('action_regressor', 'q_regressor') take the argmax of the predicted
    Q-values with random tie-breaking (``rng``); 'generic_regressor' policies return the
    approximator's output (one row per state).

    Raises:
        ArloValueError: the policy has no approximator.
    """
    if hasattr(policy, "greedy_actions"):
        return policy.greedy_actions(states, rng)

    approx = getattr(policy, "approximator", None)
    if approx is None:
        raise ArloValueError("batch_actions: the policy has no approximator.")
    out = np.asarray(approx.predict(states))
    if policy.regressor_type in Q_REGRESSOR_TYPES:
        return [np.array([int(a)]) for a in greedy_from_q(out.reshape(len(states), -1), rng)]
    return list(out.reshape(len(states), -1))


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
    """The squared TD error of a Q-function on a dataset (§24.2).  Smaller is better.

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

    def check_block(self, block):
        """Raise before learning when ``block`` will output a policy without a Q-function.

        Raises:
            ArloValueError: ``block.regressor_type`` is 'generic_regressor'.
        """
        if getattr(block, "regressor_type", None) == "generic_regressor":
            raise ArloValueError(f"TDError '{self.obj_name}' needs a Q-function, but block '{block.obj_name}' has "
                                 "regressor_type 'generic_regressor'; use DiscountedReward.")

    def evaluate(self, block_res, block=None, train_data=None, env=None):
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
        q = _predict_q(policy, states)
        q_next = _predict_q(policy, next_states)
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


def _predict_q(policy, states):
    if hasattr(policy, "predict_q"):
        return policy.predict_q(states)
    states = np.asarray(states, dtype=float)
    return np.asarray(policy.approximator.predict(states), dtype=float).reshape(len(states), -1)


TIME_STEP_MEMBERS = ("min_time_step_for_time_series_evaluation", "max_time_step_for_time_series_evaluation")


class TimeSeriesRollingAverageDiscountedReward(Metric):
    """The average discounted return over rolling windows of a time series (§24.4).  Higher is better.

    Window ``i`` (``i = 0 .. n_evaluations-1``) learns the block from scratch on the first
    ``n_train_i = n_episodes_train + i * n_episodes_eval`` episodes of the series — the environment's
    ``[min_time_step_for_time_series_evaluation, lb + horizon * n_train_i]`` — and evaluates it with
    :class:`DiscountedReward` (``n_episodes_eval`` episodes, ``env_dict_of_params``, batch when the
    policy has an approximator) on the unseen steps ``[1 + lb + horizon * n_train_i,
    1 + lb + horizon * (n_train_i + n_episodes_eval)]``, where ``lb`` is the environment's original
    ``min_time_step_for_time_series_evaluation``.  Online blocks learn on the environment
    (``n_episodes`` set to ``n_train_i``, ``n_episodes_per_fit`` to ``n_episodes_per_fit``, ``n_steps``
    and ``n_steps_per_fit`` to None when the block has them); offline blocks learn on a dataset drawn
    by ``data_gen_block`` from the training window.  Windows run in parallel over ``n_jobs``
    (``job_type``); inner learning runs without a cache and the inner metric serially.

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
        (and the :class:`AbstractUnit` arguments)

    Raises:
        ArloValueError: a count < 1, ``env_dict_of_params`` not a dict.
        ArloTypeError: ``data_gen_block`` not a DataGeneration block.
    """

    requires_dataset = False
    requires_env = True
    requires_block = True

    def __init__(self, obj_name, n_episodes_train, n_evaluations, n_episodes_eval, n_episodes_per_fit=None,
                 data_gen_block=None, env_dict_of_params=None, batch=False, seeder=2, log_mode="console",
                 checkpoint_log_path=None, verbosity=3, n_jobs=1, job_type="process"):
        super().__init__(obj_name=obj_name, seeder=seeder, log_mode=log_mode,
                         checkpoint_log_path=checkpoint_log_path, verbosity=verbosity, n_jobs=n_jobs,
                         job_type=job_type)
        owner = f"TimeSeriesRollingAverageDiscountedReward '{obj_name}'"
        self.n_episodes_train = _check_n(n_episodes_train, "n_episodes_train", owner)
        self.n_evaluations = _check_n(n_evaluations, "n_evaluations", owner)
        self.n_episodes_eval = _check_n(n_episodes_eval, "n_episodes_eval", owner)
        self.n_episodes_per_fit = None if n_episodes_per_fit is None else _check_n(
            n_episodes_per_fit, "n_episodes_per_fit", owner)
        if data_gen_block is not None:

            if not isinstance(data_gen_block, DataGeneration):
                raise ArloTypeError(f"{owner}: 'data_gen_block' must be a DataGeneration block, got "
                                    f"{type(data_gen_block).__name__}.")
        if env_dict_of_params is not None and not isinstance(env_dict_of_params, dict):
            raise ArloValueError(f"{owner}: 'env_dict_of_params' must be a dict or None.")
        self.data_gen_block = data_gen_block
        self.env_dict_of_params = dict(env_dict_of_params or {})
        self.batch = bool(batch)
        self.windows = None

    def config(self):
        return {"n_episodes_train": self.n_episodes_train, "n_evaluations": self.n_evaluations,
                "n_episodes_eval": self.n_episodes_eval, "n_episodes_per_fit": self.n_episodes_per_fit,
                "data_gen_block": self.data_gen_block, "env_dict_of_params": self.env_dict_of_params,
                "batch": self.batch}

    def check_block(self, block):
        """Raise before learning when ``block`` cannot be evaluated by this metric.

        Raises:
            ArloValueError: no block, an offline block without ``data_gen_block``, or an online block
                without ``n_episodes_per_fit``.
        """
        owner = f"TimeSeriesRollingAverageDiscountedReward '{self.obj_name}'"
        if block is None:
            raise ArloValueError(f"{owner} relearns the block in each window: it needs 'block'.")
        if getattr(block, "pipeline_type", None) == "offline" and self.data_gen_block is None:
            raise ArloValueError(f"{owner}: block '{block.obj_name}' is offline: a 'data_gen_block' must draw its "
                                 "training data from the environment.")
        if getattr(block, "pipeline_type", None) == "online" and self.n_episodes_per_fit is None:
            raise ArloValueError(f"{owner}: block '{block.obj_name}' is online: 'n_episodes_per_fit' is needed.")

    def check_env(self, env):
        """Raise when ``env`` lacks the two time-step members; return its original bounds.

        Raises:
            ArloValueError: a member is missing.
        """
        built = build_env(env)
        missing = [m for m in TIME_STEP_MEMBERS if not hasattr(built, m)]
        if missing:
            raise ArloValueError(f"TimeSeriesRollingAverageDiscountedReward '{self.obj_name}': environment "
                                 f"'{getattr(built, 'obj_name', type(built).__name__)}' has no member(s) {missing}: "
                                 "it must bound the time step reset() starts from with "
                                 f"{list(TIME_STEP_MEMBERS)}.")
        return (getattr(built, TIME_STEP_MEMBERS[0]), getattr(built, TIME_STEP_MEMBERS[1]), int(built.horizon))

    def window_bounds(self, idx, lower_bound, horizon):
        """``(train_lb, train_ub, eval_lb, eval_ub)`` of rolling window ``idx``."""
        n_train = self.n_episodes_train + self.n_episodes_eval * idx
        return (lower_bound, lower_bound + horizon * n_train, 1 + lower_bound + horizon * n_train,
                1 + lower_bound + horizon * (n_train + self.n_episodes_eval))

    def evaluate(self, block_res, block=None, train_data=None, env=None):
        """Learn ``block`` afresh in each window and return the mean of the windows' returns.

        ``block_res`` only supplies the environment when ``env`` is None.

        Raises:
            ArloValueError: no block / environment, an environment without the time-step members,
                or the errors of :meth:`check_block`.
        """
        self.check_block(block)
        env = env if env is not None else getattr(block_res, "env", None)
        if env is None:
            raise ArloValueError(f"TimeSeriesRollingAverageDiscountedReward '{self.obj_name}' needs an environment.")
        spec = env if isinstance(env, EnvSpec) else as_env_spec(env)
        lower_bound, _, horizon = self.check_env(spec)
        windows = [self.window_bounds(i, lower_bound, horizon) for i in range(self.n_evaluations)]
        n_jobs = min(self.n_jobs, len(windows))
        if n_jobs == 1:
            results = [self._window_eval(block, i, w, spec) for i, w in enumerate(windows)]
        else:
            results = Parallel(n_jobs=n_jobs, backend=self.backend)(
                delayed(self._window_eval)(block, i, w, spec) for i, w in enumerate(windows))
        means = np.array([r[0] for r in results], dtype=float)
        self.windows = windows
        self.single_episode_evals = means.tolist()
        self.window_vars = [float(r[1]) for r in results]
        self.eval_mean = float(means.mean())
        self.eval_var = float(means.var())
        return self.eval_mean

    def _window_eval(self, block, idx, window, spec):
        train_lb, train_ub, eval_lb, eval_ub = window
        train_env = spec.with_params(**{TIME_STEP_MEMBERS[0]: train_lb, TIME_STEP_MEMBERS[1]: train_ub})
        eval_env = spec.with_params(**{TIME_STEP_MEMBERS[0]: eval_lb, TIME_STEP_MEMBERS[1]: eval_ub})
        local = copy.deepcopy(block)
        local.set_metric(SomeSpecificMetric(obj_name=f"{self.obj_name}_inner", verbosity=0))
        local.update_verbosity(min(self.verbosity, local.verbosity))
        n_train = self.n_episodes_train + self.n_episodes_eval * idx
        if local.pipeline_type == "offline":
            gen = copy.deepcopy(self.data_gen_block)
            gen.pre_learn_check(env=train_env)
            data = gen.learn(env=train_env, store=False).train_data
            res = local.learn(train_data=data, env=train_env, store=False)
        else:
            params = local.get_params()
            for name, value in (("n_episodes", n_train), ("n_episodes_per_fit", self.n_episodes_per_fit),
                                ("n_steps", None), ("n_steps_per_fit", None)):
                if name in params:
                    params[name].current_actual_value = value
            local.set_params(params)
            res = local.learn(env=train_env, store=False)
        inner = DiscountedReward(obj_name=f"{self.obj_name}_window_{idx}", n_episodes=self.n_episodes_eval,
                                 env_dict_of_params=self.env_dict_of_params, seeder=self.seeder + idx, verbosity=0,
                                 n_jobs=1, job_type=self.job_type)
        batch = getattr(res.policy, "approximator", None) is not None
        returns = inner.episode_returns(res.policy, eval_env, batch=batch, n_jobs=1)
        return float(np.mean(returns)), float(np.var(returns))
