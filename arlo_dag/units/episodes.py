"""Transitions <-> episodes in the Minari / D4RL layout (plain numpy; no Minari needed here).

Two layouts of the same data:

- **episodes** (Minari's ``EpisodeData``): a list of dicts, one per episode, with ``observations``
  (``T + 1`` rows: every state and the final next state), ``actions``, ``rewards``,
  ``terminations`` and ``truncations`` (``T`` rows each);
- **flat** (D4RL's ``qlearning_dataset``): one dict of arrays over all transitions, ``observations``,
  ``actions``, ``rewards``, ``next_observations``, ``terminations`` and ``truncations`` (D4RL's
  ``terminals`` and ``timeouts`` are read as the last two).

To a :class:`~arlo_dag.units.dataset.TabularDataSet`, ``terminations`` are the ``absorbing`` flags
and ``terminations | truncations`` the ``last`` flags (an episode's final step); back, ``truncations``
are ``last & ~absorbing``.  A last segment that no flag closes (the data simply stops) is closed as
truncated.
"""

from typing import Any

import numpy as np

from arlo_dag.core.errors import DataSetError
from arlo_dag.core.spaces import make_box

__all__ = ["as_flags", "box_around", "arrays_from_episodes", "episodes_from_arrays", "flat_from_arrays", "normalise_flat_keys", "FLAT_KEYS"]

FLAT_KEYS = ("observations", "actions", "rewards", "next_observations", "terminations", "truncations")
_ALIASES = {"terminals": "terminations", "timeouts": "truncations"}


def _flags(value, n, name):
    arr = np.zeros(n, dtype=bool) if value is None else np.asarray(value)
    if arr.shape[:1] != (n,):
        raise DataSetError(f"from_episodes: '{name}' has {len(arr)} rows, expected {n}.")
    if arr.dtype != bool:
        if np.issubdtype(arr.dtype, np.floating) and np.isnan(arr).any() or not np.isin(arr, (0, 1)).all():
            raise DataSetError(f"from_episodes: '{name}' must hold booleans (or 0/1).")
        arr = arr.astype(bool)
    return arr.reshape(n)


def _concat_episodes(observations, actions, rewards, terminations, truncations):
    """Per-episode lists (observations with ``T + 1`` rows) -> flat arrays with next observations."""
    n_ep = len(observations)
    for name, value in (("actions", actions), ("rewards", rewards)):
        if not isinstance(value, (list, tuple)) or len(value) != n_ep:
            raise DataSetError(f"from_episodes: per-episode 'observations' ({n_ep} episodes) need '{name}' as a "
                               f"list of as many arrays.")
    cols: dict[str, list[np.ndarray]] = {k: [] for k in FLAT_KEYS}
    for i in range(n_ep):
        obs = np.asarray(observations[i])
        rew = np.asarray(rewards[i]).reshape(-1)
        t = len(rew)
        if len(obs) != t + 1:
            raise DataSetError(f"from_episodes: episode {i} has {len(obs)} observations for {t} rewards; Minari's "
                               "layout has one more observation than steps (the final next state).")
        cols["observations"].append(obs[:-1])
        cols["next_observations"].append(obs[1:])
        cols["actions"].append(np.asarray(actions[i]))
        cols["rewards"].append(rew)
        term = _flags(None if terminations is None else terminations[i], t, f"terminations[{i}]")
        trunc = _flags(None if truncations is None else truncations[i], t, f"truncations[{i}]")
        if t and not (term[-1] or trunc[-1]):
            trunc = trunc.copy()
            trunc[-1] = True  # every episode of the list ends with its last step
        cols["terminations"].append(term)
        cols["truncations"].append(trunc)
    return {k: np.concatenate(v) if v else np.empty(0) for k, v in cols.items()}


def _flat(observations, actions, rewards, terminations, truncations, next_observations):
    """Flat arrays; without ``next_observations`` a step's next state is the following row and a
    truncated step is dropped (see :func:`arrays_from_episodes`)."""
    obs = np.asarray(observations)
    n = len(obs)
    rew = np.asarray(rewards).reshape(-1)
    act = np.asarray(actions)
    if len(rew) != n or len(act) != n:
        raise DataSetError(f"from_episodes: 'observations' ({n}), 'actions' ({len(act)}) and 'rewards' "
                           f"({len(rew)}) must have as many rows.")
    term, trunc = _flags(terminations, n, "terminations"), _flags(truncations, n, "truncations")
    if next_observations is not None:
        nxt = np.asarray(next_observations)
        if nxt.shape != obs.shape:
            raise DataSetError(f"from_episodes: 'next_observations' has shape {nxt.shape}, 'observations' "
                               f"{obs.shape}.")
        if n and not (term[-1] or trunc[-1]):
            trunc = trunc.copy()
            trunc[-1] = True
        return dict(zip(FLAT_KEYS, (obs, act, rew, nxt, term, trunc)))
    keep = np.flatnonzero(~trunc[:-1])  # D4RL: a step that times out has no next row of its episode
    nxt_idx = keep + 1
    closes = term[keep] | trunc[np.minimum(nxt_idx, n - 1)] | (nxt_idx == n - 1)
    return dict(zip(FLAT_KEYS, (obs[keep], act[keep], rew[keep], obs[nxt_idx], term[keep], closes & ~term[keep])))


