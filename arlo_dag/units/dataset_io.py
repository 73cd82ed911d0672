"""Datasets in and out: Minari datasets and D4RL-style HDF5 files (``pip install 'arlo_dag[datasets]'``).

- :func:`read_minari` / :func:`write_minari`: a local Minari dataset (by id, under
  ``$MINARI_DATASETS_PATH`` or ``~/.minari/datasets``) to a :class:`TabularDataSet` and back, through
  Minari's own API (``minari.load_dataset`` / ``minari.create_dataset_from_buffers``).  Nothing is
  downloaded: a dataset that is not local is refused.
- :func:`read_hdf5` / :func:`write_hdf5`: one HDF5 file with D4RL's flat keys ``observations``,
  ``actions``, ``rewards``, ``next_observations``, ``terminations``, ``truncations`` (D4RL's
  ``terminals`` / ``timeouts`` are read too); the MDP (spaces, gamma, horizon, name) is kept in the
  file's attributes.

Minari and h5py are imported only when these functions run.
"""

import json
import os
from typing import Any

import numpy as np

from arlo_dag.core.errors import DataSetError
from arlo_dag.core.spaces import is_discrete, make_box, make_discrete, space_from_dict, space_to_dict
from arlo_dag.units.dataset import TabularDataSet
from arlo_dag.units.episodes import normalise_flat_keys

__all__ = ["read_minari", "write_minari", "read_hdf5", "write_hdf5", "to_gym_space", "from_gym_space"]

_ATTR = "arlo_dag.tabular_dataset"


def _need(module):
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise DataSetError(f"'{module}' is not installed: pip install 'arlo_dag[datasets]' (minari and h5py).") \
            from exc


def from_gym_space(space: Any) -> Any:
    """A MushroomRL space from a Gymnasium ``Box`` or ``Discrete`` (with ``start`` 0).

    Raises:
        DataSetError: any other space (dict, tuple, image spaces are not tabular).
    """
    gym_spaces = _need("gymnasium.spaces")
    if isinstance(space, gym_spaces.Discrete):
        if int(space.start) != 0:
            raise DataSetError(f"A Discrete space starting at {space.start} has no MushroomRL form.")
        return make_discrete(int(space.n))
    if isinstance(space, gym_spaces.Box):
        return make_box(np.asarray(space.low, dtype=float), np.asarray(space.high, dtype=float))
    raise DataSetError(f"A {type(space).__name__} space is not tabular: only Box and Discrete are read.")


def to_gym_space(space: Any) -> Any:
    """The Gymnasium form of a MushroomRL ``Box`` or ``Discrete``."""
    gym_spaces = _need("gymnasium.spaces")
    if is_discrete(space):
        return gym_spaces.Discrete(int(space.n))
    return gym_spaces.Box(np.asarray(space.low, dtype=np.float64), np.asarray(space.high, dtype=np.float64),
                          dtype=np.float64)


def read_minari(dataset: Any, gamma: float = 0.99, horizon: float | None = None,
                obj_name: str | None = None) -> TabularDataSet:
    """A :class:`TabularDataSet` of a local Minari dataset.

    Args:
        dataset (str | minari.MinariDataset): the dataset's id (local only), or the loaded dataset.
        gamma (float, 0.99): the MDP's discount (Minari does not record one).
        horizon (int, None): None: the longest episode.
        obj_name (str, None): None: the dataset's id.

    Raises:
        DataSetError: minari missing, a dataset that is not local, or spaces that are not Box/Discrete.
    """
    minari = _need("minari")
    if isinstance(dataset, str):
        local = minari.list_local_datasets()
        if dataset not in local:
            raise DataSetError(f"No local Minari dataset {dataset!r} (local: {sorted(local)}); arlo_dag never "
                               "downloads: run `minari download` yourself, or set MINARI_DATASETS_PATH.")
        dataset = minari.load_dataset(dataset)
    episodes = list(dataset.iterate_episodes())
    if not episodes:
        raise DataSetError(f"Minari dataset {dataset.spec.dataset_id!r} holds no episodes.")
    obs_space, act_space = from_gym_space(dataset.observation_space), from_gym_space(dataset.action_space)
    actions = [np.asarray(e.actions) for e in episodes]
    if is_discrete(act_space):
        actions = [a.reshape(-1, 1).astype(np.int64) for a in actions]
    return TabularDataSet.from_episodes(
        observations=[np.asarray(e.observations) for e in episodes], actions=actions,
        rewards=[np.asarray(e.rewards, dtype=float) for e in episodes],
        terminations=[np.asarray(e.terminations) for e in episodes],
        truncations=[np.asarray(e.truncations) for e in episodes],
        observation_space=obs_space, action_space=act_space, gamma=gamma, horizon=horizon,
        obj_name=obj_name or dataset.spec.dataset_id)


