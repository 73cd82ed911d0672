"""Input loaders: they make the ``train_data`` and/or ``env`` each trial of a tuner learns on.

Every loader has ``returns_dataset`` / ``returns_env`` (checked against the metric by
``Tuner.is_metric_consistent_with_input_loader()`` before any trial runs) and
``get_input(blocks, n_inputs_to_load, train_data=None, env=None, seed=None)`` returning
``(list of datasets or None, list of env specs or None)``.

Beyond ARLO: ``seed`` fixes the random sub-sample, so that a tuner can hand the same input to every
trial that uses the same seed (paired comparisons, and cache hits on a rerun).  Environments are
returned as :class:`~arlo_dag.units.environment.EnvSpec` recipes: a recipe is immutable, so the "deep
copy" of the reference is the recipe itself, and every stage builds a fresh, seeded environment.
"""

from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import Any

import numpy as np

from arlo_dag.core.errors import ArloTypeError, ArloValueError
from arlo_dag.core.unit import AbstractUnit
from arlo_dag.units.dataset import BaseDataSet
from arlo_dag.units.environment import as_env_spec

__all__ = ["InputLoader", "LoadSameEnv", "LoadSameTrainData", "LoadUniformSubSampleWithReplacement",
           "LoadUniformSubSampleWithReplacementAndEnv", "LoadDifferentSizeForEachBlock",
           "LoadDifferentSizeForEachBlockAndEnv"]


class InputLoader(AbstractUnit, ABC):
    """Base of the input loaders.

    Args:
        obj_name (str): name of the loader; and the :class:`AbstractUnit` arguments (its initialiser,
            the same as the ARLO reference's).

    Members:
        returns_dataset (bool), returns_env (bool): what :meth:`get_input` returns.
    """

    returns_dataset: bool = False
    returns_env: bool = False

    @abstractmethod
    def get_input(self, blocks: Any, n_inputs_to_load: int, train_data: BaseDataSet | None = None, env: Any = None,
                  seed: int | None = None) -> tuple[list[Any] | None, list[Any] | None]:
        """Return ``(datasets, envs)``: lists of ``n_inputs_to_load`` items, or None."""

    # -- shared checks -------------------------------------------------------------------------------------
    def _check_n(self, n_inputs_to_load):
        if isinstance(n_inputs_to_load, bool) or not isinstance(n_inputs_to_load, (int, np.integer)) \
                or n_inputs_to_load < 1:
            raise ArloValueError(f"InputLoader '{self.obj_name}': 'n_inputs_to_load' must be an int >= 1, got "
                                 f"{n_inputs_to_load!r}.")
        return int(n_inputs_to_load)

    def _check_data(self, train_data):
        if train_data is None:
            raise ArloValueError(f"InputLoader '{self.obj_name}' ({type(self).__name__}) needs 'train_data' and got "
                                 "None.")
        if not isinstance(train_data, BaseDataSet):
            raise ArloTypeError(f"InputLoader '{self.obj_name}': 'train_data' must be a TabularDataSet, got "
                                f"{type(train_data).__name__}.")
        if len(train_data) == 0:  # type: ignore[arg-type]  # every dataset kind has a length
            raise ArloValueError(f"InputLoader '{self.obj_name}': 'train_data' is empty.")

    def _check_env(self, env):
        if env is None:
            raise ArloValueError(f"InputLoader '{self.obj_name}' ({type(self).__name__}) needs an 'env' and got None.")
        return as_env_spec(env, f"{self.obj_name}.env")

    def _rng(self, seed):
        return self.local_prng if seed is None else np.random.default_rng(seed)

    def _subsample(self, train_data, size, rng):
        idx = rng.integers(0, len(train_data), size=int(size))
        return train_data.subsample(idx)


class LoadSameEnv(InputLoader):
    """``n_inputs_to_load`` times the same environment recipe; no dataset."""

    returns_dataset = False
    returns_env = True

    def get_input(self, blocks: Any, n_inputs_to_load: int, train_data: BaseDataSet | None = None, env: Any = None,
                  seed: int | None = None) -> tuple[list[Any] | None, list[Any] | None]:
        """Returns ``(None, [env] * n)``.  Raises ArloValueError when ``env`` is None."""
        n = self._check_n(n_inputs_to_load)
        spec = self._check_env(env)
        return None, [spec] * n


class LoadSameTrainData(InputLoader):
    """``n_inputs_to_load`` times the same dataset; no environment.

    The dataset is immutable to stages, so it is not copied (and every trial's input has the same
    cache key: nothing upstream of the tuned block is recomputed).
    """

    returns_dataset = True
    returns_env = False

    def get_input(self, blocks: Any, n_inputs_to_load: int, train_data: BaseDataSet | None = None, env: Any = None,
                  seed: int | None = None) -> tuple[list[Any] | None, list[Any] | None]:
        """Returns ``([train_data] * n, None)``.  Raises ArloValueError when ``train_data`` is None."""
        n = self._check_n(n_inputs_to_load)
        self._check_data(train_data)
        return [train_data] * n, None


