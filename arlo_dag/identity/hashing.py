"""Content hashing for cache keys (the cache's identity model is described in ``docs/cache.md``).

:func:`hash_value` gives a stable sha256 of a value built from what it *is* — never from its pickle
bytes, never from ``hash()`` or ``id()`` — so that two processes (any ``PYTHONHASHSEED``) agree:

- JSON scalars, lists, tuples, dicts (keys sorted), sets (elements sorted): canonically;
- numpy arrays and scalars, torch tensors: dtype, shape and bytes; numpy generators: their state;
- **code** (functions, lambdas, closures, classes, bound methods): by what it does and everything it
  reaches, found through the code objects themselves (see :mod:`arlo_dag.identity.code_identity`): the
  bytecode and constants, default values, closure cells, and every global, attribute or imported
  module it reads — recursively through project and user code (helpers, base classes, methods,
  module-level constants), while library code is identified by its distribution and version.  Code
  with no source file (a notebook, ``python -c``, ``exec``) is covered the same way;
- ``functools.partial``: function, arguments and keywords;
- objects that define ``__arlo_hash__()``: their class plus what it returns (EnvSpec, datasets,
  metrics, blocks);
- other objects of pure-Python classes (dataclasses, ``__slots__``, scikit-learn estimators,
  ``nn.Module``): their class plus their whole state;
- types registered with :func:`register_hasher` (a :func:`functools.singledispatch` registry).

Anything else — an object whose state lives in C (a lock, an open file, a C-extension object) — is
:class:`Unhashable`: the engine then runs the stage without caching it and says why.  Nothing is
ever guessed from a partial ``__dict__``.

A module-level memo (a cache whose contents never change a result) is a :class:`MemoDict`, which
the hasher skips.

The registry of value forms is :mod:`arlo_dag.identity.value_forms`; the walk over code, with its memo of
digests across walks, is :mod:`arlo_dag.identity.code_walk`.
"""

from collections.abc import Iterable, Mapping
from typing import Any

from arlo_dag.identity.code_identity import MemoDict, runtime_identity
from arlo_dag.identity.code_walk import Walk, digest_of
from arlo_dag.identity.patches import Patch, library_patches
from arlo_dag.identity.value_forms import Unhashable, register_hasher

__all__ = ["hash_value", "stage_key", "stage_key_parts", "KeyBuilder", "Unhashable", "register_hasher",
           "MemoDict", "code_fingerprint"]


def hash_value(value: Any) -> str:
    """The sha256 hex digest of ``value``'s canonical form (see the module docstring).

    Args:
        value: any value.

    Raises:
        Unhashable: when part of the value has no stable hash; the message names it.
    """
    walk = Walk()
    try:
        return digest_of(walk.canon(value))
    except RecursionError:
        raise Unhashable("value nested too deeply") from None


def code_fingerprint(obj: object) -> str:
    """The digest of a function or class and every piece of code it reaches (see :func:`hash_value`).

    Args:
        obj: a function, class, method or other callable.

    Raises:
        Unhashable: when some of that code reads a value that cannot be hashed.
    """
    walk = Walk()
    return digest_of(walk.code(obj))