def write_minari(ds: TabularDataSet, dataset_id: str, **kwargs: Any) -> Any:
    """Write ``ds`` as the local Minari dataset ``dataset_id`` (``minari.create_dataset_from_buffers``).

    Args:
        ds (TabularDataSet): transitions that chain into episodes (see :meth:`TabularDataSet.to_episodes`).
        dataset_id (str): e.g. ``'arlo/car_on_hill/random-v0'``.
        **kwargs: passed to ``create_dataset_from_buffers`` (``author``, ``description``...).

    Returns:
        minari.MinariDataset: the new dataset.

    Raises:
        DataSetError: minari missing, or transitions that are not episodes.
    """
    minari = _need("minari")
    from minari.data_collector import EpisodeBuffer

    buffers = [EpisodeBuffer(id=i, observations=e["observations"], actions=e["actions"], rewards=e["rewards"],
                             terminations=e["terminations"], truncations=e["truncations"], infos={})
               for i, e in enumerate(ds.to_episodes())]
    kwargs.setdefault("algorithm_name", ds.obj_name)
    return minari.create_dataset_from_buffers(dataset_id, buffers, observation_space=to_gym_space(ds.observation_space),
                                              action_space=to_gym_space(ds.action_space), **kwargs)


def write_hdf5(ds: TabularDataSet, path: str | os.PathLike[str]) -> None:
    """Write ``ds`` to the HDF5 file ``path`` with D4RL's flat keys (and the MDP in its attributes)."""
    h5py = _need("h5py")
    flat = ds.to_episodes(flat=True)
    meta = {"observation_space": space_to_dict(ds.observation_space), "action_space": space_to_dict(ds.action_space),
            "gamma": ds.gamma, "horizon": ds.horizon, "obj_name": ds.obj_name, "seeder": ds.seeder,
            "action_shape": list(ds.get_actions().shape[1:])}
    with h5py.File(path, "w") as fh:
        for key, value in flat.items():
            fh.create_dataset(key, data=np.asarray(value))
        fh.attrs[_ATTR] = json.dumps(meta)


def read_hdf5(path: str | os.PathLike[str], gamma: float | None = None, horizon: float | None = None,
              obj_name: str | None = None, observation_space: Any = None, action_space: Any = None) -> TabularDataSet:
    """A :class:`TabularDataSet` from an HDF5 file with D4RL's flat keys (written by :func:`write_hdf5` or by D4RL).

    Args:
        gamma, horizon, obj_name, observation_space, action_space (None): the file's own (written by
            :func:`write_hdf5`) or, for a foreign file, gamma 0.99, the longest episode, the file
            name, and spaces spanning the data.

    Raises:
        DataSetError: h5py missing, or a file without ``observations``, ``actions`` and ``rewards``.
    """
    h5py = _need("h5py")
    with h5py.File(path, "r") as fh:
        data = normalise_flat_keys({k: fh[k][()] for k in fh.keys() if isinstance(fh[k], h5py.Dataset)})
        raw = fh.attrs.get(_ATTR)
    missing = [k for k in ("observations", "actions", "rewards") if k not in data]
    if missing:
        raise DataSetError(f"HDF5 file {str(path)!r} lacks the D4RL key(s) {missing} (it has {sorted(data)}).")
    meta = json.loads(raw) if raw is not None else {}
    actions = data["actions"]
    if meta.get("action_shape") is not None and actions.ndim == 1:
        actions = actions.reshape((len(actions), *meta["action_shape"]))
    obs_space = observation_space or (space_from_dict(meta["observation_space"]) if meta else None)
    act_space = action_space or (space_from_dict(meta["action_space"]) if meta else None)
    return TabularDataSet.from_episodes(
        observations=data["observations"], actions=actions, rewards=data["rewards"],
        terminations=data.get("terminations"), truncations=data.get("truncations"),
        next_observations=data.get("next_observations"), observation_space=obs_space, action_space=act_space,
        gamma=gamma if gamma is not None else meta.get("gamma", 0.99),
        horizon=horizon if horizon is not None else meta.get("horizon"),
        obj_name=obj_name or meta.get("obj_name") or str(path).rsplit("/", 1)[-1].rsplit(".", 1)[0],
        seeder=meta.get("seeder", 2))
