"""The file primitives a :class:`~arlo_dag.engine.cache.Store` is built on, as a Protocol.

The store decides what to write (files, manifest, signature) and where (``<base>/entries/...``); a
backend does the file operations whose safety differs between a local disk and an object store: how an
entry is committed (a renamed temporary folder, or uniquely named objects and then the manifest), how
it is removed so that readers see it vanish at once, how a small file is replaced atomically, and what
a listing may cache.  Two backends exist: :class:`~arlo_dag.engine.store_local.LocalBackend` (a
directory) and :class:`~arlo_dag.engine.store_fsspec.FsspecBackend` (any other fsspec URL: S3,
``memory://``...); :func:`open_backend` picks one for a root.  A new backend is one module holding a
class with the members of :class:`StoreBackend`, and a line in :func:`open_backend`.
"""

from collections.abc import Callable, Mapping
from typing import Any, Protocol

__all__ = ["StoreBackend", "open_backend"]


class StoreBackend(Protocol):
    """What a store needs of the place it keeps its files.

    Paths are ``/``-joined strings under :attr:`base`, as fsspec names them.
    """

    @property
    def fs(self) -> Any:
        """The fsspec filesystem the files live on (listings, the store's own small records)."""

    @property
    def base(self) -> str:
        """The store's root on :attr:`fs` (an absolute path on a local disk, ``bucket/prefix`` on S3)."""

    @property
    def protocol(self) -> str:
        """The filesystem's first protocol name (``'file'``, ``'s3'``, ``'memory'``...)."""

    @property
    def is_local(self) -> bool:
        """True for a local directory (renames are atomic, leases can be taken, owners can be checked)."""

    def refresh(self, path: str | None = None) -> None:
        """Forget what is cached of the listing of ``path`` (None: of everything), so that the next read
        or listing sees what other processes wrote since."""

    def read_bytes(self, path: str, fresh: bool = False) -> bytes:
        """The bytes of the file at ``path``; ``fresh`` (default False) refreshes its listing first.

        Raises:
            FileNotFoundError: there is no such file.
            OSError: it cannot be read.
        """

    def write_atomic(self, path: str, data: bytes) -> None:
        """Replace the file at ``path`` by ``data`` so that a reader sees the old or the new bytes, never
        a part: written under a unique temporary name beside it, then moved (parents are created).

        Raises:
            OSError: the write or the move failed (the temporary file is removed).
        """

    def object_name(self, name: str, token: str) -> str | None:
        """The name the file ``name`` of an entry is stored under in one write (``token``: unique to it),
        written into the manifest; None stores it under ``name`` itself."""

    def commit_entry(self, entry: str, objects: Mapping[str, bytes], manifest: bytes, token: str, durable: bool,
                     is_valid: Callable[[], bool]) -> None:
        """Write an entry's files and then its manifest (the commit marker) at the folder ``entry``.

        Args:
            entry: the entry's folder.
            objects: the stored bytes by object name (see :meth:`object_name`).
            manifest: the signed manifest's JSON bytes.
            token: unique to this write (temporary names).
            durable: fsync what is written, where that means something.
            is_valid: True when a valid entry is already there (a concurrent writer's): it is kept.

        Raises:
            OSError: the write failed; nothing of it is left readable.
        """

    def remove_entry(self, entry: str) -> None:
        """Remove the entry folder ``entry`` so that readers see it vanish at once (nothing happens when it
        is absent)."""

    def discard(self, path: str, recursive: bool = False) -> None:
        """Remove ``path`` (a folder with ``recursive``, default False); a missing or unremovable one is
        left as it is."""

    def touch(self, path: str) -> None:
        """Create the empty marker ``path`` or set its modification time to now (best effort, no fsync)."""

    def probe(self, path: str) -> None:
        """Write and remove a small file at ``path``.

        Raises:
            Exception: what the backend raises when it cannot (OSError, PermissionError, ClientError...).
        """

    def sweep_tmp(self, limit: float) -> None:
        """Remove the leftovers of interrupted writes in ``<base>/tmp`` older than ``limit`` (epoch
        seconds); a backend that leaves none does nothing."""


def open_backend(root: str, storage_options: Mapping[str, Any]) -> StoreBackend:
    """The backend of the store at ``root`` (a directory or an fsspec URL).

    Args:
        root: the store's root as given to the store.
        storage_options: keyword arguments for the fsspec filesystem.

    Raises:
        ValueError: an URL whose protocol fsspec does not know (ImportError: whose library is missing).
    """
    import fsspec

    from arlo_dag.engine.store_fsspec import FsspecBackend
    from arlo_dag.engine.store_local import LocalBackend

    fs, path = fsspec.core.url_to_fs(root, **storage_options)
    protocols = fs.protocol if isinstance(fs.protocol, tuple) else (fs.protocol,)
    if "file" in protocols or "local" in protocols:
        return LocalBackend(fs, path)
    return FsspecBackend(fs, path)
