"""The store backend of a local directory.

An entry is written in ``<base>/tmp/`` (files, then the manifest, each fsynced unless the write is not
durable) and renamed into place.  A folder already there without a valid entry (a damaged or missing
manifest) is renamed aside and replaced; a valid one, stored by a concurrent writer, is kept.  Removing
an entry renames its folder aside before deleting it, so that readers see it vanish at once.
"""

import os
import shutil
import uuid
from collections.abc import Callable, Mapping

from arlo_dag.engine import store_files
from arlo_dag.engine.store_fsspec import FsspecBackend

__all__ = ["LocalBackend", "commit_local_entry"]


class LocalBackend(FsspecBackend):
    """A :class:`~arlo_dag.engine.store_backend.StoreBackend` on a local directory (an fsspec
    ``LocalFileSystem``, whose reads and listings it shares with :class:`FsspecBackend`).

    Args:
        fs: the local filesystem.
        path: the store's folder (made absolute).
    """

    is_local = True

    @staticmethod
    def _normalise(path: str) -> str:
        return os.path.abspath(path)

    def refresh(self, path: str | None = None) -> None:
        """Nothing: a local listing is never stale."""

    def object_name(self, name: str, token: str) -> str | None:
        """None: each file is stored under its own name (the entry's folder is renamed into place whole)."""
        return None

    def commit_entry(self, entry: str, objects: Mapping[str, bytes], manifest: bytes, token: str, durable: bool,
                     is_valid: Callable[[], bool]) -> None:
        """Write the entry in ``<base>/tmp/<key>.<token>`` and rename it to ``entry`` (see
        :func:`commit_local_entry`).

        Raises:
            OSError: the write or the rename failed.
        """
        key = entry.rsplit("/", 1)[-1]
        commit_local_entry(f"{self.base}/tmp/{key}.{token}", entry, objects, manifest, durable, is_valid)

    def remove_entry(self, entry: str) -> None:
        """Rename ``entry`` aside (into ``tmp/``), then delete it; in place when there is no room to rename."""
        key = entry.rsplit("/", 1)[-1]
        trash = f"{self.base}/tmp/{key}.{uuid.uuid4().hex}.removed"
        try:
            os.makedirs(os.path.dirname(trash), exist_ok=True)
            os.rename(entry, trash)
        except FileNotFoundError:
            pass
        except OSError:  # no room for the trash folder, say: remove it in place
            shutil.rmtree(entry, ignore_errors=True)
        else:
            shutil.rmtree(trash, ignore_errors=True)

    def touch(self, path: str) -> None:
        """Set the modification time of ``path`` to now, creating it (and its folder) when missing."""
        try:
            try:
                os.utime(path)
            except FileNotFoundError:
                os.makedirs(os.path.dirname(path), exist_ok=True)
                with open(path, "ab"):
                    pass
        except Exception:  # noqa: BLE001 - the date is not worth a failed read
            pass

    def probe(self, path: str) -> None:
        """Write and remove a small file at ``path`` (its folder is created).

        Raises:
            OSError: it cannot be written or removed.
        """
        os.makedirs(os.path.dirname(path), exist_ok=True)
        try:
            with open(path, "wb") as fh:
                fh.write(b"probe")
        finally:
            if os.path.exists(path):
                os.remove(path)

    def sweep_tmp(self, limit: float) -> None:
        """Remove what interrupted writes left in ``<base>/tmp`` before ``limit`` (epoch seconds)."""
        tmp = f"{self.base}/tmp"
        for name in os.listdir(tmp) if os.path.isdir(tmp) else []:
            path = os.path.join(tmp, name)
            try:
                if os.path.getmtime(path) < limit:
                    shutil.rmtree(path) if os.path.isdir(path) else os.remove(path)
            except OSError:
                pass


def _rename_into_place(tmp: str, final: str, is_valid: Callable[[], bool]) -> None:
    """Rename the folder ``tmp`` to ``final``, replacing a folder there that is not a valid entry.

    Raises:
        OSError: the rename failed (after 8 turns of losing races to concurrent writers).
    """
    error: OSError | None = None
    for _ in range(8):  # each turn loses at most one race with a concurrent writer or repairer
        os.makedirs(os.path.dirname(final), exist_ok=True)
        try:
            os.rename(tmp, final)
            return
        except OSError as exc:
            error = exc
            if not os.path.isdir(final):
                continue  # moved aside or cleared meanwhile (or a real error: raised after the turns)
        if is_valid():
            return  # a concurrent writer stored this key first: keep theirs
        trash = f"{tmp}.broken"
        try:
            os.rename(final, trash)  # readers now see the entry as missing, as it is
        except FileNotFoundError:
            continue  # another writer moved it first
        shutil.rmtree(trash, ignore_errors=True)
    raise error if error is not None else OSError(f"could not rename {tmp!r} to {final!r}")


def commit_local_entry(tmp: str, final: str, files: Mapping[str, bytes], payload: bytes, durable: bool,
                       is_valid: Callable[[], bool]) -> None:
    """Write an entry's ``files`` and manifest ``payload`` in the folder ``tmp`` and rename it to ``final``.

    A folder already at ``final`` that is not a valid entry (``is_valid()`` False: a damaged or missing
    manifest) is renamed aside and replaced; a valid one, stored by a concurrent writer, is kept.
    ``durable`` fsyncs each file (:func:`~arlo_dag.engine.store_files.write_synced`, else
    :func:`~arlo_dag.engine.store_files.write_plain`).  Nothing of a failed write stays behind.

    Raises:
        OSError: the write or the rename failed (after 8 turns of losing races to concurrent writers).
    """
    try:
        os.makedirs(tmp)
        write = store_files.write_synced if durable else store_files.write_plain
        for name, data in files.items():
            write(os.path.join(tmp, name), data)
        write(os.path.join(tmp, store_files.MANIFEST), payload)
        _rename_into_place(tmp, final, is_valid)
    finally:
        if os.path.exists(tmp):
            shutil.rmtree(tmp, ignore_errors=True)

