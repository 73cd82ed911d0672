"""Datasets: :class:`BaseDataSet` and :class:`TabularDataSet`, with a lossless Parquet form.

A :class:`TabularDataSet` holds six column arrays (states, actions, rewards, next_states, absorbing,
last) with the spaces, gamma and horizon of the MDP.  ``dataset`` gives MushroomRL's list-of-tuples
form and accepts one; :meth:`TabularDataSet.from_episodes` / :meth:`TabularDataSet.to_episodes` the
Minari / D4RL layout (see :mod:`arlo_dag.units.episodes`; Minari and HDF5 files:
:mod:`arlo_dag.units.dataset_io`).  :func:`write_parquet` / :func:`read_parquet` round-trip it
exactly (dtypes, shapes, NaN for missing values), one scalar column per state/action dimension.

The ``absorbing`` and ``last`` flags are booleans: 0/1 values given in another dtype (float64, as
older cache entries hold them) are stored as booleans; flags holding NaN (missing) are kept as
floats, for a data-preparation block to refuse; any other value is refused.
"""

import json
from typing import Any, Literal, overload

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from numpy.typing import ArrayLike

from arlo_dag.core.errors import ArloTypeError, DataSetError
from arlo_dag.core.spaces import check_space, is_discrete, make_discrete, space_from_dict, space_to_dict
from arlo_dag.core.unit import AbstractUnit
from arlo_dag.units.episodes import arrays_from_episodes, as_flags, box_around, episodes_from_arrays, flat_from_arrays

__all__ = ["BaseDataSet", "TabularDataSet", "write_parquet", "read_parquet"]

COLUMNS = ("states", "actions", "rewards", "next_states", "absorbing", "last")
_PARQUET_META_KEY = b"arlo_dag.tabular_dataset"


class BaseDataSet(AbstractUnit):
    """Base of every kind of dataset.

    Args:
        observation_space, action_space (mushroom_rl Box/Discrete): the spaces of the MDP.
        discrete_actions, discrete_observations (bool): whether the spaces are Discrete.
        gamma (float): discount factor in [0, 1].
        horizon (int): positive horizon.
    """

    def __init__(self, observation_space: Any, action_space: Any, discrete_actions: bool, discrete_observations: bool,
                 gamma: float, horizon: float,
                 obj_name: str, seeder: int = 2, log_mode: str = "console", checkpoint_log_path: str | None = None,
                 verbosity: int = 3, n_jobs: int = 1,
                 job_type: str = "process") -> None:
        super().__init__(obj_name=obj_name, seeder=seeder, log_mode=log_mode,
                         checkpoint_log_path=checkpoint_log_path, verbosity=verbosity, n_jobs=n_jobs,
                         job_type=job_type)
        self.observation_space = check_space(observation_space, f"{obj_name}.observation_space")
        self.action_space = check_space(action_space, f"{obj_name}.action_space")
        if bool(discrete_actions) != is_discrete(action_space):
            raise DataSetError(f"'{obj_name}': 'discrete_actions' is {discrete_actions} but the action space is "
                               f"{type(action_space).__name__}.")
        if bool(discrete_observations) != is_discrete(observation_space):
            raise DataSetError(f"'{obj_name}': 'discrete_observations' is {discrete_observations} but the "
                               f"observation space is {type(observation_space).__name__}.")
        self.discrete_actions = bool(discrete_actions)
        self.discrete_observations = bool(discrete_observations)
        if not isinstance(gamma, (int, float, np.floating)) or not 0 <= gamma <= 1:
            raise DataSetError(f"'{obj_name}': 'gamma' must be a float in [0, 1], got {gamma!r}.")
        if isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)) or horizon < 1:
            raise DataSetError(f"'{obj_name}': 'horizon' must be a positive int, got {horizon!r}.")
        self.gamma = float(gamma)
        self.horizon = int(horizon)

    @property
    def info(self) -> Any:
        """MushroomRL's ``MDPInfo`` for this dataset's MDP."""
        from mushroom_rl.core import MDPInfo  # mushroom_rl.core imports torch: only when asked

        return MDPInfo(self.observation_space, self.action_space, self.gamma, self.horizon)


