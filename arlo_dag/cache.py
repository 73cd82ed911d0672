"""The store of stage outputs: a local directory or any fsspec URL.

Layout: ``<root>/entries/<key[:2]>/<key>/`` holding the entry's files and a ``manifest.json`` that
lists each file with its size and sha256.  The manifest is written last, and on a local disk the
whole entry is written in ``<root>/tmp/`` and renamed into place, so a crash or a killed worker never
leaves a half-written entry that reads as valid.  Reading checks every checksum: a truncated or
corrupted entry is reported as missing (and removed), never returned.
"""

import hashlib
import json
import os
import shutil
import time
import uuid

import fsspec

from .errors import CacheError

__all__ = ["Store", "EntryInfo", "DEFAULT_CACHE_DIR"]

DEFAULT_CACHE_DIR = ".arlo_cache"
_MANIFEST = "manifest.json"


class EntryInfo:
    """What ``arlo_dag cache ls`` shows of one entry."""

    __slots__ = ("key", "stage", "size", "created", "files")

    def __init__(self, key, stage, size, created, files):
        self.key, self.stage, self.size, self.created, self.files = key, stage, size, created, files

    def __repr__(self):
        return f"EntryInfo({self.key[:12]}, {self.stage}, {self.size} B)"


class Store:
    """A content-addressed store of files.

    Args:
        root (str, '.arlo_cache'): a directory or an fsspec URL (``file://``, ``s3://``, ``memory://``...)
            that every Dask worker reaches.

    The store is picklable: it travels to Dask workers and reopens its filesystem there.
    """

    def __init__(self, root=DEFAULT_CACHE_DIR):
        if isinstance(root, Store):
            root = root.root
        if not isinstance(root, (str, os.PathLike)) or not str(root):
            raise CacheError(f"Store: 'root' must be a path or fsspec URL, got {root!r}.")
        self.root = str(root)
        self._open()

    def _open(self):
        self.fs, path = fsspec.core.url_to_fs(self.root)
        self._local = "file" in (self.fs.protocol if isinstance(self.fs.protocol, tuple) else (self.fs.protocol,))
        self._base = os.path.abspath(path) if self._local else path.rstrip("/")

    def __getstate__(self):
        return {"root": self.root if not self._local else self._base}

    def __setstate__(self, state):
        self.root = state["root"]
        self._open()

    def __repr__(self):
        return f"Store({self.root!r})"

    # -- paths ------------------------------------------------------------------------------------------
    def _entry_dir(self, key):
        return f"{self._base}/entries/{key[:2]}/{key}"

    # -- writing ----------------------------------------------------------------------------------------
    def put(self, key, files, meta=None):
        """Store ``files`` (``{name: bytes}``) under ``key``, atomically; an existing entry is kept.

        Args:
            key (str): the cache key.
            files (dict[str, bytes]): the entry's files.
            meta (dict, None): JSON-able facts kept in the manifest (stage name, seconds...).
        """
        manifest = {"key": key, "created": time.time(), "meta": meta or {},
                    "files": {n: {"size": len(b), "sha256": hashlib.sha256(b).hexdigest()} for n, b in files.items()}}
        payload = json.dumps(manifest, sort_keys=True).encode()
        final = self._entry_dir(key)
        try:
            if self._local:
                tmp = f"{self._base}/tmp/{key}.{uuid.uuid4().hex}"
                os.makedirs(tmp)
                for name, data in files.items():
                    _write_synced(os.path.join(tmp, name), data)
                _write_synced(os.path.join(tmp, _MANIFEST), payload)
                os.makedirs(os.path.dirname(final), exist_ok=True)
                try:
                    os.rename(tmp, final)
                except OSError:  # another process stored the same key first: keep theirs
                    shutil.rmtree(tmp, ignore_errors=True)
                    if not os.path.isdir(final):
                        raise
            else:
                self.fs.makedirs(final, exist_ok=True)
                for name, data in files.items():
                    with self.fs.open(f"{final}/{name}", "wb") as fh:
                        fh.write(data)
                with self.fs.open(f"{final}/{_MANIFEST}", "wb") as fh:
                    fh.write(payload)
        except OSError as exc:
            raise CacheError(f"Could not write cache entry {key[:12]} under {self.root!r}: {exc}") from exc

    # -- reading ----------------------------------------------------------------------------------------
    def _read_manifest(self, key):
        path = f"{self._entry_dir(key)}/{_MANIFEST}"
        try:
            with self.fs.open(path, "rb") as fh:
                return json.loads(fh.read())
        except (FileNotFoundError, OSError, ValueError):
            return None

    def get(self, key):
        """Return ``(files, manifest)`` for ``key``, or None when absent, truncated or corrupted."""
        manifest = self._read_manifest(key)
        if manifest is None:
            return None
        files = {}
        for name, info in manifest["files"].items():
            try:
                with self.fs.open(f"{self._entry_dir(key)}/{name}", "rb") as fh:
                    data = fh.read()
            except (FileNotFoundError, OSError):
                data = None
            if data is None or len(data) != info["size"] or hashlib.sha256(data).hexdigest() != info["sha256"]:
                self.delete(key)
                return None
            files[name] = data
        return files, manifest

    def contains(self, key):
        """True when a complete manifest exists for ``key`` (checksums are checked by :meth:`get`)."""
        return self._read_manifest(key) is not None

    # -- housekeeping -----------------------------------------------------------------------------------
    def delete(self, key):
        try:
            self.fs.rm(self._entry_dir(key), recursive=True)
        except (FileNotFoundError, OSError):
            pass

    def entries(self):
        """Every complete entry, oldest first, as :class:`EntryInfo`."""
        out = []
        try:
            manifests = self.fs.glob(f"{self._base}/entries/*/*/{_MANIFEST}")
        except (FileNotFoundError, OSError):
            return out
        for path in manifests:
            key = path.rstrip("/").split("/")[-2]
            m = self._read_manifest(key)
            if m is None:
                continue
            size = sum(f["size"] for f in m["files"].values())
            out.append(EntryInfo(key, m.get("meta", {}).get("stage", "?"), size, m.get("created", 0.0),
                                 sorted(m["files"])))
        return sorted(out, key=lambda e: e.created)

    def size(self):
        """Total bytes of the complete entries."""
        return sum(e.size for e in self.entries())

    def clear(self):
        """Remove every entry (and leftovers of interrupted writes)."""
        for sub in ("entries", "tmp"):
            try:
                self.fs.rm(f"{self._base}/{sub}", recursive=True)
            except (FileNotFoundError, OSError):
                pass


def _write_synced(path, data):
    with open(path, "wb") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())
