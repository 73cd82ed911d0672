"""What a block library registers with the framework: ``arlo_dag`` never imports its library
(``stages``, or a user's own package); the library fills this registry when it is imported.

Default tuner dictionaries, used by :class:`~arlo_dag.AutoModelGeneration` when it is given
no ``tuner_blocks_dict``::

    from arlo_dag.blocks.registry import register_default_tuners

    def offline_with_env(seeder, n_agents, n_generations, logger):
        return {"offline_fqi_env": TunerGenetic(...)}   # {name: Tuner}

    register_default_tuners("offline_env", offline_with_env)

Kinds (:data:`DEFAULT_TUNER_KINDS`): ``'offline_env'`` (an offline problem with an environment),
``'offline_dataset'`` (offline, a dataset only) and ``'online'``.  A factory is called with
``seeder``, ``n_agents``, ``n_generations`` (for genetic tuners) and ``logger`` (None or an object
with ``info(msg)``: say there what was skipped) and returns ``{name: Tuner}``.  Registering a kind
again replaces its factory.
"""

from collections.abc import Callable
from typing import Any

from arlo_dag.core.errors import ArloTypeError, ArloValueError
from arlo_dag.core.session import current_session

__all__ = ["DEFAULT_TUNER_KINDS", "register_default_tuners", "default_tuner_factory", "default_tuner_kind"]

DEFAULT_TUNER_KINDS = ("offline_env", "offline_dataset", "online")

# Read when a plan is built, never by a stage: the tuners a factory builds enter the cache keys as
# params, so the hasher skips the registry itself (it fills as libraries are imported).
_DEFAULT_TUNERS = current_session().memo("blocks.registry.default_tuners", kind="state")  # a registry, not a cache


def _check_kind(kind):
    if kind not in DEFAULT_TUNER_KINDS:
        raise ArloValueError(f"default tuners: 'kind' must be one of {DEFAULT_TUNER_KINDS}, got {kind!r}.")


def register_default_tuners(kind: str, factory: Callable[..., Any]) -> Callable[..., Any]:
    """Register ``factory(seeder, n_agents, n_generations, logger) -> {name: Tuner}`` as the default
    tuner dictionary of problems of ``kind``.

    Raises:
        ArloValueError: an unknown ``kind``.
        ArloTypeError: ``factory`` is not callable.
    """
    _check_kind(kind)
    if not callable(factory):
        raise ArloTypeError(f"register_default_tuners: 'factory' must be callable, got {type(factory).__name__}.")
    _DEFAULT_TUNERS[kind] = factory
    return factory


def default_tuner_factory(kind: str) -> Callable[..., Any] | None:
    """The factory registered for ``kind`` (None when none is).

    Raises:
        ArloValueError: an unknown ``kind``.
    """
    _check_kind(kind)
    return _DEFAULT_TUNERS.get(kind)


def default_tuner_kind(online: bool, has_env: bool) -> str:
    """The kind of a problem: 'online', else 'offline_env' with an environment, else 'offline_dataset'."""
    if online:
        return "online"
    return "offline_env" if has_env else "offline_dataset"