class TabularDataSet(BaseDataSet):
    """A dataset of transitions stored as column arrays.

    Args:
        dataset (list, None): MushroomRL's list of ``(state, action, reward, next_state, absorbing,
            last)`` tuples; or None for an empty dataset filled later (``dataset = ...`` or
            :meth:`from_arrays`).
        observation_space, action_space, discrete_actions, discrete_observations, gamma, horizon,
            obj_name, seeder (int, 2): see :class:`BaseDataSet`; the other unit arguments (``log_mode``,
            ``checkpoint_log_path``, ``verbosity``, ``n_jobs``, ``job_type``) by keyword, passed on as
            ``**unit_args``.

    The columns are checked against the spaces when the dataset is built and whenever it is used
    (:meth:`parse_data`, the ``get_*`` methods, :attr:`columns`, a block's ``learn()``), not when
    ``dataset`` or ``observation_space`` is assigned afterwards: the ARLO reference treats them as plain members,
    so they may be reassigned in either order.

    Raises:
        DataSetError: when the columns have different lengths or shapes that do not match the spaces.
    """

    def __init__(self, dataset: Any, observation_space: Any, action_space: Any, discrete_actions: bool,
                 discrete_observations: bool, gamma: float,
                 horizon: float, obj_name: str, seeder: int = 2, **unit_args: Any) -> None:
        super().__init__(observation_space=observation_space, action_space=action_space,
                         discrete_actions=discrete_actions, discrete_observations=discrete_observations,
                         gamma=gamma, horizon=horizon, obj_name=obj_name, seeder=seeder, **unit_args)
        # the six columns, or None: the methods that read them call _require_data first
        self._columns: Any = None
        if dataset is not None:
            self._assign_samples(dataset)
            self.check_consistency()

    # -- construction -------------------------------------------------------------------------------
    @classmethod
    def from_arrays(cls, states: ArrayLike, actions: ArrayLike, rewards: ArrayLike, next_states: ArrayLike,
                    absorbing: ArrayLike, last: ArrayLike, *, like: "TabularDataSet | None" = None,
                    **kwargs: Any) -> "TabularDataSet":
        """Build a dataset from six arrays.

        Args:
            like (TabularDataSet, None): copy spaces, gamma, horizon and name from this dataset;
                otherwise pass them as keyword arguments as in the initialiser.
        """
        if like is not None:
            kwargs = {**like.meta_kwargs(), **kwargs}
        out = cls(dataset=None, **kwargs)
        out.set_arrays(states, actions, rewards, next_states, absorbing, last)
        return out

    @classmethod
    def from_episodes(cls, observations: ArrayLike, actions: ArrayLike, rewards: ArrayLike,
                      terminations: ArrayLike | None = None, truncations: ArrayLike | None = None, *,
                      next_observations: ArrayLike | None = None, observation_space: Any = None,
                      action_space: Any = None, gamma: float = 0.99, horizon: float | None = None,
                      obj_name: str = "episodes", seeder: int = 2, **kwargs: Any) -> "TabularDataSet":
        """Build a dataset from episodes in the Minari / D4RL layout (:mod:`arlo_dag.units.episodes`).

        Args:
            observations, actions, rewards: per-episode lists (Minari: ``T + 1`` observations per
                episode) or flat arrays (D4RL).
            terminations, truncations (None): per step; they become ``absorbing`` (terminations)
                and ``last`` (either).  None: all False.
            next_observations (None): flat layout: the next states (D4RL's ``next_observations``).
            observation_space, action_space (mushroom_rl Box/Discrete, None): None: a Box spanning
                the observed states; for actions, a Discrete over ``0..max`` when they are integers,
                else a Box spanning them.
            gamma (float, 0.99), horizon (int, None: the longest episode), obj_name ('episodes'),
                seeder (2), and any other initialiser argument.

        Raises:
            DataSetError: rows that do not line up, flags that are not booleans, no transitions, or
                data outside the given spaces' shapes.
        """
        cols = arrays_from_episodes(observations, actions, rewards, terminations, truncations, next_observations)
        states, acts = cols[0], cols[1]
        if observation_space is None:
            observation_space = box_around(np.concatenate([states, cols[3]]))
        if action_space is None:
            action_space = make_discrete(int(acts.max()) + 1) if np.issubdtype(acts.dtype, np.integer) else \
                box_around(acts)
        if horizon is None:
            ends = np.flatnonzero(cols[5])
            horizon = int(np.diff(np.concatenate([[-1], ends])).max()) if len(ends) else len(states)
        return cls.from_arrays(*cols, observation_space=observation_space, action_space=action_space,
                               discrete_actions=is_discrete(action_space),
                               discrete_observations=is_discrete(observation_space), gamma=gamma, horizon=horizon,
                               obj_name=obj_name, seeder=seeder, **kwargs)

    @overload
    def to_episodes(self, flat: Literal[False] = False) -> list[dict[str, np.ndarray]]: ...

    @overload
    def to_episodes(self, flat: Literal[True]) -> dict[str, np.ndarray]: ...

    def to_episodes(self, flat: bool = False) -> list[dict[str, np.ndarray]] | dict[str, np.ndarray]:
        """The transitions in the Minari layout (a list of per-episode dicts) or, with ``flat``, the
        D4RL one (a dict of arrays with ``next_observations``); see :mod:`arlo_dag.units.episodes`.

        Discrete actions of shape ``(N, 1)`` are given as ``(N,)`` (Minari's and Gymnasium's form).

        Raises:
            DataSetError: no data; for the Minari layout, transitions that do not chain into episodes.
        """
        states, actions, rewards, next_states, absorbing, last = self.parse_data()
        if self.discrete_actions and actions.ndim == 2 and actions.shape[1] == 1:
            actions = actions[:, 0]
        if flat:
            return flat_from_arrays(states, actions, rewards, next_states, absorbing, last)
        return episodes_from_arrays(states, actions, rewards, next_states, absorbing, last)

    def meta_kwargs(self) -> dict[str, Any]:
        """The initialiser keyword arguments other than ``dataset``."""
        return dict(observation_space=self.observation_space, action_space=self.action_space,
                    discrete_actions=self.discrete_actions, discrete_observations=self.discrete_observations,
                    gamma=self.gamma, horizon=self.horizon, obj_name=self.obj_name, seeder=self.seeder)

    def set_arrays(self, states: ArrayLike, actions: ArrayLike, rewards: ArrayLike, next_states: ArrayLike,
                   absorbing: ArrayLike, last: ArrayLike) -> None:
        """Set the six columns (checked against each other and against the observation space).

        Raises:
            DataSetError: a scalar column, columns of different lengths, states and next states of
                different shapes, states whose shape is not the observation space's.
        """
        self._set_columns(states, actions, rewards, next_states, absorbing, last)
        self.check_consistency()

    def _set_columns(self, states, actions, rewards, next_states, absorbing, last):
        cols = dict(zip(COLUMNS, (states, actions, rewards, next_states, absorbing, last)))
        arrays = {}
        for name, value in cols.items():
            arr = np.asarray(value)
            if arr.ndim == 0:
                raise DataSetError(f"'{self.obj_name}': column '{name}' must be an array, got a scalar.")
            if name in ("states", "actions", "next_states") and arr.ndim == 1:
                arr = arr.reshape(-1, 1)
            if name in ("rewards", "absorbing", "last") and arr.ndim != 1:
                arr = arr.reshape(len(arr), -1)
                if arr.shape[1] != 1:
                    raise DataSetError(f"'{self.obj_name}': column '{name}' must be one value per sample.")
                arr = arr[:, 0]
            if name in ("absorbing", "last"):
                arr = as_flags(arr, name, self.obj_name)
            arrays[name] = arr
        lengths = {k: len(v) for k, v in arrays.items()}
        if len(set(lengths.values())) != 1:
            raise DataSetError(f"'{self.obj_name}': columns have different lengths: {lengths}.")
        if arrays["states"].shape[1:] != arrays["next_states"].shape[1:]:
            raise DataSetError(f"'{self.obj_name}': 'states' shape {arrays['states'].shape} and 'next_states' "
                               f"shape {arrays['next_states'].shape} differ.")
        self._columns = arrays

    def check_consistency(self) -> bool:
        """Check that the states fit the current ``observation_space``.

        Raises:
            DataSetError: states (or next states) whose shape is not the observation space's.
        """
        if not self._columns or len(self) == 0:
            return True
        obs_shape = tuple(self.observation_space.shape)
        for col in ("states", "next_states"):
            shape = self._columns[col].shape[1:]
            if shape != obs_shape:
                raise DataSetError(f"'{self.obj_name}': {col} have shape {shape} but the observation space has "
                                   f"shape {obs_shape}.")
        return True

    # -- MushroomRL form ------------------------------------------------------------------------------
    @property
    def dataset(self) -> list[tuple[Any, ...]] | None:
        """The list of ``(state, action, reward, next_state, absorbing, last)`` tuples MushroomRL uses."""
        if self._columns is None:
            return None
        c = self._columns
        return [(c["states"][i], c["actions"][i], float(c["rewards"][i]), c["next_states"][i],
                 bool(c["absorbing"][i]), bool(c["last"][i])) for i in range(len(self))]

    @dataset.setter
    def dataset(self, value: Any) -> None:
        """Assign MushroomRL's list of samples; checked against the spaces when next used."""
        self._assign_samples(value)

    def _assign_samples(self, value):
        if value is None:
            self._columns = None
            return
        if not isinstance(value, (list, tuple)):
            raise ArloTypeError(f"'{self.obj_name}': 'dataset' must be a list of 6-tuples, got {type(value).__name__}.")
        if len(value) == 0:
            raise DataSetError(f"'{self.obj_name}': 'dataset' is empty.")
        bad = [i for i, s in enumerate(value[:1000]) if len(s) != 6]
        if bad:
            raise DataSetError(f"'{self.obj_name}': sample {bad[0]} has {len(value[bad[0]])} entries, expected 6.")
        self._set_columns(*(np.array([s[k] for s in value], dtype=None) for k in range(6)))

    def tuples_to_lists(self) -> list[list[Any]]:
        """MushroomRL's samples as lists (the reference's mutable form)."""
        return [list(s) for s in self.dataset]  # type: ignore[union-attr]  # None raises, as in the reference

    @staticmethod
    def arrays_as_data(states: ArrayLike, actions: ArrayLike, rewards: ArrayLike, next_states: ArrayLike,
                       absorbings: ArrayLike, lasts: ArrayLike) -> list[tuple[Any, ...]]:
        """MushroomRL's list of samples from six arrays (``mushroom_rl.utils.dataset.arrays_as_dataset``)."""
        from mushroom_rl.utils.dataset import arrays_as_dataset

        return arrays_as_dataset(states, actions, rewards, next_states, np.asarray(absorbings),
                                 np.asarray(lasts))

    def parse_data(self) -> tuple[np.ndarray, ...]:
        """The six arrays: states, actions, rewards, next_states, absorbing, last."""
        self._require_data()
        return tuple(self._columns[k] for k in COLUMNS)

    def _require_data(self):
        if self._columns is None:
            raise DataSetError(f"'{self.obj_name}' holds no data.")
        self.check_consistency()

    def get_states(self) -> np.ndarray:
        return self.parse_data()[0]

    def get_actions(self) -> np.ndarray:
        return self.parse_data()[1]

    def get_rewards(self) -> np.ndarray:
        return self.parse_data()[2]

    def get_next_states(self) -> np.ndarray:
        return self.parse_data()[3]

    def get_absorbing(self) -> np.ndarray:
        return self.parse_data()[4]

    def get_episode_terminals(self) -> np.ndarray:
        return self.parse_data()[5]

    @property
    def columns(self) -> dict[str, np.ndarray]:
        """A dict of the six column arrays (not copies: do not mutate them)."""
        self._require_data()
        return dict(self._columns)

    def copy_with(self, **columns: ArrayLike) -> "TabularDataSet":
        """A new dataset with some columns (and/or ``observation_space``...) replaced; inputs untouched.

        Args:
            **columns: any of the columns ``states``, ``actions``, ``rewards``, ``next_states``,
                ``absorbing``, ``last`` and of the initialiser's other arguments (:meth:`meta_kwargs`:
                ``observation_space``, ``action_space``, ``discrete_actions``, ``discrete_observations``,
                ``gamma``, ``horizon``, ``obj_name``, ``seeder``).

        Raises:
            DataSetError: an unknown name (the message lists the valid ones), or columns that do not
                fit (see :meth:`set_arrays`).
        """
        allowed_meta = set(self.meta_kwargs())
        unknown = sorted(k for k in columns if k not in COLUMNS and k not in allowed_meta)
        if unknown:
            raise DataSetError(f"'{self.obj_name}'.copy_with: unknown column(s) {unknown}; the columns are "
                               f"{list(COLUMNS)} and the other arguments {sorted(allowed_meta)}.")
        meta = {k: columns.pop(k) for k in list(columns) if k not in COLUMNS}
        arrays = {**self.columns, **columns}
        return type(self).from_arrays(*(arrays[k] for k in COLUMNS), like=self, **meta)

    def subsample(self, indices: Any) -> "TabularDataSet":
        """A new dataset with the samples at ``indices``."""
        return self.copy_with(**{k: v[indices] for k, v in self.columns.items()})

    def __len__(self) -> int:
        return 0 if self._columns is None else len(self._columns["rewards"])

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, TabularDataSet) or len(self) != len(other):
            return False
        if space_to_dict(self.observation_space) != space_to_dict(other.observation_space):
            return False
        if space_to_dict(self.action_space) != space_to_dict(other.action_space):
            return False
        if (self.gamma, self.horizon) != (other.gamma, other.horizon):
            return False
        if self._columns is None or other._columns is None:
            return self._columns is other._columns
        return all(self._columns[k].dtype == other._columns[k].dtype
                   and np.array_equal(self._columns[k], other._columns[k], equal_nan=True) for k in COLUMNS)

    __hash__ = None  # type: ignore[assignment]  # mutable: not hashable

    def __repr__(self) -> str:
        return (f"TabularDataSet(obj_name={self.obj_name!r}, n_samples={len(self)}, "
                f"obs={space_to_dict(self.observation_space)['type']}, "
                f"actions={space_to_dict(self.action_space)['type']}, gamma={self.gamma}, horizon={self.horizon})")


