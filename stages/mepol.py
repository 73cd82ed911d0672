"""MEPOL data generation (§10.3): task-agnostic exploration by policy gradient on a k-NN estimate of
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
"""

import time

import numpy as np
import scipy.special
from joblib import Parallel, delayed

from arlo_dag import BlockOutput, Capabilities, Categorical, DataGeneration, Integer, Real, stage
from arlo_dag.core.errors import ArloValueError, StageError
from arlo_dag.units.environment import build_env

from .data_generation import _job_seeds, dataset_from_env, generate_samples

__all__ = ["DataGenerationMEPOL", "GaussianPolicy", "MEPOLPolicy", "mepol_stage", "run_mepol",
           "knn_entropy", "collect_particles"]


def _torch():
    import torch

    return torch


# -- the policy -------------------------------------------------------------------------------------------
def GaussianPolicy(num_features, action_dim, hidden_sizes=(300, 300), activation=None, log_std_init=-0.5):
    """A Gaussian MLP policy (the authors' ``GaussianPolicy``), as a torch module in float64.

    ``mean = MLP(s)`` (Xavier-uniform weights), state-independent ``log_std`` initialised at
    ``log_std_init``.  Methods: ``forward(x, deterministic=False) -> (mean, sample)``,
    ``get_log_p(states, actions)``.
    """
    torch = _torch()
    nn = torch.nn
    activation = nn.ReLU if activation is None else activation

    class _GaussianPolicy(nn.Module):
        def __init__(self):
            super().__init__()
            layers, width = [], num_features
            for h in hidden_sizes:
                layers += [nn.Linear(width, int(h)), activation()]
                width = int(h)
            self.net = nn.Sequential(*layers)
            self.mean = nn.Linear(width, action_dim)
            self.log_std = nn.Parameter(log_std_init * torch.ones(action_dim, dtype=torch.float64))
            for layer in list(self.net) + [self.mean]:
                if isinstance(layer, nn.Linear):
                    nn.init.xavier_uniform_(layer.weight)
                    nn.init.zeros_(layer.bias)
            self.double()

        def forward(self, x, deterministic=False, generator=None):
            mean = self.mean(self.net(x))
            if deterministic:
                return mean, mean
            noise = torch.randn(mean.shape, dtype=mean.dtype, generator=generator)
            return mean, mean + noise * torch.exp(self.log_std)

        def get_log_p(self, states, actions):
            mean = self.mean(self.net(states))
            return torch.sum(-0.5 * (np.log(2 * np.pi) + 2 * self.log_std
                                     + (actions - mean) ** 2 / torch.exp(self.log_std) ** 2), dim=1)

    return _GaussianPolicy()


class MEPOLPolicy:
    """The learnt policy as an object with ``draw_action(state)`` (what data extraction needs).

    Holds the network's state dict (numpy arrays) and its architecture; actions are drawn from the
    Gaussian (``deterministic`` False) and clipped to the action space.

    Args:
        state (dict): ``{name: ndarray}`` of the GaussianPolicy.
        num_features, action_dim (int), hidden_sizes (list), activation (class), low, high (ndarray),
        seed (int): seeds the action noise.  deterministic (bool, False): output the mean.
    """

    def __init__(self, state, num_features, action_dim, hidden_sizes, activation, low, high, seed=0,
                 deterministic=False):
        self.state = {k: np.asarray(v) for k, v in state.items()}
        self.num_features, self.action_dim = int(num_features), int(action_dim)
        self.hidden_sizes, self.activation = list(hidden_sizes), activation
        self.low, self.high = np.asarray(low, dtype=float), np.asarray(high, dtype=float)
        self.deterministic = bool(deterministic)
        self.seed = int(seed)
        self._net = None
        self._rng = np.random.default_rng(self.seed)

    def reseed(self, seed):
        self.seed = int(seed)
        self._rng = np.random.default_rng(self.seed)
        return self

    def network(self):
        if self._net is None:
            torch = _torch()
            net = GaussianPolicy(self.num_features, self.action_dim, self.hidden_sizes, self.activation)
            net.load_state_dict({k: torch.as_tensor(v) for k, v in self.state.items()})
            self._net = net.eval()
        return self._net

    def draw_action(self, state):
        torch = _torch()
        with torch.no_grad():
            x = torch.as_tensor(np.asarray(state, dtype=np.float64).reshape(1, -1))
            mean = self.network()(x, deterministic=True)[0].numpy()[0]
        if not self.deterministic:
            mean = mean + self._rng.standard_normal(self.action_dim) * np.exp(self.state["log_std"])
        return np.clip(mean, self.low, self.high)

    def __getstate__(self):
        return {k: v for k, v in self.__dict__.items() if k != "_net"}

    def __setstate__(self, state):
        self.__dict__.update(state)
        self._net = None


