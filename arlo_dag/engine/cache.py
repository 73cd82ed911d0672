"""The store of stage outputs: a local directory or any fsspec URL.

Layout: ``<root>/entries/<key[:2]>/<key>/`` holding the entry's files and a ``manifest.json`` that
lists each file with its size and sha256.  The manifest is the commit marker on every backend: an
entry is valid only when its manifest parses and every file matches its checksum (and, with a
secret configured, the manifest's HMAC verifies: see :mod:`arlo_dag.engine.store_signing`).

- On a local disk the entry is written in ``<root>/tmp/`` (files, then the manifest, each fsynced)
  and renamed into place.  A directory already there without a valid entry (a damaged or missing
  manifest) is renamed aside and replaced; a valid one, stored by a concurrent writer, is kept.
- On other fsspec backends (object stores without rename, such as S3) the files are written under
  names unique to this write, then the manifest, which names them, in one final write.  A killed
  writer leaves objects that no manifest names: the entry reads as missing.

Reading checks every checksum: a truncated or corrupted entry is reported as missing and removed,
never returned.  A failed write removes what it wrote and raises :class:`CacheError`.

Each read that returns an entry touches ``<root>/used/<key[:2]>/<key>`` (an empty marker whose
modification time is the entry's last use: ``cache ls`` shows it and ``cache gc --older-than`` goes
by it).  The marker is outside the entry, so it never changes what an entry holds or its signature.
"""

import hashlib
import json
import os
import shutil
import time
import uuid
import warnings

import fsspec

from arlo_dag.core.errors import CacheEntryUnreadableError, CacheError  # noqa: F401 - re-exported
from arlo_dag.engine import cache_admin
from arlo_dag.engine.store_signing import UntrustedEntryWarning, resolve_secret, sign_manifest, verify_manifest
from arlo_dag.identity.code_identity import MemoDict

__all__ = ["Store", "EntryInfo", "DEFAULT_CACHE_DIR", "CacheEntryUnreadableError", "UntrustedEntryWarning"]

DEFAULT_CACHE_DIR = ".arlo_cache"
_MANIFEST = "manifest.json"
_WRITABLE = MemoDict()  # (protocol, base) -> True for the stores found writable in this process (a memo)


class EntryInfo:
    """What ``arlo_dag cache ls`` shows of one entry.

    Attributes:
        key (str), stage (str: the stage's label, '?' when unrecorded), pipeline (str: the pipeline or
        block whose run wrote it, '' when unrecorded), size (int: bytes), created (float: epoch seconds),
        last_used (float: the last read, or ``created`` when never read), files (list[str]).
    """

    __slots__ = ("key", "stage", "size", "created", "files", "pipeline", "last_used")

    def __init__(self, key, stage, size, created, files, pipeline="", last_used=None):
        self.key, self.stage, self.size, self.created, self.files = key, stage, size, created, files
        self.pipeline = pipeline
        self.last_used = created if last_used is None else max(created, last_used)

    def __repr__(self):
        return f"EntryInfo({self.key[:12]}, {self.stage}, {self.size} B)"


