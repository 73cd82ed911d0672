"""The store of stage outputs: a local directory or any fsspec URL.

The store decides what an entry is (files, manifest, signature, compression) and where it goes; the
file operations whose safety differs between a disk and an object store are its backend's
(:class:`~arlo_dag.engine.store_backend.StoreBackend`: :mod:`arlo_dag.engine.store_local` for a
directory, :mod:`arlo_dag.engine.store_fsspec` for any other fsspec URL).

Layout: ``<root>/entries/<key[:2]>/<key>/`` holding the entry's files and a ``manifest.json`` that
lists each file with its size, sha256 and format.  The manifest is the commit marker on every backend:
an entry is valid only when its manifest parses, its HMAC verifies with the store's key (signed by
default: :mod:`arlo_dag.engine.store_signing`, :mod:`arlo_dag.engine.store_trust`) and every file
matches its checksum.

- On a local disk the entry is written in ``<root>/tmp/`` (files, then the manifest, each fsynced)
  and renamed into place.  A directory already there without a valid entry (a damaged or missing
  manifest) is renamed aside and replaced; a valid one, stored by a concurrent writer, is kept.
- On other fsspec backends (object stores without rename, such as S3) the files are written under
  names unique to this write, then the manifest, which names them, in one final write.  A killed
  writer leaves objects that no manifest names: the entry reads as missing.

Files of 64 KiB or more are written zstd-compressed when that saves a tenth of them (Parquet keeps its
own codec: :mod:`arlo_dag.engine.store_codec`).  The manifest's ``size`` and ``sha256`` are those of
the stored bytes, checked before anything is decompressed; ``codec`` and ``raw_size`` say how to get
the original back, and :meth:`Store.get` always returns the original bytes.

Reading checks every checksum: a truncated or corrupted entry is reported as missing and removed,
never returned.  A failed write removes what it wrote and raises :class:`CacheError`; a write that
finds the disk full first has the size cap evict entries to make room (:mod:`arlo_dag.engine.store_cap`)
and tries once more.

Each read touches ``<root>/used/<key[:2]>/<key>`` before it reads the entry's files (an empty marker
whose modification time is the entry's last use; no fsync): ``cache ls`` shows it, ``cache gc
--older-than`` and the size cap's least-recently-used eviction go by it, and an entry read in the last
seconds is not evicted.  The marker is outside the entry, so it never changes what an entry holds or
its signature.

Removing an entry (``cache rm``, ``gc``, eviction) makes it vanish at once for readers: on a local disk
its directory is renamed aside before it is deleted, elsewhere its manifest is deleted first.  A reader
that loses that race finds the entry missing (a recomputation), never a partial one.
"""

import errno
import hashlib
import json
import os
import time
import uuid
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

from arlo_dag.core.errors import CacheEntryUnreadableError, CacheError  # noqa: F401 - re-exported
from arlo_dag.core.session import current_session
from arlo_dag.engine import cache_admin, store_cap, store_codec, store_files, store_trust
from arlo_dag.engine.store_backend import StoreBackend, open_backend
from arlo_dag.engine.store_files import EntryInfo
from arlo_dag.engine.store_policy import note_write
from arlo_dag.engine.store_signing import TRUST_UNSIGNED_ENV, UntrustedEntryWarning, resolve_secret, sign_manifest

if TYPE_CHECKING:
    from arlo_dag.engine.store_files import Manifest

__all__ = ["Store", "EntryInfo", "DEFAULT_CACHE_DIR", "CacheEntryUnreadableError", "UntrustedEntryWarning"]

DEFAULT_CACHE_DIR = ".arlo_cache"
# (protocol, base, storage options) of the stores found writable in this process (a memo)
_WRITABLE = current_session().memo("engine.cache.writable")
_NO_SPACE = (errno.ENOSPC, errno.EDQUOT)


