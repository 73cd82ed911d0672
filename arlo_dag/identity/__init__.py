"""Identity: what a stage's cache key is made of, the hashes of values and of code.

What it offers (loaded on first use, PEP 562): :func:`hash_value` (the content hash of a value),
:func:`code_fingerprint` (the hash of a function or class and of the code it reaches),
:func:`register_hasher` (how values of a type of yours hash), :class:`Unhashable` (raised for a value
that has no stable hash) and :class:`MemoDict` (the memo caches the hasher keeps, see
:mod:`arlo_dag.core.session`).  The submodules (``arlo_dag.identity.hashing``, ``.code_walk``, ...) have
their own ``__all__``.
"""

from arlo_dag.core.lazy_exports import lazy_face

# module -> the public names it defines (the top level, arlo_dag, offers those a pipeline file is written with)
_EXPORTS = {
    "arlo_dag.identity.hashing": ["hash_value", "Unhashable", "register_hasher", "MemoDict", "code_fingerprint"],
}

__all__, __getattr__, __dir__ = lazy_face(globals(), _EXPORTS)
