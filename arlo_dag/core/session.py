"""The process's :class:`Session`: the memo caches and process state that outlive one run, in one place.

The engine keeps a few things between runs of one process: caches whose contents never change a
result (a module's code digest, a file's sha256 while its size and mtime hold, a store's measured write
speed) and process state (the background writer's pool, the lease heartbeat, point counters).  Each is
a :class:`MemoDict` that a module asks the session for by name, at import::

    _DIGESTS = current_session().memo("identity.file_digests")

rather than a dict of its own, so a reader finds them all in :meth:`Session.memos`, a test or a
long-lived worker can empty the caches (:meth:`Session.clear`), and the cache keys' walk skips them
(a :class:`MemoDict`'s contents are never hashed).

A memo is emptied in place, so a module's reference to it stays valid.  Process state (``kind="state"``)
holds live objects (a thread pool, a lock) and is left alone by :meth:`Session.clear`; it is listed all
the same.
"""

from __future__ import annotations

import copy
import threading
from typing import Any

__all__ = ["MemoDict", "Session", "current_session"]


class MemoDict(dict):  # type: ignore[type-arg]  # keys and values vary by memo
    """A dict used as a memo cache or as process state: the hasher skips its contents.

    Use it only for contents that never change a result (memoised signatures, digests, counters).
    Ask :meth:`Session.memo` for one rather than building it at module level, so the session lists it.
    """


class Session:
    """The memo caches and process state of one process, by name.

    Args: none.  The process has one, :func:`current_session`; a test may build its own.
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._memos: dict[str, tuple[MemoDict, str, dict[str, Any]]] = {}

    def memo(self, name: str, kind: str = "cache", **initial: Any) -> MemoDict:
        """The memo called ``name``, made on first use with ``initial`` as its contents.

        Args:
            name (str): a dotted name that says whose it is (``"identity.file_digests"``).
            kind (str, 'cache'): ``'cache'`` (emptied by :meth:`clear`) or ``'state'`` (live process
                state: a pool, a lock, counters; never cleared).
            **initial: the contents it starts with (and goes back to on :meth:`clear`); a lock or
                another live object belongs in a ``'state'`` memo.

        Raises:
            ValueError: for a ``kind`` other than ``'cache'`` and ``'state'``.
        """
        if kind not in ("cache", "state"):
            raise ValueError(f"Session.memo: kind must be 'cache' or 'state', not {kind!r}")
        with self._lock:
            found = self._memos.get(name)
            if found is None:
                memo = MemoDict(initial)
                start = copy.deepcopy(initial) if kind == "cache" else {}
                found = self._memos[name] = (memo, kind, start)
            return found[0]

    def memos(self) -> dict[str, str]:
        """``{name: kind}`` of every memo the session holds."""
        with self._lock:
            return {name: kind for name, (_, kind, _) in sorted(self._memos.items())}

    def sizes(self) -> dict[str, int]:
        """``{name: number of entries}`` of every memo (what a long-lived process would watch)."""
        with self._lock:
            return {name: len(memo) for name, (memo, _, _) in sorted(self._memos.items())}

    def clear(self) -> None:
        """Empty every ``'cache'`` memo in place (back to its initial contents); ``'state'`` memos stay.

        Nothing a run returns depends on a cache, so clearing only costs the time to fill them again.
        """
        with self._lock:
            for memo, kind, start in self._memos.values():
                if kind == "cache":
                    memo.clear()
                    memo.update(copy.deepcopy(start))


_PROCESS_SESSION = Session()


def current_session() -> Session:
    """The process's session (one per process: a Dask worker has its own)."""
    return _PROCESS_SESSION
