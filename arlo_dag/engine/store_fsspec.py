"""The store backend of an fsspec filesystem without atomic rename (S3, ``memory://``...).

An entry's files are written under names unique to the write (:meth:`FsspecBackend.object_name`), then
its manifest, which names them, in one final write: the manifest is the commit.  A killed writer leaves
objects that no manifest names, and the entry reads as missing.  Removing an entry deletes its manifest
first.  Listings are cached by fsspec: :meth:`FsspecBackend.refresh` drops them before a read that must
see other processes' writes.
"""

import uuid
from collections.abc import Callable, Mapping
from typing import Any

from arlo_dag.engine import store_files

__all__ = ["FsspecBackend"]


class FsspecBackend:
    """A :class:`~arlo_dag.engine.store_backend.StoreBackend` on an fsspec filesystem.

    Args:
        fs: the filesystem (``fsspec.core.url_to_fs``'s first value).
        path: the store's root on it (a trailing ``/`` is dropped).
    """

    is_local = False

    def __init__(self, fs: Any, path: str) -> None:
        self._fs = fs
        self._base = self._normalise(path)
        protocols = fs.protocol if isinstance(fs.protocol, tuple) else (fs.protocol,)
        self._protocol = str(protocols[0])

    @staticmethod
    def _normalise(path: str) -> str:
        return path.rstrip("/")

    @property
    def fs(self) -> Any:
        """The fsspec filesystem."""
        return self._fs

    @property
    def base(self) -> str:
        """The store's root on :attr:`fs`."""
        return self._base

    @property
    def protocol(self) -> str:
        """The filesystem's first protocol name."""
        return self._protocol

    def refresh(self, path: str | None = None) -> None:
        """Drop fsspec's cached listing of ``path`` (None: every listing)."""
        self._fs.invalidate_cache(path)

    def read_bytes(self, path: str, fresh: bool = False) -> bytes:
        """The bytes at ``path`` (``fresh``, default False: its listing refreshed first).

        Raises:
            FileNotFoundError: no such file; OSError: it cannot be read.
        """
        if fresh:
            self.refresh(path)
        with self._fs.open(path, "rb") as fh:
            data: bytes = fh.read()
        return data

    def write_atomic(self, path: str, data: bytes) -> None:
        """Write ``data`` under a unique name beside ``path``, then move it to ``path``.

        Raises:
            OSError: the write or the move failed (the temporary file is removed, best effort).
        """
        tmp = f"{path}.{uuid.uuid4().hex}.tmp"  # unique: several processes may replace the same file
        try:
            self._fs.makedirs(path.rsplit("/", 1)[0], exist_ok=True)
            with self._fs.open(tmp, "wb") as fh:
                fh.write(data)
            self._fs.mv(tmp, path)
        except OSError:
            self.discard(tmp)
            raise

    def object_name(self, name: str, token: str) -> str | None:
        """``'<name>.<token[:16]>'``: a killed writer's objects are never named by another's manifest."""
        return f"{name}.{token[:16]}"

    def commit_entry(self, entry: str, objects: Mapping[str, bytes], manifest: bytes, token: str, durable: bool,
                     is_valid: Callable[[], bool]) -> None:
        """Write ``objects`` in ``entry``, then the manifest (the commit); a valid entry there is kept.

        ``token`` and ``durable`` are unused (the object names are already unique; object stores have
        no fsync).  Nothing of a failed write is left behind (best effort: unnamed objects are
        invisible anyway).

        Raises:
            OSError: a write failed.
        """
        if is_valid():
            return  # a concurrent writer stored this key first: keep theirs
        written = []
        try:
            self._fs.makedirs(entry, exist_ok=True)
            for name, data in objects.items():
                path = f"{entry}/{name}"
                written.append(path)
                store_files.write_object(self._fs, path, data)
            store_files.write_object(self._fs, f"{entry}/{store_files.MANIFEST}", manifest)  # the commit
        except BaseException:
            for path in written:
                try:
                    self._fs.rm(path)
                except Exception:  # noqa: BLE001 - best effort: unnamed objects are invisible anyway
                    pass
            raise

    def remove_entry(self, entry: str) -> None:
        """Delete the manifest of ``entry`` (the commit marker), then its folder."""
        self.discard(f"{entry}/{store_files.MANIFEST}")
        self.discard(entry, recursive=True)

    def discard(self, path: str, recursive: bool = False) -> None:
        """Remove ``path`` (``recursive``, default False, for a folder); a missing one is no error."""
        try:
            self._fs.rm(path, recursive=recursive)
        except (FileNotFoundError, OSError):
            pass

    def touch(self, path: str) -> None:
        """Write the empty object ``path`` (best effort: a store that cannot take it only loses a date)."""
        try:
            self._fs.pipe_file(path, b"")
        except Exception:  # noqa: BLE001 - every backend has its own errors; a date is not worth a failure
            pass

    def probe(self, path: str) -> None:
        """Write and remove a small object at ``path``.

        Raises:
            Exception: what the filesystem raises (PermissionError, a missing bucket...).
        """
        self._fs.pipe_file(path, b"probe")
        self._fs.rm(path)

    def sweep_tmp(self, limit: float) -> None:
        """Nothing: objects of interrupted writes are not under ``tmp/`` (and no manifest names them)."""