# -- the pieces of the algorithm -------------------------------------------------------------------------------
def _sample_box(space, n, rng):
    """``n`` states drawn in a Box: uniform where bounded, standard normal where unbounded."""
    low = np.broadcast_to(space.low, space.shape).astype(float).ravel()
    high = np.broadcast_to(space.high, space.shape).astype(float).ravel()
    out = rng.standard_normal((n, len(low)))
    both = np.isfinite(low) & np.isfinite(high)
    out[:, both] = rng.uniform(low[both], high[both], size=(n, int(both.sum())))
    return out


def train_supervised(policy, space, train_steps, batch_size, learning_rate, rng):
    """The authors' zero-mean start: fit the policy mean to 0 on states drawn in the observation space."""
    torch = _torch()
    optimizer = torch.optim.Adam(policy.parameters(), lr=learning_rate)
    for _ in range(int(train_steps)):
        optimizer.zero_grad()
        states = torch.as_tensor(_sample_box(space, int(batch_size), rng))
        mean = policy(states, deterministic=True)[0]
        loss = torch.sum(mean ** 2)
        loss.backward()
        optimizer.step()
    return policy


def collect_particles(envs, policy, traj_len, low, high, generator):
    """Roll one trajectory of at most ``traj_len`` steps in each environment, in lockstep.

    One batched policy forward per time step; actions reach the environments clipped to
    ``[low, high]`` and are stored unclipped (their log-probabilities are the policy's).

    Returns:
        tuple: ``states`` ``(num_traj, traj_len + 1, d_s)``, ``actions`` ``(num_traj, traj_len, d_a)``,
        ``lengths`` (steps of each trajectory), ``next_states`` (all visited next states, stacked).
    """
    torch = _torch()
    num_traj = len(envs)
    first = [np.asarray(e.reset(), dtype=float).ravel() for e in envs]
    d_s = len(first[0])
    d_a = len(low)
    states = np.zeros((num_traj, traj_len + 1, d_s))
    actions = np.zeros((num_traj, traj_len, d_a))
    lengths = np.full(num_traj, traj_len, dtype=int)
    alive = np.ones(num_traj, dtype=bool)
    states[:, 0] = np.stack(first)
    for t in range(traj_len):
        idx = np.where(alive)[0]
        if len(idx) == 0:
            break
        with torch.no_grad():
            a = policy(torch.as_tensor(states[idx, t]), generator=generator)[1].numpy()
        actions[idx, t] = a
        for j, i in enumerate(idx):
            ns, _, done, _ = envs[i].step(np.clip(a[j], low, high))
            states[i, t + 1] = np.asarray(ns, dtype=float).ravel()
            if done:
                alive[i] = False
                lengths[i] = t + 1
    next_states = np.concatenate([states[i, 1:lengths[i] + 1] for i in range(num_traj)])
    return states, actions, lengths, next_states


class Particles:
    """One epoch's batch: flattened states/actions of every step, the trajectory layout, the k-NN
    distances and indices of the visited next states, and the behavioural log-probabilities
    (fixed within an epoch, computed once)."""

    def __init__(self, behavioral, states, actions, lengths, next_states, state_filter, k):
        from sklearn.neighbors import NearestNeighbors

        torch = _torch()
        num_traj, traj_len = actions.shape[:2]
        pts = next_states[:, state_filter] if state_filter is not None else next_states
        distances, indices = NearestNeighbors(n_neighbors=k + 1).fit(pts).kneighbors(pts)
        self.states = torch.as_tensor(states[:, :traj_len].reshape(num_traj * traj_len, -1))
        self.actions = torch.as_tensor(actions.reshape(num_traj * traj_len, -1))
        self.shape = (num_traj, traj_len)
        steps = np.arange(traj_len)[None, :] < np.asarray(lengths)[:, None]
        self.mask = torch.as_tensor(steps.ravel())  # the steps that happened, in trajectory order
        self.distances, self.indices = torch.as_tensor(distances), torch.as_tensor(indices)
        self.ns = pts.shape[1]
        with torch.no_grad():
            self.behavioral_log_p = behavioral.get_log_p(self.states, self.actions)


def _importance_weights(target, particles):
    """Self-normalised per-particle weights: the product of the likelihood ratios up to each step."""
    torch = _torch()
    log_ratio = (target.get_log_p(particles.states, particles.actions) - particles.behavioral_log_p)
    log_ratio = torch.where(particles.mask, log_ratio, torch.zeros_like(log_ratio))  # steps after an episode end
    weights = torch.exp(torch.cumsum(log_ratio.reshape(particles.shape), dim=1)).reshape(-1)[particles.mask]
    return weights / torch.sum(weights)