class KeyBuilder:
    """Builds the keys of one plan's stages with one shared walk, so that the code the stages have in
    common (the engine, the dataset class, MushroomRL's glue...) is walked once per plan — and, across
    plans, only checked (see :mod:`arlo_dag.identity.code_walk`).  Keys do not depend on the sharing: every
    digest is the one a walk from that object alone gives.
    """

    def __init__(self) -> None:
        self._walk = Walk(trace=True)
        self._patches: list[Patch] | None = None

    def parts(self, identity: Mapping[str, Any], params: Mapping[str, Any], upstream_keys: Iterable[str],
              env_fingerprint: str | None, seed: object) -> tuple[str, dict[str, Any]]:
        """``(key, parts)`` of one stage; see :func:`stage_key_parts` (same arguments and errors)."""
        try:
            code, trace, libraries = self._traced(identity)
            param_digests: dict[str, str] = {}
            param_libraries: dict[str, list[str]] = {}
            param_traces = [trace]
            for name in sorted(params):
                try:
                    param_digests[name], param_trace, libs = self._traced(params[name])
                except Unhashable as exc:
                    raise Unhashable(f"param {name!r}: {exc}") from None
                param_traces.append(param_trace)
                if libs:
                    param_libraries[name] = libs
            patches = self._patch_digest()
        except RecursionError:
            raise Unhashable("value nested too deeply") from None
        parts: dict[str, Any] = {"code": code, "params": param_digests, "upstream": list(upstream_keys), "env": env_fingerprint,
                 "seed": str(seed), "python": runtime_identity()}
        if patches is not None:
            parts["patches"] = patches
        return digest_of(parts), {**parts, "code_trace": trace, "libraries": libraries,
                                "param_libraries": param_libraries, "observe": _observe_info(param_traces,
                                                                                            libraries, param_libraries)}

    def _patch_digest(self) -> str | None:
        """The digest of the library attributes user modules replace at import time (None when none do)."""
        if self._patches is None:
            self._patches = library_patches()
        if not self._patches:
            return None
        forms = []
        for patch in self._patches:
            try:
                forms.append([patch.where, patch.target, self._walk.canon(patch.value())])
            except Unhashable as exc:
                raise Unhashable(f"{patch.where} replaces {patch.target} at import time with a value that cannot "
                                 f"be hashed: {exc}") from None
        return digest_of(forms)

    def _traced(self, value: object) -> tuple[str, dict[str, dict[str, Any]], list[str]]:
        """``(digest, user code reached with its digests and calls, distributions used)`` of one value."""
        walk = self._walk
        walk.top = []
        digest = digest_of(walk.canon(value))
        reached = walk.reached(walk.top)
        traces = walk.trace if walk.trace is not None else {}
        trace = {n.name: traces[n.name] for n in reached if n.name in traces}
        libraries = sorted({lib for n in reached for lib in n.libs if lib})
        return digest, trace, libraries


def _observe_info(traces: Iterable[Mapping[str, Mapping[str, Any]]], libraries: Iterable[str],
                  param_libraries: Mapping[str, Iterable[str]]) -> dict[str, Any]:
    """What the engine's recording of a stage's run needs from its static key: the user modules and the
    distributions the key already covers, the run-time lookups the walk widened or could not resolve, and
    whether those ask for every loaded user module to be recorded."""
    modules: set[str] = set()
    dynamic: list[dict[str, Any]] = []
    for trace in traces:
        for entry in trace.values():
            if entry.get("module"):
                modules.add(entry["module"])
            dynamic.extend(entry.get("dynamic", ()))
    libs = set(libraries)
    for more in param_libraries.values():
        libs.update(more)
    return {"modules": sorted(modules), "libraries": sorted(libs), "dynamic": dynamic,
            "all_user_modules": any(d.get("observe") for d in dynamic)}


def stage_key_parts(identity: Mapping[str, Any], params: Mapping[str, Any], upstream_keys: Iterable[str],
                    env_fingerprint: str | None, seed: object) -> tuple[str, dict[str, Any]]:
    """The cache key of one stage run and the digests it is made of.

    Args:
        identity (dict): the stage function (hashed with all the code it reaches) under
            ``'function'``, its declared version and its block class's name.
        params (dict): the plain values the stage receives (settings that change only logging
            already removed).
        upstream_keys (list[str]): the keys of the stages it reads from, in order.
        env_fingerprint (str, None): the environment's digest (None without one).
        seed (int): the stage's seed (hashed as its ``str``).

    Returns:
        tuple: ``(key, parts)``; ``parts`` holds one digest per component (``code``, each param,
        ``upstream``, ``env``, ``seed``, ``python``), ``code_trace`` (the user code the stage
        reaches, with its digests and what each calls: what ``--explain`` compares to say which code
        changed), ``libraries`` and ``param_libraries`` (the distributions used, with versions).

    Raises:
        Unhashable: when some part cannot be hashed (the message names it).
    """
    return KeyBuilder().parts(identity, params, upstream_keys, env_fingerprint, seed)


def stage_key(identity: Mapping[str, Any], params: Mapping[str, Any], upstream_keys: Iterable[str],
              env_fingerprint: str | None, seed: object) -> str:
    """The cache key of one stage run: sha256 of all that determines its output (see ``docs/cache.md``).

    Takes the arguments of :func:`stage_key_parts` and raises what it raises.
    """
    return stage_key_parts(identity, params, upstream_keys, env_fingerprint, seed)[0]