class LoadUniformSubSampleWithReplacement(InputLoader):
    """Uniform sub-samples with replacement of ``single_split_length`` samples; no environment.

    Args:
        single_split_length (int): samples in each sub-sampled dataset (>= 1).
        (and the :class:`InputLoader` arguments: ``seeder``, then the others by keyword)

    Raises:
        ArloValueError: ``single_split_length`` not an int >= 1.
    """

    returns_dataset = True
    returns_env = False

    def __init__(self, obj_name: str, single_split_length: int, seeder: int = 2, **unit_args: Any) -> None:
        super().__init__(obj_name=obj_name, seeder=seeder, **unit_args)
        if isinstance(single_split_length, bool) or not isinstance(single_split_length, (int, np.integer)) \
                or single_split_length < 1:
            raise ArloValueError(f"InputLoader '{obj_name}': 'single_split_length' must be an int >= 1, got "
                                 f"{single_split_length!r}.")
        self.single_split_length = int(single_split_length)

    def get_input(self, blocks: Any, n_inputs_to_load: int, train_data: BaseDataSet | None = None, env: Any = None,
                  seed: int | None = None) -> tuple[list[Any] | None, list[Any] | None]:
        """Returns ``(datasets, None)``; with ``seed`` the sub-samples are fixed by it."""
        n = self._check_n(n_inputs_to_load)
        self._check_data(train_data)
        rng = self._rng(seed)
        return [self._subsample(train_data, self.single_split_length, rng) for _ in range(n)], None


class _AndEnvMixin:
    """The "...AndEnv" loaders: their dataset loader's datasets, each paired with the environment."""

    _check_env: Callable[[Any], Any]  # InputLoader's, the class this is mixed into

    def get_input(self, blocks: Any, n_inputs_to_load: int, train_data: BaseDataSet | None = None, env: Any = None,
                  seed: int | None = None) -> tuple[list[Any] | None, list[Any] | None]:
        """Returns ``(datasets, envs)``.  Raises ArloValueError when ``train_data`` or ``env`` is None."""
        spec = self._check_env(env)
        datasets, _ = super().get_input(  # type: ignore[misc]  # the dataset loader mixed in after this
            blocks, n_inputs_to_load, train_data=train_data, seed=seed)
        return datasets, [spec] * len(datasets)


class LoadUniformSubSampleWithReplacementAndEnv(_AndEnvMixin, LoadUniformSubSampleWithReplacement):
    """:class:`LoadUniformSubSampleWithReplacement` plus the environment."""

    returns_dataset = True
    returns_env = True


def _n_train_samples_of(block, loader_name):
    """The ``n_train_samples`` value of a block (or of the last block of a pipeline that has one)."""
    candidates = list(getattr(block, "list_of_block_objects", None) or [block])
    for b in reversed(candidates):
        hp = getattr(b, "n_train_samples", None)
        if hp is None:
            hp = (b.get_params() or {}).get("n_train_samples")
        if hp is not None:
            value = getattr(hp, "current_actual_value", hp)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise ArloValueError(f"InputLoader '{loader_name}': block '{b.obj_name}' has 'n_train_samples' "
                                     f"{value!r}; expected an int >= 1.")
            return int(value)
    raise ArloValueError(f"InputLoader '{loader_name}' needs blocks with 'n_train_samples' (offline model generation "
                         f"blocks); block '{getattr(block, 'obj_name', block)}' has none.")


class LoadDifferentSizeForEachBlock(InputLoader):
    """Uniform sub-samples with replacement, each of its block's ``n_train_samples``; no env.

    ``blocks`` must hold ``n_inputs_to_load`` blocks (or one, used for every input).
    """

    returns_dataset = True
    returns_env = False

    def get_input(self, blocks: Any, n_inputs_to_load: int, train_data: BaseDataSet | None = None, env: Any = None,
                  seed: int | None = None) -> tuple[list[Any] | None, list[Any] | None]:
        """Returns ``(datasets, None)``.

        Raises:
            ArloValueError: no ``train_data``; ``blocks`` of the wrong length; a block without
                ``n_train_samples``.
        """
        n = self._check_n(n_inputs_to_load)
        self._check_data(train_data)
        blocks = list(blocks) if isinstance(blocks, (list, tuple)) else [blocks]
        if len(blocks) == 1:
            blocks = blocks * n
        if len(blocks) != n:
            raise ArloValueError(f"InputLoader '{self.obj_name}': got {len(blocks)} blocks for {n} inputs; expected "
                                 "one block per input (or a single block).")
        sizes = [_n_train_samples_of(b, self.obj_name) for b in blocks]
        rng = self._rng(seed)
        return [self._subsample(train_data, s, rng) for s in sizes], None


class LoadDifferentSizeForEachBlockAndEnv(_AndEnvMixin, LoadDifferentSizeForEachBlock):
    """:class:`LoadDifferentSizeForEachBlock` plus the environment."""

    returns_dataset = True
    returns_env = True