# -- Parquet ------------------------------------------------------------------------------------------
def _to_table(ds):
    ds._require_data()
    fields, meta_cols = {}, {}
    for name, arr in ds.columns.items():
        meta_cols[name] = {"dtype": arr.dtype.str, "shape": list(arr.shape[1:])}
        flat = arr.reshape(len(arr), -1) if arr.ndim > 1 else arr
        if arr.ndim > 1:
            for j in range(flat.shape[1]):
                fields[f"{name}_{j}"] = flat[:, j]
        else:
            fields[name] = flat
    meta = {"columns": meta_cols, "observation_space": space_to_dict(ds.observation_space),
            "action_space": space_to_dict(ds.action_space), "gamma": ds.gamma, "horizon": ds.horizon,
            "obj_name": ds.obj_name, "seeder": ds.seeder, "n_samples": len(ds)}
    table = pa.table({k: pa.array(v) for k, v in fields.items()})
    return table.replace_schema_metadata({_PARQUET_META_KEY: json.dumps(meta).encode()})


def write_parquet(ds: "TabularDataSet", path_or_file: Any) -> None:
    """Write a :class:`TabularDataSet` to Parquet (a path or a writable binary file object)."""
    pq.write_table(_to_table(ds), path_or_file)


def read_parquet(path_or_file: Any) -> "TabularDataSet":
    """Read a :class:`TabularDataSet` written by :func:`write_parquet`.

    Raises:
        DataSetError: when the file is not an arlo_dag dataset.
    """
    table = pq.read_table(path_or_file)
    raw = (table.schema.metadata or {}).get(_PARQUET_META_KEY)
    if raw is None:
        raise DataSetError("This Parquet file was not written by arlo_dag (no dataset metadata).")
    meta = json.loads(raw)
    n = meta["n_samples"]
    arrays = {}
    for name, info in meta["columns"].items():
        dtype, shape = np.dtype(info["dtype"]), tuple(info["shape"])
        if shape:
            width = int(np.prod(shape))
            flat = np.empty((n, width), dtype=dtype)
            for j in range(width):
                flat[:, j] = table.column(f"{name}_{j}").to_numpy(zero_copy_only=False)
            arrays[name] = flat.reshape((n,) + shape)
        else:
            arrays[name] = table.column(name).to_numpy(zero_copy_only=False).astype(dtype, copy=False)
    obs, act = space_from_dict(meta["observation_space"]), space_from_dict(meta["action_space"])
    return TabularDataSet.from_arrays(
        *(arrays[k] for k in COLUMNS), observation_space=obs, action_space=act,
        discrete_actions=meta["action_space"]["type"] == "Discrete",
        discrete_observations=meta["observation_space"]["type"] == "Discrete",
        gamma=meta["gamma"], horizon=meta["horizon"], obj_name=meta["obj_name"], seeder=meta["seeder"])