class Store:
    """A content-addressed store of files.

    Args:
        root (str | os.PathLike | Store, '.arlo_cache'): a directory or an fsspec URL (``file://``,
            ``s3://``, ``memory://``...) that every Dask worker reaches; a Store is copied.
        storage_options (dict, None): keyword arguments for the fsspec filesystem (for s3fs e.g.
            ``{'endpoint_url': ..., 'key': ..., 'secret': ...}``); None: none.
        secret (str | bytes, None): the key that signs and verifies manifests; None reads
            ``$ARLO_DAG_CACHE_SECRET`` or the file named by ``$ARLO_DAG_CACHE_KEY_FILE``, and with
            neither entries are unsigned (see :mod:`arlo_dag.engine.store_signing`).

    Raises:
        CacheError: for a root that is not a path or URL, storage options that are not a dict, or a
            configured secret that cannot be read.

    The store is picklable: it travels to Dask workers (with its storage options and secret) and
    reopens its filesystem there.
    """

    def __init__(self, root=DEFAULT_CACHE_DIR, storage_options=None, secret=None):
        if isinstance(root, Store):
            storage_options = root.storage_options if storage_options is None else storage_options
            secret = root._secret if secret is None else secret
            root = root.root
        if not isinstance(root, (str, os.PathLike)) or not str(root):
            raise CacheError(f"Store: 'root' must be a path or fsspec URL, got {root!r}.")
        if storage_options is not None and not isinstance(storage_options, dict):
            raise CacheError(f"Store: 'storage_options' must be a dict or None, got {type(storage_options).__name__}.")
        self.root = str(root)
        self.storage_options = dict(storage_options or {})
        self._secret = resolve_secret(secret)
        self._open()

    def _open(self):
        self.fs, path = fsspec.core.url_to_fs(self.root, **self.storage_options)
        protocols = self.fs.protocol if isinstance(self.fs.protocol, tuple) else (self.fs.protocol,)
        self._local = "file" in protocols or "local" in protocols
        self._base = os.path.abspath(path) if self._local else path.rstrip("/")
        self._writable_id = (protocols[0], self._base, json.dumps(self.storage_options, sort_keys=True, default=repr))

    def __getstate__(self):
        return {"root": self.root if not self._local else self._base, "storage_options": self.storage_options,
                "secret": self._secret}

    def __setstate__(self, state):
        self.root = state["root"]
        self.storage_options = state.get("storage_options") or {}
        self._secret = resolve_secret(state.get("secret"))
        self._open()

    def __repr__(self):
        return f"Store({self.root!r})"

    @property
    def signed(self):
        """True when manifests are signed and verified with a secret."""
        return self._secret is not None

    # -- paths ------------------------------------------------------------------------------------------
    def _entry_dir(self, key):
        return f"{self._base}/entries/{key[:2]}/{key}"

    def _used_marker(self, key):
        return f"{self._base}/used/{key[:2]}/{key}"

    def _touch_used(self, key):
        """Record a use of ``key`` (best effort: a store that cannot take it only loses the date)."""
        marker = self._used_marker(key)
        try:
            if self._local:
                try:
                    os.utime(marker)
                except FileNotFoundError:
                    os.makedirs(os.path.dirname(marker), exist_ok=True)
                    with open(marker, "ab"):
                        pass
            else:
                self.fs.pipe_file(marker, b"")
        except Exception:  # noqa: BLE001 - every backend has its own errors; the date is not worth a failed read
            pass

    def check_writable(self):
        """Make sure entries can be written here, before any stage runs (memoised per process).

        Creates and removes a probe file under ``<root>/tmp/``.

        Raises:
            CacheError: naming the root, when the probe cannot be written or removed.
        """
        if self._writable_id in _WRITABLE:
            return
        probe = f"{self._base}/tmp/probe.{uuid.uuid4().hex}"
        try:
            if self._local:
                os.makedirs(os.path.dirname(probe), exist_ok=True)
                with open(probe, "wb") as fh:
                    fh.write(b"probe")
                os.remove(probe)
            else:
                self.fs.pipe_file(probe, b"probe")
                self.fs.rm(probe)
        except Exception as exc:  # noqa: BLE001 - every backend has its own errors (PermissionError, ClientError...)
            raise CacheError(f"The cache store {self.root!r} is not writable: {exc}") from exc
        _WRITABLE[self._writable_id] = True

    def aux_path(self, *parts):
        """A path on :attr:`fs`, beside the entries, for the store's own small files (plan records).

        Args:
            *parts (str): the path's components below the root, e.g. ``('plans', 'pipe.json')``.
        """
        return "/".join([self._base, *parts])

    # -- writing ----------------------------------------------------------------------------------------
    def put(self, key, files, meta=None, durable=True):
        """Store ``files`` under ``key``, atomically; a valid existing entry is kept, a broken one replaced.

        Args:
            key (str): the cache key (hex).
            files (dict[str, bytes]): the entry's files, by name.
            meta (dict, None): JSON-able facts kept in the manifest (stage name, seconds...).
            durable (bool, True): False skips the fsyncs of a local write (budget points, issue 14): the
                rename still protects against a killed process, and after an OS crash a file not yet on
                disk fails its checksum, so the entry reads as missing, never as a wrong one.

        Raises:
            CacheError: naming the store when the entry cannot be written (disk full, read-only...);
                nothing of the failed write is left behind.
        """
        token = uuid.uuid4().hex
        manifest = {"key": key, "created": time.time(), "meta": meta or {},
                    "files": {n: {"size": len(b), "sha256": hashlib.sha256(b).hexdigest()} for n, b in files.items()}}
        if not self._local:
            for name in files:
                manifest["files"][name]["object"] = f"{name}.{token[:16]}"
        payload = json.dumps(sign_manifest(manifest, self._secret), sort_keys=True).encode()
        try:
            if self._local:
                self._put_local(key, files, payload, token, durable)
            else:
                self._put_remote(key, files, manifest, payload)
        except OSError as exc:
            raise CacheError(f"Could not write cache entry {key[:12]} in the store {self.root!r}: {exc}") from exc

    def _put_local(self, key, files, payload, token, durable=True):
        tmp = f"{self._base}/tmp/{key}.{token}"
        final = self._entry_dir(key)
        try:
            os.makedirs(tmp)
            write = _write_synced if durable else _write_plain
            for name, data in files.items():
                write(os.path.join(tmp, name), data)
            write(os.path.join(tmp, _MANIFEST), payload)
            error = None
            for _ in range(8):  # each turn loses at most one race with a concurrent writer or repairer
                os.makedirs(os.path.dirname(final), exist_ok=True)
                try:
                    os.rename(tmp, final)
                    return
                except OSError as exc:
                    error = exc
                    if not os.path.isdir(final):
                        continue  # moved aside or cleared meanwhile (or a real error: raised after the turns)
                if self._valid_entry(key):
                    return  # a concurrent writer stored this key first: keep theirs
                trash = f"{self._base}/tmp/{key}.{token}.broken"
                try:
                    os.rename(final, trash)  # readers now see the entry as missing, as it is
                except FileNotFoundError:
                    continue  # another writer moved it first
                shutil.rmtree(trash, ignore_errors=True)
            raise error
        finally:
            if os.path.exists(tmp):
                shutil.rmtree(tmp, ignore_errors=True)

    def _put_remote(self, key, files, manifest, payload):
        final = self._entry_dir(key)
        if self._valid_entry(key):
            return  # a concurrent writer stored this key first: keep theirs
        written = []
        try:
            self.fs.makedirs(final, exist_ok=True)
            for name, data in files.items():
                path = f"{final}/{manifest['files'][name]['object']}"
                written.append(path)
                _write_object(self.fs, path, data)
            _write_object(self.fs, f"{final}/{_MANIFEST}", payload)  # the commit
        except BaseException:
            for path in written:
                try:
                    self.fs.rm(path)
                except Exception:  # noqa: BLE001 - best effort: unnamed objects are invisible anyway
                    pass
            raise

    # -- reading ----------------------------------------------------------------------------------------
    def _read_manifest(self, key, warn=False):
        """The manifest of ``key`` when it parses, names ``key`` and (with a secret) verifies; else None."""
        entry = self._entry_dir(key)
        if not self._local:
            self.fs.invalidate_cache(entry)  # another process may have written it since we listed
        try:
            with self.fs.open(f"{entry}/{_MANIFEST}", "rb") as fh:
                manifest = json.loads(fh.read())
        except (FileNotFoundError, OSError, ValueError):
            return None
        if not _well_formed(manifest) or manifest.get("key") != key:
            return None
        if not verify_manifest(manifest, key, self._secret):
            if warn:
                warnings.warn(f"Cache entry {key} in {self.root!r} is not signed with the configured secret: it is "
                              "ignored (never unpickled) and will be recomputed.", UntrustedEntryWarning, stacklevel=3)
            return None
        return manifest

    def _read_files(self, key, manifest):
        files = {}
        for name, info in manifest["files"].items():
            try:
                with self.fs.open(f"{self._entry_dir(key)}/{info.get('object', name)}", "rb") as fh:
                    data = fh.read()
            except (FileNotFoundError, OSError):
                return None
            if len(data) != info["size"] or hashlib.sha256(data).hexdigest() != info["sha256"]:
                return None
            files[name] = data
        return files

    def _valid_entry(self, key):
        manifest = self._read_manifest(key)
        return manifest is not None and self._read_files(key, manifest) is not None

    def get(self, key):
        """Return ``(files, manifest)`` for ``key``, or None when absent, truncated, corrupted or untrusted.

        An entry whose files do not match their checksums is removed.  With a secret configured, an
        entry whose manifest is unsigned or wrongly signed is never unpickled by its caller: None is
        returned (the entry is left for the next write to replace) and an
        :class:`UntrustedEntryWarning` names the key.
        """
        manifest = self._read_manifest(key, warn=True)
        if manifest is None:
            return None
        files = self._read_files(key, manifest)
        if files is None:
            self.delete(key)
            return None
        self._touch_used(key)
        return files, manifest

    def contains(self, key):
        """True when a complete, trusted manifest exists for ``key`` (checksums are checked by :meth:`get`)."""
        return self._read_manifest(key) is not None

    # -- housekeeping -----------------------------------------------------------------------------------
    def delete(self, key):
        """Remove the entry of ``key`` (nothing happens when it is absent)."""
        for path in (self._entry_dir(key), self._used_marker(key)):
            try:
                self.fs.rm(path, recursive=True)
            except (FileNotFoundError, OSError):
                pass

    def entries(self):
        """Every complete, trusted entry, oldest first, as :class:`EntryInfo` (with its stage and pipeline
        from its metadata, and its last use)."""
        out = []
        try:
            self.fs.invalidate_cache()
            manifests = self.fs.glob(f"{self._base}/entries/*/*/{_MANIFEST}")
        except (FileNotFoundError, OSError):
            return out
        used = cache_admin.last_uses(self)
        for path in manifests:
            key = path.rstrip("/").split("/")[-2]
            m = self._read_manifest(key)
            if m is None:
                continue
            size = sum(f["size"] for f in m["files"].values())
            meta = m.get("meta", {})
            out.append(EntryInfo(key, meta.get("stage", "?"), size, m.get("created", 0.0), sorted(m["files"]),
                                 pipeline=meta.get("pipeline") or "", last_used=used.get(key)))
        return sorted(out, key=lambda e: e.created)

    def resolve_key(self, prefix):
        """The full key of the one entry whose key starts with ``prefix`` (see :func:`cache_admin.resolve_key`)."""
        return cache_admin.resolve_key(self, prefix)

    def gc(self, older_than, now=None):
        """Remove the entries unused for ``older_than`` seconds (see :func:`cache_admin.gc`)."""
        return cache_admin.gc(self, older_than, now=now)

    def size(self):
        """Total bytes of the complete entries."""
        return sum(e.size for e in self.entries())

    def clear(self):
        """Remove every entry (and leftovers of interrupted writes)."""
        for sub in ("entries", "tmp", "used"):
            try:
                self.fs.rm(f"{self._base}/{sub}", recursive=True)
            except (FileNotFoundError, OSError):
                pass


def _well_formed(manifest):
    if not isinstance(manifest, dict) or not isinstance(manifest.get("files"), dict):
        return False
    return all(isinstance(i, dict) and isinstance(i.get("size"), int) and isinstance(i.get("sha256"), str)
               for i in manifest["files"].values())


def _write_synced(path, data):
    with open(path, "wb") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())


def _write_plain(path, data):
    """Write without fsync (``Store.put(durable=False)``)."""
    with open(path, "wb") as fh:
        fh.write(data)


_CHUNK = 4 * 2**20


def _write_object(fs, path, data):
    """Write ``data`` to ``path`` on a (remote) fsspec filesystem, in chunks."""
    with fs.open(path, "wb") as fh:
        for start in range(0, len(data), _CHUNK):
            fh.write(data[start:start + _CHUNK])