def arrays_from_episodes(observations: Any, actions: Any, rewards: Any,
                         terminations: Any = None, truncations: Any = None,
                         next_observations: Any = None) -> tuple[np.ndarray, ...]:
    """The six TabularDataSet columns of episodes given in either layout (see the module docstring).

    Args:
        observations: per-episode list (``T + 1`` rows each) or flat array (``N`` rows).
        actions, rewards: per-episode lists or flat arrays (``T`` / ``N`` rows).
        terminations, truncations (None): booleans (or 0/1) per step; None: all False.
        next_observations (None): flat layout only; without it a step's next state is the following
            row, and a truncated step (whose next row starts another episode) is dropped, as D4RL's
            ``qlearning_dataset`` does; the step before it then closes its episode.

    The layout is per-episode when ``rewards`` is a list of 1-D arrays, else flat.

    Returns:
        tuple: ``(states, actions, rewards, next_states, absorbing, last)`` with boolean flags.

    Raises:
        DataSetError: rows that do not line up, flags that are not booleans.
    """
    if isinstance(rewards, (list, tuple)) and len(rewards) and np.ndim(rewards[0]) == 1:
        if next_observations is not None:
            raise DataSetError("from_episodes: 'next_observations' is for the flat layout; per-episode "
                               "observations already hold the final next state.")
        cols = _concat_episodes(observations, actions, rewards, terminations, truncations)
    else:
        cols = _flat(observations, actions, rewards, terminations, truncations, next_observations)
    if not len(cols["rewards"]):
        raise DataSetError("from_episodes: no transitions.")
    absorbing = cols["terminations"]
    last = cols["terminations"] | cols["truncations"]
    return (cols["observations"], cols["actions"], cols["rewards"], cols["next_observations"], absorbing, last)


def flat_from_arrays(states: np.ndarray, actions: np.ndarray, rewards: np.ndarray, next_states: np.ndarray,
                     absorbing: np.ndarray, last: np.ndarray) -> dict[str, np.ndarray]:
    """The flat (D4RL) layout of six columns: a dict over :data:`FLAT_KEYS`."""
    absorbing = np.asarray(absorbing).astype(bool)
    last = np.asarray(last).astype(bool)
    return {"observations": states, "actions": actions, "rewards": rewards, "next_observations": next_states,
            "terminations": absorbing, "truncations": last & ~absorbing}


def episodes_from_arrays(states: np.ndarray, actions: np.ndarray, rewards: np.ndarray, next_states: np.ndarray,
                         absorbing: np.ndarray, last: np.ndarray) -> list[dict[str, np.ndarray]]:
    """Minari's per-episode layout of six columns: a list of dicts (see the module docstring).

    Raises:
        DataSetError: a transition whose next state is not the following transition's state within
            an episode (Minari's layout cannot hold it: use the flat layout).
    """
    flat = flat_from_arrays(states, actions, rewards, next_states, absorbing, last)
    ends = np.flatnonzero(flat["terminations"] | flat["truncations"])
    n = len(flat["rewards"])
    if not len(ends) or ends[-1] != n - 1:
        ends = np.append(ends, n - 1)
    episodes: list[dict[str, np.ndarray]]
    start: Any  # an int, then numpy integers
    episodes, start = [], 0
    for end in ends:
        sl = slice(start, end + 1)
        obs, nxt = np.asarray(states[sl]), np.asarray(next_states[sl])
        if len(obs) > 1 and not np.array_equal(obs[1:], nxt[:-1], equal_nan=True):
            bad = start + 1 + int(np.flatnonzero(~np.all((obs[1:] == nxt[:-1]).reshape(len(obs) - 1, -1),
                                                         axis=1))[0])
            raise DataSetError(f"to_episodes: transition {bad} does not start where transition {bad - 1} ended, "
                               "so the data are not episodes; use the flat layout (to_episodes(flat=True)).")
        trunc = flat["truncations"][sl].copy()
        if not (trunc[-1] or flat["terminations"][end]):
            trunc[-1] = True
        episodes.append({"observations": np.concatenate([obs, nxt[-1:]]), "actions": np.asarray(actions[sl]),
                         "rewards": np.asarray(rewards[sl]), "terminations": flat["terminations"][sl].copy(),
                         "truncations": trunc})
        start = end + 1
    return episodes


def normalise_flat_keys(data: Any) -> dict[str, Any]:
    """A dict of D4RL/Minari flat arrays with D4RL's ``terminals``/``timeouts`` renamed."""
    return {_ALIASES.get(k, k): v for k, v in data.items()}


def as_flags(arr: np.ndarray, name: str, owner: str) -> np.ndarray:
    """Boolean flags from booleans or 0/1 values; float flags holding NaN (missing) are kept as they are."""
    if arr.dtype == bool:
        return arr
    if np.issubdtype(arr.dtype, np.floating) and np.isnan(arr).any():
        return arr
    if not np.isin(arr, (0, 1)).all():
        raise DataSetError(f"'{owner}': column '{name}' must hold booleans (or 0/1), got values "
                           f"{np.unique(arr[~np.isin(arr, (0, 1))])[:5].tolist()}.")
    return arr.astype(bool)


def box_around(arr: np.ndarray) -> Any:
    """A Box spanning the finite values of ``arr`` per dimension."""
    flat = np.asarray(arr, dtype=float).reshape(len(arr), -1)
    low, high = np.nanmin(flat, axis=0), np.nanmax(flat, axis=0)
    shape = np.asarray(arr).shape[1:] or (1,)
    return make_box(low.reshape(shape), high.reshape(shape))