def _entropy_and_kl(target, particles, k, eps, with_kl=False):
    """The importance-weighted k-NN entropy estimate (and, optionally, the KL estimate)."""
    torch = _torch()
    ns = particles.ns
    weights = _importance_weights(target, particles)
    weights_sum = torch.sum(weights[particles.indices[:, :-1]], dim=1)
    volumes = (torch.pow(particles.distances[:, k], ns) * np.pi ** (ns / 2)) / scipy.special.gamma(ns / 2 + 1)
    bias = np.log(k) - scipy.special.digamma(k)
    entropy = -torch.sum((weights_sum / k) * torch.log(weights_sum / (volumes + eps) + eps)) + bias
    if not with_kl:
        return entropy, None
    n = weights.shape[0]
    kl = (1 / n) * torch.sum(torch.log(k / (n * weights_sum) + eps))
    return entropy, kl


def knn_entropy(points, k, eps=1e-15):
    """The plain (on-policy) k-NN entropy estimate of a set of points (the authors' 'full entropy')."""
    from sklearn.neighbors import NearestNeighbors

    points = np.asarray(points, dtype=float)
    n, ns = points.shape
    k = int(min(k, n - 1))
    distances, _ = NearestNeighbors(n_neighbors=k + 1).fit(points).kneighbors(points)
    volumes = distances[:, k] ** ns * np.pi ** (ns / 2) / scipy.special.gamma(ns / 2 + 1)
    return float(-np.mean(np.log(k / (n * (volumes + eps)) + eps)) + np.log(k) - scipy.special.digamma(k))


def run_mepol(env_spec, params, seed):
    """Run MEPOL; returns ``(policy_state_dict_numpy, history)``.

    ``history`` holds per epoch the importance-weighted entropy of the accepted policy on the
    epoch's batch, the KL, the off-policy steps and backtracks, the seconds, and the 'full' entropy
    (``full_entropy_k`` neighbours, ``full_entropy_traj_scale * num_traj`` fresh trajectories) of the
    initial and of the final policy.

    Raises:
        StageError: when the entropy or KL estimate becomes NaN or infinite at the first step.
    """
    torch = _torch()
    start = time.perf_counter()
    torch.manual_seed(seed)
    generator = torch.Generator().manual_seed(seed)
    rng = np.random.default_rng(seed)
    name = params["block_obj_name"]
    k, eps = int(params["k"]), float(params["eps"])
    num_traj, traj_len = int(params["num_traj"]), int(params["traj_len"])
    state_filter = params["state_filter"]
    probe = build_env(env_spec)
    d_s = int(np.prod(probe.observation_space.shape))
    low = np.broadcast_to(probe.action_space.low, probe.action_space.shape).astype(float).ravel()
    high = np.broadcast_to(probe.action_space.high, probe.action_space.shape).astype(float).ravel()
    d_a = len(low)
    if num_traj * traj_len <= k:
        raise ArloValueError(f"MEPOL block '{name}': num_traj * traj_len ({num_traj * traj_len}) must exceed k ({k}).")
    seeds = _job_seeds(seed, num_traj * (int(params["full_entropy_traj_scale"]) + 1))
    envs = [build_env(env_spec, s) for s in seeds[:num_traj]]

    def make_policy():
        return GaussianPolicy(d_s, d_a, params["hidden_sizes"], params["activation"], float(params["log_std_init"]))

    behavioral = make_policy()
    if int(params["zero_mean_start"]):
        train_supervised(behavioral, probe.observation_space, params["train_steps"], params["batch_size"],
                         float(params["create_policy_learning_rate"]), rng)
    target, last_valid = make_policy(), make_policy()
    target.load_state_dict(behavioral.state_dict())
    last_valid.load_state_dict(behavioral.state_dict())
    optimizer = params["optimizer"](target.parameters(), lr=float(params["learning_rate"]))

    def full_entropy(policy):
        scale = int(params["full_entropy_traj_scale"])
        full_envs = [build_env(env_spec, s) for s in seeds[num_traj:num_traj * (scale + 1)]]
        _, _, _, pts = collect_particles(full_envs, policy, traj_len, low, high,
                                         torch.Generator().manual_seed(seed + 1))
        pts = pts[:, state_filter] if state_filter is not None else pts
        return knn_entropy(pts, int(params["block_full_entropy_k"]), eps)

    history = {"entropy": [], "kl": [], "off_iters": [], "backtracks": [], "epoch_seconds": [],
               "initial_full_entropy": full_entropy(behavioral)}
    setup_seconds = time.perf_counter() - start
    for epoch in range(int(params["num_epochs"])):
        epoch_start = time.perf_counter()
        particles = Particles(behavioral, *collect_particles(envs, behavioral, traj_len, low, high, generator),
                              state_filter, k)
        last_valid.load_state_dict(behavioral.state_dict())
        lr = float(params["learning_rate"])
        for group in optimizer.param_groups:
            group["lr"] = lr
        backtracks, off_iters, accepted_kl = 0, 0, 0.0
        while True:
            optimizer.zero_grad()
            entropy, _ = _entropy_and_kl(target, particles, k, eps)
            loss = -entropy
            if not torch.isfinite(loss):
                if epoch == 0 and off_iters == 0:
                    raise StageError(f"MEPOL block '{name}': the entropy estimate is not finite.")
                target.load_state_dict(last_valid.state_dict())
                break
            loss.backward()
            optimizer.step()
            off_iters += 1
            with torch.no_grad():
                _, kl = _entropy_and_kl(target, particles, k, eps, with_kl=True)
            kl_ok = bool(torch.isfinite(kl))
            kl = max(0.0, float(kl)) if kl_ok else float("inf")
            if kl_ok and kl <= float(params["kl_threshold"]):
                last_valid.load_state_dict(target.state_dict())
                accepted_kl = kl
                if off_iters >= int(params["max_off_iters"]):
                    break
                continue
            # outside the trust region: undo the step
            target.load_state_dict(last_valid.state_dict())
            if int(params["use_backtracking"]) and backtracks < int(params["max_backtrack_try"]):
                backtracks += 1
                lr /= float(params["backtrack_coeff"])
                for group in optimizer.param_groups:
                    group["lr"] = lr
                if off_iters >= int(params["max_off_iters"]):
                    break
                continue
            break
        behavioral.load_state_dict(last_valid.state_dict())
        target.load_state_dict(last_valid.state_dict())
        with torch.no_grad():
            accepted, _ = _entropy_and_kl(behavioral, particles, k, eps)
        history["entropy"].append(float(accepted))
        history["kl"].append(accepted_kl)
        history["off_iters"].append(off_iters)
        history["backtracks"].append(backtracks)
        history["epoch_seconds"].append(time.perf_counter() - epoch_start)
    history["final_full_entropy"] = full_entropy(behavioral)
    history["setup_seconds"] = setup_seconds  # zero-mean start and the initial full entropy
    state = {key: v.detach().numpy().copy() for key, v in behavioral.state_dict().items()}
    return state, history


