"""The work of bench_workloads.py's W1-W4 written directly on MushroomRL and scikit-learn (no arlo_dag).

These are the baselines the framework's overhead is measured against: data generated with MushroomRL's
``Core`` and a uniform random policy, FQI from ``mushroom_rl.algorithms.value`` with scikit-learn's
``ExtraTreesRegressor``, and the discounted return of a greedy policy computed by hand, either in
lock-step over all episodes with one ``predict`` per step (what arlo_dag's batch ``DiscountedReward``
does) or one episode and one state at a time (its loop mode).

Nothing here imports arlo_dag; W4 takes the environment object it is given (ARLO's LQG, from
``stages``: MushroomRL has none) and only deep-copies and seeds it.
"""

import copy

import numpy as np
from mushroom_rl.algorithms.value import FQI
from mushroom_rl.core import Agent, Core
from mushroom_rl.environments import CarOnHill
from mushroom_rl.policy import EpsGreedy, Policy
from mushroom_rl.utils.parameters import Parameter
from sklearn.ensemble import ExtraTreesRegressor

__all__ = ["car_on_hill", "generate", "fit_fqi", "evaluate_batch", "evaluate_loop", "seeded_copies", "subsample", "trial"]


class _UniformDiscrete(Policy):
    """A uniform random policy over ``n`` discrete actions."""

    def __init__(self, n, rng):
        super().__init__()
        self.n, self.rng = int(n), rng

    def draw_action(self, state):
        return np.array([self.rng.integers(self.n)])

    def reset(self):
        pass


class _RandomAgent(Agent):
    def fit(self, dataset, **info):  # evaluate() never fits
        pass


def car_on_hill(horizon=100, gamma=0.95):
    return CarOnHill(horizon=horizon, gamma=gamma)


def generate(n_samples, seed=0, horizon=100, gamma=0.95):
    """``(mdp, dataset)``: ``n_samples`` CarOnHill transitions of a uniform random policy (MushroomRL Core)."""
    mdp = car_on_hill(horizon, gamma)
    agent = _RandomAgent(mdp.info, _UniformDiscrete(mdp.info.action_space.n, np.random.default_rng(seed)))
    return mdp, Core(agent, mdp).evaluate(n_steps=n_samples, quiet=True)


def fit_fqi(mdp_info, dataset, n_estimators, n_iterations, random_state=0):
    """MushroomRL FQI with a scikit-learn extra-trees regressor per action; returns the fitted approximator."""
    params = {"input_shape": mdp_info.observation_space.shape, "n_actions": mdp_info.action_space.n,
              "output_shape": (1,), "n_estimators": int(n_estimators), "random_state": int(random_state)}
    agent = FQI(mdp_info, EpsGreedy(epsilon=Parameter(value=0)), ExtraTreesRegressor, n_iterations=int(n_iterations),
                approximator_params=params, quiet=True)
    agent.fit(dataset)
    return agent.approximator


def _greedy(q, rng=np.random.default_rng(0)):
    """Argmax actions with ties broken at random, as MushroomRL's ``EpsGreedy(0)`` does (on an untrained or
    small Q-function ties are frequent, and a fixed choice would end episodes at other times)."""
    q = np.asarray(q).reshape(q.shape[0], -1)
    best = q == q.max(axis=1, keepdims=True)
    return np.array([rng.choice(np.flatnonzero(row)) if row.sum() > 1 else int(np.argmax(row)) for row in best])


def _gamma_horizon(e):
    info = getattr(e, "info", None)
    return (info.gamma, info.horizon) if info is not None else (e.gamma, e.horizon)


def evaluate_batch(predict, envs, greedy=True):
    """Mean discounted return of ``len(envs)`` episodes rolled out in lock-step, one ``predict`` per step.

    ``predict(states) -> (n, n_actions)`` Q-values (``greedy``: argmax action) or ``(n, action_dim)`` actions.
    """
    n = len(envs)
    gamma, horizon = _gamma_horizon(envs[0])
    states = [np.asarray(e.reset()) for e in envs]
    returns, discount, active = np.zeros(n), np.ones(n), np.ones(n, dtype=bool)
    for _ in range(int(horizon)):
        idx = np.flatnonzero(active)
        if idx.size == 0:
            break
        out = np.asarray(predict(np.stack([states[i].ravel() for i in idx])))
        actions = [np.array([a]) for a in _greedy(out)] if greedy else list(out.reshape(len(idx), -1))
        for j, i in enumerate(idx):
            state, reward, absorbing, _ = envs[i].step(actions[j])
            states[i] = np.asarray(state)
            returns[i] += discount[i] * reward
            discount[i] *= gamma
            if absorbing:
                active[i] = False
    return float(np.mean(returns))


def evaluate_loop(predict, envs, greedy=True):
    """The same returns as :func:`evaluate_batch`, one episode and one ``predict(state)`` at a time."""
    returns = []
    for e in envs:
        gamma, horizon = _gamma_horizon(e)
        state, total, discount = np.asarray(e.reset()), 0.0, 1.0
        for _ in range(int(horizon)):
            out = np.asarray(predict(state.reshape(1, -1)))
            action = np.array([_greedy(out)[0]]) if greedy else out.reshape(-1)
            state, reward, absorbing, _ = e.step(action)
            state = np.asarray(state)
            total += discount * reward
            discount *= gamma
            if absorbing:
                break
        returns.append(total)
    return float(np.mean(returns))


def seeded_copies(env, seeds):
    """One deep copy of ``env`` per seed, seeded (``seed`` and, when it has one, ``set_local_prng``)."""
    out = []
    for s in seeds:
        e = copy.deepcopy(env)
        e.seed(int(s))
        if hasattr(e, "set_local_prng"):
            e.set_local_prng(int(s))
        out.append(e)
    return out


def subsample(dataset, n, seed):
    """A uniform sub-sample with replacement of ``n`` transitions of a MushroomRL dataset (a list)."""
    idx = np.random.default_rng(seed).integers(0, len(dataset), size=int(n))
    return [dataset[i] for i in idx]


def trial(mdp, dataset, n_estimators, n_iterations, n_episodes, random_state=0):
    """One W2/W3 trial: FQI on ``dataset`` then the batch discounted return over ``n_episodes`` episodes."""
    approx = fit_fqi(mdp.info, dataset, n_estimators, n_iterations, random_state)
    envs = [car_on_hill(mdp.info.horizon, mdp.info.gamma) for _ in range(n_episodes)]
    return evaluate_batch(approx.predict, envs)