class Store:
    """A content-addressed store of files.

    Args:
        root (str | os.PathLike | Store, '.arlo_cache'): a directory or an fsspec URL (``file://``,
            ``s3://``, ``memory://``...) that every Dask worker reaches; a Store is copied.
        storage_options (dict, None): keyword arguments for the fsspec filesystem (for s3fs e.g.
            ``{'endpoint_url': ..., 'key': ..., 'secret': ...}``); None: none.
        secret (str | bytes, None): the key that signs and verifies manifests; None reads
            ``$ARLO_DAG_CACHE_SECRET``, the file named by ``$ARLO_DAG_CACHE_KEY_FILE``, else the per-user
            key file, created on first use (see :mod:`arlo_dag.engine.store_signing`).
        trust_unsigned (bool, None): True reads entries that are unsigned or signed with another key (the
            explicit way out of signing: anyone who can write the store can then run code in your runs);
            None reads ``$ARLO_DAG_TRUST_UNSIGNED_STORE`` (1/true/yes), else False.
        max_size (int | str, None): the size cap, in bytes or as ``'5GiB'``, ``'500M'`` (``0`` or
            ``'none'``: no cap); None reads ``$ARLO_DAG_CACHE_MAX_SIZE``, then ``max_size`` in
            ``<root>/config.toml``, else 5 GiB (see :mod:`arlo_dag.engine.store_cap`).

    Attributes:
        eviction_grace (float, None): seconds during which an entry just written or read is safe from
            eviction (None: :data:`arlo_dag.engine.store_cap.GRACE_S`).

    Raises:
        CacheError: for a root that is not a path or URL, storage options that are not a dict, a
            secret that is empty (``$ARLO_DAG_CACHE_SECRET=""`` too), a key file that cannot be read or
            created, or a ``max_size`` that is not a size.

    The store is picklable: it travels to Dask workers (with its storage options, secret, trust, size
    cap and grace) and reopens its filesystem there.  A local store folder that others can write is
    named in an :class:`~arlo_dag.engine.store_trust.UntrustedStoreWarning`.
    """

    root: str
    storage_options: dict[str, Any]
    trust_unsigned: bool
    eviction_grace: float | None
    _secret: bytes | None

    def __init__(self, root: "str | os.PathLike[str] | Store" = DEFAULT_CACHE_DIR,
                 storage_options: dict[str, Any] | None = None, secret: str | bytes | None = None,
                 max_size: int | str | None = None, trust_unsigned: bool | None = None) -> None:
        grace = None
        if isinstance(root, Store):
            storage_options = root.storage_options if storage_options is None else storage_options
            secret = root._secret if secret is None else secret
            trust_unsigned = root.trust_unsigned if trust_unsigned is None else trust_unsigned
            max_size = root._max_size_arg if max_size is None else max_size
            grace = root.eviction_grace
            root = root.root
        if not isinstance(root, (str, os.PathLike)) or not str(root):
            raise CacheError(f"Store: 'root' must be a path or fsspec URL, got {root!r}.")
        if storage_options is not None and not isinstance(storage_options, dict):
            raise CacheError(f"Store: 'storage_options' must be a dict or None, got {type(storage_options).__name__}.")
        self.root = str(root)
        self.storage_options = dict(storage_options or {})
        self._secret = resolve_secret(secret)
        if trust_unsigned is None:
            trust_unsigned = os.environ.get(TRUST_UNSIGNED_ENV, "").strip().lower() in ("1", "true", "yes")
        self.trust_unsigned = bool(trust_unsigned)
        self._set_max_size(max_size)
        self.eviction_grace = grace
        self._open()
        store_trust.check_folder(self)

    def _set_max_size(self, max_size: int | str | None) -> None:
        self._max_size_arg = max_size
        self._max_size_known = max_size is not None
        self._max_size = None if max_size is None else cache_admin.parse_size(max_size, "Store: 'max_size'")

    def _open(self) -> None:
        self._backend = open_backend(self.root, self.storage_options)
        self._writable_id = (self._backend.protocol, self.base,
                             json.dumps(self.storage_options, sort_keys=True, default=repr))

    def __getstate__(self) -> dict[str, Any]:
        # the cap travels resolved: a worker of a remote cluster has neither the driver's environment nor,
        # necessarily, the same view of the config file
        return {"root": self.root if not self.is_local else self.base, "storage_options": self.storage_options,
                "secret": self._secret, "max_size": self.max_size or 0, "eviction_grace": self.eviction_grace,
                "trust_unsigned": self.trust_unsigned}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.root = state["root"]
        self.storage_options = state.get("storage_options") or {}
        self._secret = resolve_secret(state.get("secret"))
        self.trust_unsigned = bool(state.get("trust_unsigned"))
        self._set_max_size(state.get("max_size"))
        self.eviction_grace = state.get("eviction_grace")
        self._open()

    def __repr__(self) -> str:
        return f"Store({self.root!r})"

    # -- where the files are ----------------------------------------------------------------------------
    @property
    def backend(self) -> StoreBackend:
        """The file primitives of the store's place (:mod:`arlo_dag.engine.store_backend`)."""
        return self._backend

    @property
    def fs(self) -> Any:
        """The fsspec filesystem the store's files are on (for listings and the store's own records)."""
        return self._backend.fs

    @property
    def base(self) -> str:
        """The store's root on :attr:`fs`: an absolute folder on a local disk, ``bucket/prefix`` on S3."""
        return self._backend.base

    @property
    def is_local(self) -> bool:
        """True for a store in a local directory (atomic renames, leases, owner checks)."""
        return self._backend.is_local

    @property
    def signed(self) -> bool:
        """True when manifests are signed and verified with a secret (by default: the per-user key)."""
        return self._secret is not None

    @property
    def max_size(self) -> int | None:
        """The size cap in bytes (None: no cap), resolved at first use (see the ``max_size`` argument)."""
        if not self._max_size_known:
            self._max_size = store_cap.resolve_max_size(self)
            self._max_size_known = True
        return self._max_size

    # -- paths ------------------------------------------------------------------------------------------
    def _entry_dir(self, key: str) -> str:
        return f"{self.base}/entries/{key[:2]}/{key}"

    def _used_marker(self, key: str) -> str:
        return f"{self.base}/used/{key[:2]}/{key}"

    def _touch_used(self, key: str) -> None:
        """Record a use of ``key`` (best effort: a store that cannot take it only loses the date)."""
        self._backend.touch(self._used_marker(key))

    def check_writable(self) -> None:
        """Make sure entries can be written here, before any stage runs (memoised per process).

        Creates and removes a probe file under ``<root>/tmp/``.  A full disk passes: the run goes on and
        stores what it can (see :meth:`put`).  The size cap is resolved here too, so that a bad setting
        fails before the first stage.

        Raises:
            CacheError: naming the root, when the probe cannot be written or removed; a size cap setting
                that is not a size.
        """
        self.max_size  # noqa: B018 - resolved now: a bad setting fails here, not in the background writer
        if self._writable_id in _WRITABLE:
            return
        try:
            self._backend.probe(f"{self.base}/tmp/probe.{uuid.uuid4().hex}")
        except OSError as exc:
            if exc.errno not in _NO_SPACE:
                raise CacheError(f"The cache store {self.root!r} is not writable: {exc}") from exc
        except Exception as exc:  # noqa: BLE001 - every backend has its own errors (PermissionError, ClientError...)
            raise CacheError(f"The cache store {self.root!r} is not writable: {exc}") from exc
        _WRITABLE[self._writable_id] = True

    def aux_path(self, *parts: str) -> str:
        """A path on :attr:`fs`, beside the entries, for the store's own small files (plan records).

        Args:
            *parts (str): the path's components below the root, e.g. ``('plans', 'pipe.json')``.
        """
        return "/".join([self.base, *parts])

    # -- writing ----------------------------------------------------------------------------------------
    def put(self, key: str, files: Mapping[str, bytes], meta: Mapping[str, Any] | None = None,
            durable: bool = True) -> None:
        """Store ``files`` under ``key``, atomically; a valid existing entry is kept, a broken one replaced.

        Large files are compressed (see the module docstring); :meth:`get` returns them as given.

        Args:
            key (str): the cache key (hex).
            files (dict[str, bytes]): the entry's files, by name.
            meta (dict, None): JSON-able facts kept in the manifest (stage name, seconds...); None: none.
            durable (bool, True): False skips the fsyncs of a local write (budget points): the rename still
                protects against a killed process, and after an OS crash a file not yet on disk fails
                its checksum, so the entry reads as missing, never as a wrong one.

        Raises:
            CacheError: naming the store when the entry cannot be written (disk full even after evicting
                what the size cap may evict, read-only...); nothing of the failed write is left behind.
        """
        token = uuid.uuid4().hex
        objects, infos = self._encode(files, token)
        manifest = {"key": key, "created": time.time(), "meta": dict(meta or {}), "files": infos}
        payload = json.dumps(sign_manifest(manifest, self._secret), sort_keys=True).encode()
        n_bytes = sum(len(b) for b in objects.values())
        try:
            try:
                t = time.perf_counter()
                self._commit(key, objects, payload, token, durable)
                if durable:  # the bandwidth the store policy weighs (unsynced writes are not what it is about)
                    note_write(self, n_bytes, time.perf_counter() - t)
            except OSError as exc:
                if exc.errno not in _NO_SPACE or not store_cap.make_room(self, n_bytes + len(payload)):
                    raise
                self._commit(key, objects, payload, uuid.uuid4().hex, durable)  # once more, with room made
        except OSError as exc:
            raise CacheError(f"Could not write cache entry {key[:12]} in the store {self.root!r}: {exc}") from exc

    def _encode(self, files: Mapping[str, bytes], token: str) -> tuple[dict[str, bytes], dict[str, dict[str, Any]]]:
        """``(stored bytes by object name, manifest file records by file name)`` of an entry's ``files``."""
        objects, infos = {}, {}
        for name, data in files.items():
            blob, codec = store_codec.encode(name, data)
            info: dict[str, Any] = {"size": len(blob), "sha256": hashlib.sha256(blob).hexdigest(),
                                    "format": store_files.format_of(name)}
            if codec is not None:
                info.update(codec=codec, raw_size=len(data))
            obj = self._backend.object_name(name, token)
            if obj is not None:
                info["object"] = obj
            objects[obj or name] = blob
            infos[name] = info
        return objects, infos

    def _commit(self, key: str, objects: Mapping[str, bytes], payload: bytes, token: str, durable: bool) -> None:
        self._backend.commit_entry(self._entry_dir(key), objects, payload, token, durable,
                                   lambda: self._valid_entry(key))

    # -- reading ----------------------------------------------------------------------------------------
    def _read_manifest(self, key: str, warn: bool = False, trusted: bool = True) -> "Manifest | None":
        """The manifest of ``key`` when it parses, names ``key`` and is trusted (signed with the store's key,
        or the store trusts unsigned entries: :func:`store_trust.admit`, which warns when ``warn``; ``trusted``
        False skips that check: a listing, which reads no file of the entry); else None."""
        entry = self._entry_dir(key)
        self._backend.refresh(entry)  # another process may have written it since we listed
        try:
            manifest = json.loads(self._backend.read_bytes(f"{entry}/{store_files.MANIFEST}"))
        except (FileNotFoundError, OSError, ValueError):
            return None
        if not store_files.well_formed(manifest) or manifest.get("key") != key:
            return None
        return manifest if not trusted or store_trust.admit(self, key, manifest, warn) else None

    def _read_files(self, key: str, manifest: "Manifest",
                    decode: bool = True) -> tuple[dict[str, bytes] | None, bool]:
        """``(files, damaged)``: the entry's files (decompressed unless ``decode`` is False), or None and
        whether the entry is damaged (a file fails its checksum) rather than gone (a file is missing:
        removed meanwhile)."""
        files = {}
        for name, info in manifest["files"].items():
            try:
                data = self._backend.read_bytes(f"{self._entry_dir(key)}/{info.get('object', name)}")
            except (FileNotFoundError, OSError):
                return None, False
            if len(data) != info["size"] or hashlib.sha256(data).hexdigest() != info["sha256"]:
                return None, True
            if decode:
                try:
                    data = store_codec.decode(info.get("codec"), data, info.get("raw_size"))
                except ValueError:
                    return None, True
            files[name] = data
        return files, False

    def _valid_entry(self, key: str) -> bool:
        manifest = self._read_manifest(key)
        return manifest is not None and self._read_files(key, manifest, decode=False)[0] is not None

    def get(self, key: str) -> "tuple[dict[str, bytes], Manifest] | None":
        """Return ``(files, manifest)`` for ``key``, or None when absent, truncated, corrupted or untrusted.

        An entry whose files do not match their checksums is removed.  An entry whose manifest is
        unsigned or signed with another key is never read (unless the store trusts unsigned entries):
        None is returned (the entry is left for the next write to replace) and an
        :class:`UntrustedEntryWarning` names the key, why it is refused and who could have written it.
        The entry's use is recorded before its files are read (so that the size cap does not evict it).

        Args:
            key (str): the cache key.
        """
        manifest = self._read_manifest(key, warn=True)
        if manifest is None:
            return None
        self._touch_used(key)
        files, damaged = self._read_files(key, manifest)
        if files is None:
            if damaged:
                self.delete(key)
            return None
        return files, manifest

    def contains(self, key: str) -> bool:
        """True when a complete, trusted manifest exists for ``key`` (checksums are checked by :meth:`get`)."""
        return self._read_manifest(key) is not None

    def manifest(self, key: str) -> "Manifest | None":
        """The trusted manifest of ``key`` (its files unread), or None."""
        return self._read_manifest(key)

    # -- housekeeping -----------------------------------------------------------------------------------
    def delete(self, key: str) -> None:
        """Remove the entry of ``key`` (nothing happens when it is absent); readers see it vanish at once."""
        self._backend.remove_entry(self._entry_dir(key))
        self._backend.discard(self._used_marker(key))

    def entries(self, memo: dict[str, Any] | None = None) -> list[EntryInfo]:
        """Every complete entry, oldest first, as :class:`EntryInfo` (with its stage, pipeline and kind from its
        manifest, its last use, and whether it is trusted: an untrusted entry is listed, counted and evicted,
        never read; see :func:`store_files.list_entries`).

        Args:
            memo (dict, None): ``{key: EntryInfo}`` of manifests already read (entries never change once
                committed): only the keys missing from it are read, and it is updated (the size cap's scans).
        """
        return store_files.list_entries(self, memo)

    def resolve_key(self, prefix: str) -> str:
        """The full key of the one entry whose key starts with ``prefix`` (see :func:`cache_admin.resolve_key`).

        Raises:
            CacheError: no entry, or several, start with ``prefix``.
        """
        return cache_admin.resolve_key(self, prefix)

    def gc(self, older_than: float, now: float | None = None, dry_run: bool = False) -> list[EntryInfo]:
        """Remove the entries unused for ``older_than`` seconds (see :func:`cache_admin.gc`).

        Raises:
            CacheError: a negative or non-numeric ``older_than``.
        """
        return cache_admin.gc(self, older_than, now=now, dry_run=dry_run)

    def size(self) -> int:
        """Total bytes of the complete entries (as stored)."""
        return sum(e.size for e in self.entries())

    def clear(self) -> None:
        """Remove every entry, their budget point and observed-input indexes, and leftovers of interrupted
        writes (pins, plan records and ``config.toml`` stay)."""
        for sub in ("entries", "tmp", "used", "points", "observed"):
            self._backend.discard(f"{self.base}/{sub}", recursive=True)
        store_cap.forget(self)