@stage(version="2")
def mepol_stage(params, data, env, seed):
    """Learn a maximum-entropy exploration policy with :func:`run_mepol`, then collect
    ``params['n_samples']`` transitions with it over ``block_n_jobs`` environments."""
    torch = _torch()
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        state, history = run_mepol(env, params, seed)
    finally:
        torch.set_num_threads(threads)
    probe = build_env(env)
    low = np.broadcast_to(probe.action_space.low, probe.action_space.shape).astype(float).ravel()
    high = np.broadcast_to(probe.action_space.high, probe.action_space.shape).astype(float).ravel()
    policy = MEPOLPolicy(state, int(np.prod(probe.observation_space.shape)), len(low), params["hidden_sizes"],
                         params["activation"], low, high, seed=seed)
    n_samples, n_jobs = int(params["n_samples"]), max(1, int(params["block_n_jobs"]))
    sizes = [len(c) for c in np.array_split(np.arange(n_samples), n_jobs) if len(c)]
    seeds = _job_seeds(seed + 7, len(sizes))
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
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:  # pragma: no cover
        pass
    return generate_samples(env, n, seed, policy=policy)


class DataGenerationMEPOL(DataGeneration):
    """Task-agnostic exploration data (§10.3; arXiv 2007.04640).  Box observation and action spaces only.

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
            policies (``output.extras['mepol_history']``).

    Raises (in ``learn()``, before work):
        CapabilityError: a Discrete observation or action space.
        ArloValueError: no env, or a ``state_filter`` index outside the observation space.
    """

    capabilities = Capabilities(online=False, offline=True, discrete_actions=False, discrete_observations=False)
    stage_function = staticmethod(mepol_stage)

    def __init__(self, eval_metric, obj_name, seeder=2, algo_params=None, log_mode="console",
                 checkpoint_log_path=None, verbosity=3, n_jobs=1, job_type="process"):
        self.full_entropy_k = 4
        super().__init__(eval_metric=eval_metric, obj_name=obj_name, seeder=seeder, algo_params=algo_params,
                         log_mode=log_mode, checkpoint_log_path=checkpoint_log_path, verbosity=verbosity,
                         n_jobs=n_jobs, job_type=job_type)

    def stage_settings(self):
        return {**super().stage_settings(), "block_full_entropy_k": int(self.full_entropy_k)}

    def default_algo_params(self):
        import torch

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
