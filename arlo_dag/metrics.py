"""Metrics (§24): the :class:`Metric` base, :class:`DiscountedReward`, :class:`SomeSpecificMetric`,
and the evaluation stage that runs a metric on a block's output inside the DAG.

Every metric declares ``requires_dataset`` / ``requires_env`` (checked against input loaders and
pipelines before work), sets ``eval_mean`` / ``eval_var`` (and ``single_episode_evals``) when it
evaluates, and says which of two evaluations is better with :meth:`Metric.which_one_is_better`.
"""

import numpy as np
from joblib import Parallel, delayed

from .block import BlockOutput, stage
from .environment import EnvSpec, as_env_spec, build_env
from .errors import ArloTypeError, ArloValueError
from .unit import AbstractUnit

__all__ = ["Metric", "DiscountedReward", "SomeSpecificMetric", "evaluation_stage"]


class Metric(AbstractUnit):
    """Base of every metric.

    Members:
        requires_dataset (bool), requires_env (bool): what :meth:`evaluate` needs.
        higher_is_better (bool): the direction tuners optimise.
        eval_mean, eval_var (float, None): the last evaluation.
    """

    requires_dataset = False
    requires_env = False
    higher_is_better = True

    def __init__(self, obj_name, seeder=2, log_mode="console", checkpoint_log_path=None, verbosity=3, n_jobs=1,
                 job_type="process"):
        super().__init__(obj_name=obj_name, seeder=seeder, log_mode=log_mode,
                         checkpoint_log_path=checkpoint_log_path, verbosity=verbosity, n_jobs=n_jobs,
                         job_type=job_type)
        self.eval_mean = None
        self.eval_var = None
        self.single_episode_evals = None

    def evaluate(self, block_res, block=None, train_data=None, env=None):
        """Evaluate ``block_res``; set ``eval_mean``/``eval_var`` and return ``eval_mean``."""
        raise NotImplementedError

    def which_one_is_better(self, block_1_eval, block_2_eval):
        """0 if the first evaluation is better (ties go to the first), else 1."""
        if self.higher_is_better:
            return 0 if block_1_eval >= block_2_eval else 1
        return 0 if block_1_eval <= block_2_eval else 1

    @property
    def direction(self):
        """'maximize' or 'minimize' (Optuna's words)."""
        return "maximize" if self.higher_is_better else "minimize"

    def config(self):
        """The settings that determine this metric's result (part of cache keys)."""
        return {}

    def __arlo_hash__(self):
        return {"class": type(self), "seeder": self.seeder, "config": self.config()}

    def check_inputs(self, train_data, env, what="metric"):
        """Raise before work when the inputs this metric needs are missing."""
        if self.requires_env and env is None:
            raise ArloValueError(f"Metric '{self.obj_name}' ({type(self).__name__}) needs an environment, but the "
                                 f"{what} has none.")
        if self.requires_dataset and train_data is None:
            raise ArloValueError(f"Metric '{self.obj_name}' ({type(self).__name__}) needs a dataset, but the "
                                 f"{what} has none.")


class SomeSpecificMetric(Metric):
    """A placeholder metric for blocks that need none (§24.5); evaluating with it is an error."""

    def evaluate(self, block_res, block=None, train_data=None, env=None):
        raise ArloValueError(f"'{self.obj_name}' is a SomeSpecificMetric placeholder: it cannot evaluate anything.")


def _episode_seeds(seed, n):
    return [int(s.generate_state(1)[0]) for s in np.random.SeedSequence(seed).spawn(n)]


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
        if isinstance(n_episodes, bool) or not isinstance(n_episodes, (int, np.integer)) or n_episodes < 1:
            raise ArloValueError(f"DiscountedReward '{obj_name}': 'n_episodes' must be an int >= 1, got {n_episodes!r}.")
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
        if not isinstance(env, EnvSpec):
            env = as_env_spec(env) if hasattr(env, "to_spec") else env
        seeds = _episode_seeds(self.seeder, self.n_episodes)
        policy = block_res.policy
        if self.batch and getattr(policy, "approximator", None) is None:
            self.logger.warning("batch evaluation needs a policy with an approximator: using non-batch evaluation.")
        if self.batch and getattr(policy, "approximator", None) is not None:
            returns = self._batch_eval(policy, env, seeds)
        else:
            returns = self._non_batch_eval(policy, env, seeds)
        returns = np.asarray(returns, dtype=float)
        self.single_episode_evals = returns.tolist()
        self.eval_mean = float(np.mean(returns))
        self.eval_var = float(np.var(returns))
        return self.eval_mean

    def _evaluate_some_episodes(self, policy, env, seeds):
        out = []
        for seed in seeds:
            e = self._make_env(env, seed)
            if hasattr(policy.policy, "set_local_prng"):
                policy.policy.set_local_prng(seed)
            out.append(_rollout(policy, e))
        return out

    def _non_batch_eval(self, policy, env, seeds):
        n_jobs = min(self.n_jobs, len(seeds))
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
            actions = batch_actions(policy, np.stack([states[i] for i in idx]), rng)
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
    Q-values with random tie-breaking; 'generic_regressor' policies return the approximator's output.
    """
    approx = policy.approximator
    if policy.regressor_type in ("action_regressor", "q_regressor"):
        q = np.asarray(approx.predict(states))
        q = q.reshape(len(states), -1)
        best = q.max(axis=1, keepdims=True)
        ties = np.isclose(q, best)
        choice = np.array([rng.choice(np.flatnonzero(t)) for t in ties])
        return [np.array([a]) for a in choice]
    out = np.asarray(approx.predict(states))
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


@stage(version="1")
def evaluation_stage(params, data, env, seed):
    """Evaluate the upstream block output with ``params['metric']`` (the DAG's evaluation node).

    ``params['upstream']`` is the output being evaluated; ``params['block']`` the block that made it
    (metrics such as the rolling time-series one relearn it).
    """
    import copy

    metric = copy.deepcopy(params["metric"])
    upstream = params["upstream"]
    metric.set_local_prng(seed)
    mean = metric.evaluate(block_res=upstream, block=params.get("block"), train_data=data, env=env)
    if mean is None or not np.isfinite(mean):
        from .errors import StageError

        raise StageError(f"Metric '{metric.obj_name}' returned a non-finite evaluation ({mean!r}).")
    evaluation = {"eval_mean": float(mean), "eval_var": float(metric.eval_var if metric.eval_var is not None else 0.0),
                  "per_episode": list(getattr(metric, "single_episode_evals", None) or [])}
    return BlockOutput(obj_name=f"{metric.obj_name}_evaluation", policy_eval=evaluation)
