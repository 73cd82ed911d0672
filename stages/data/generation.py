"""Data generation blocks: an environment enters, a dataset exits."""

import numpy as np
from joblib import Parallel, delayed

from arlo_dag import ArloValueError, BlockOutput, Capabilities, DataGeneration, Integer, TabularDataSet, stage
from arlo_dag.core.errors import DataSetError
from arlo_dag.core.seeding import spawn_seeds
from arlo_dag.core.spaces import is_discrete
from arlo_dag.units.environment import build_env, env_info

__all__ = ["DataGenerationRandomUniformPolicy", "generate_samples", "observation_row", "random_uniform_policy_stage"]


def observation_row(obs, e, obs_dim):
    """``obs`` (what ``e.reset`` / ``e.step`` returned) as a flat row of ``obs_dim`` floats.

    An observation is stored as the environment returns it, flattened, when it has as many values
    as the observation space: a ``(2,)`` space takes ``[x, y]`` or ``[[x], [y]]``, never a single value
    broadcast into both columns.

    Raises:
        DataSetError: the observation has another number of values than the space (the message
            names the environment and both shapes).
    """
    arr = np.asarray(obs, dtype=float)
    if arr.size != obs_dim:
        name = getattr(e, "obj_name", type(e).__name__)
        raise DataSetError(f"Environment '{name}' ({type(e).__name__}) returned an observation of shape "
                           f"{arr.shape} ({arr.size} values) but its observation_space has shape "
                           f"{tuple(e.observation_space.shape)} ({obs_dim} values): fix its reset()/step() or "
                           "its observation_space.")
    return arr.ravel()


def generate_samples(env, n_samples, seed, policy=None):
    """Roll ``n_samples`` transitions out of a fresh environment built from ``env``.

    Args:
        env (EnvSpec or BaseEnvironment): the environment recipe.
        n_samples (int): transitions to collect.
        seed (int): seeds the environment and the random policy.
        policy (None): an object with ``draw_action(state)``; None draws uniform random actions.

    Returns:
        tuple of six arrays: states, actions, rewards, next_states, absorbing, last.

    Raises:
        DataSetError: the environment returns observations that do not fit its observation space
            (see :func:`observation_row`).
    """
    e = build_env(env, seed)
    rng = np.random.default_rng(seed)
    discrete = is_discrete(e.action_space)
    obs_dim = int(np.prod(e.observation_space.shape))
    act_dim = 1 if discrete else int(np.prod(e.action_space.shape))
    states, next_states = np.empty((n_samples, obs_dim)), np.empty((n_samples, obs_dim))
    actions = np.empty((n_samples, act_dim))
    rewards, absorbing, last = np.empty(n_samples), np.zeros(n_samples), np.zeros(n_samples)
    state, steps = observation_row(e.reset(), e, obs_dim), 0
    for i in range(n_samples):
        if policy is not None:
            action = np.asarray(policy.draw_action(state))
        elif discrete:
            action = np.array([rng.integers(e.action_space.n)])
        else:
            action = e.sample_from_box_action_space()
        next_state, reward, done, _ = e.step(action)
        steps += 1
        states[i], actions[i], rewards[i] = state, np.ravel(action), reward
        next_states[i] = observation_row(next_state, e, obs_dim)
        absorbing[i] = float(done)
        last[i] = float(done or steps >= e.horizon)
        if last[i]:
            state, steps = observation_row(e.reset(), e, obs_dim), 0
        else:
            state = next_states[i]
    last[-1] = 1.0
    if discrete:
        actions = actions.astype(np.int64)
    return states, actions, rewards, next_states, absorbing, last


def dataset_from_env(env, arrays, name, seed):
    """Wrap six arrays into a :class:`TabularDataSet` with ``env``'s spaces, gamma and horizon."""
    e = env_info(env)
    return TabularDataSet.from_arrays(
        *arrays, observation_space=e.observation_space, action_space=e.action_space,
        discrete_actions=is_discrete(e.action_space), discrete_observations=is_discrete(e.observation_space),
        gamma=e.gamma, horizon=e.horizon, obj_name=name, seeder=seed)


@stage(version="1")
def random_uniform_policy_stage(params, data, env, seed):
    """Collect ``params['n_samples']`` transitions with a uniform random policy.

    The samples are split over ``block_n_jobs`` jobs, each on its own environment with its own
    seed derived from ``seed``; the parts are concatenated in job order.
    """
    n_samples, n_jobs = int(params["n_samples"]), max(1, int(params["block_n_jobs"]))
    sizes = [len(c) for c in np.array_split(np.arange(n_samples), n_jobs) if len(c)]
    seeds = spawn_seeds(seed, len(sizes))
    if len(sizes) == 1:
        parts = [generate_samples(env, sizes[0], seeds[0])]
    else:
        backend = "threading" if params["block_job_type"] == "thread" else "loky"
        parts = Parallel(n_jobs=len(sizes), backend=backend)(
            delayed(generate_samples)(env, n, s) for n, s in zip(sizes, seeds))
    arrays = [np.concatenate([p[k] for p in parts]) for k in range(6)]
    dataset = dataset_from_env(env, arrays, f"{params['block_obj_name']}_dataset", seed)
    return BlockOutput(obj_name=params["block_obj_name"], train_data=dataset, env=env)


class DataGenerationRandomUniformPolicy(DataGeneration):
    """Probe the environment with a uniform random policy.

    Args:
        eval_metric (Metric), obj_name (str), seeder (int, 2),
        algo_params (dict, None): ``{'n_samples': Integer}``; default 10000 samples.
        n_jobs (int, 1): the samples are collected in parallel over this many environments.
    """

    capabilities = Capabilities(online=False, offline=True)
    stage_function = staticmethod(random_uniform_policy_stage)

    def default_algo_params(self):
        return {"n_samples": Integer(hp_name="n_samples", current_actual_value=10000, range_of_values=[1, 10**7],
                                     obj_name=f"n_samples_{self.obj_name}")}

    def check_inputs(self, train_data, env):
        super().check_inputs(train_data, env)
        hp = self.algo_params.get("n_samples")
        value = getattr(hp, "current_actual_value", hp)
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
            raise ArloValueError(f"Block '{self.obj_name}' (DataGenerationRandomUniformPolicy): 'n_samples' must be an "
                                 f"int >= 1, got {value!r}.")
