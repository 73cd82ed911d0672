"""The MEPOL algorithm (Mutti, Pratissoli, Restelli, arXiv 2007.04640; see :mod:`stages.data.mepol`):
collecting particles, the importance-weighted k-NN entropy and KL estimates, the zero-mean start and
the trust-region loop of :func:`run_mepol`."""

import time

import numpy as np
import scipy.special

from arlo_dag.core.errors import ArloValueError, StageError
from arlo_dag.core.seeding import spawn_seeds
from arlo_dag.units.environment import build_env

from .mepol_policy import GaussianPolicy, torch_module

__all__ = ["run_mepol", "knn_entropy", "collect_particles", "train_supervised", "Particles"]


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
    torch = torch_module()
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
    torch = torch_module()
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
    (fixed within an epoch, computed once).

    Args:
        behavioral (GaussianPolicy): the policy that drew the trajectories.
        states (np.ndarray): ``(n_trajectories, at least traj_len, state dim)``, per trajectory.
        actions (np.ndarray): ``(n_trajectories, traj_len, action dim)``.
        lengths (sequence of int): each trajectory's number of steps.
        next_states (np.ndarray): the visited next states, one row each.
        state_filter (sequence of int, None): the state dimensions the entropy is estimated on (None: all).
        k (int): the number of nearest neighbours of the k-NN estimate.
    """

    def __init__(self, behavioral, states, actions, lengths, next_states, state_filter, k):
        from sklearn.neighbors import NearestNeighbors

        torch = torch_module()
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
    torch = torch_module()
    log_ratio = (target.get_log_p(particles.states, particles.actions) - particles.behavioral_log_p)
    log_ratio = torch.where(particles.mask, log_ratio, torch.zeros_like(log_ratio))  # steps after an episode end
    weights = torch.exp(torch.cumsum(log_ratio.reshape(particles.shape), dim=1)).reshape(-1)[particles.mask]
    return weights / torch.sum(weights)


def _entropy_and_kl(target, particles, k, eps, with_kl=False):
    """The importance-weighted k-NN entropy estimate (and, optionally, the KL estimate)."""
    torch = torch_module()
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
    torch = torch_module()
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
    seeds = spawn_seeds(seed, num_traj * (int(params["full_entropy_traj_scale"]) + 1))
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
