"""The files of the store's entries: their formats, the writes of one file (synced or not, local or an
fsspec object), the listing of a store's entries, and :class:`EntryInfo`, what a listing shows of one.

:class:`~arlo_dag.engine.cache.Store` decides what to write (files, manifest, signature); its backend
(:mod:`arlo_dag.engine.store_local`, :mod:`arlo_dag.engine.store_fsspec`) commits it with the writes
of this module.
"""

import hashlib
import os
from typing import TYPE_CHECKING, Any

from arlo_dag.engine import cache_admin, store_trust

if TYPE_CHECKING:
    Manifest = dict[str, Any]  # an entry's manifest.json: key, created, meta, files (name -> size, sha256, format...)
    from arlo_dag.engine.cache import Store

__all__ = ["EntryInfo", "MANIFEST", "format_of", "runs_code", "well_formed", "write_synced", "write_plain",
           "write_object", "list_entries"]


MANIFEST = "manifest.json"
_CHUNK = 4 * 2**20
# a stored file's format by its name's ending (:mod:`arlo_dag.engine.safe_formats`); the first match wins
_FORMATS = ((".parquet", "parquet"), (".npz", "npz"), (".safetensors", "safetensors"), (".skops", "skops"),
            (".ubj.json", "json"), (".cbm.json", "json"), (".ubj", "xgboost-ubj"), (".cbm", "catboost-cbm"),
            (".json", "json"), (".pkl", "cloudpickle"), (".pkl.zlib", "cloudpickle"))
_RUNS_CODE = ("cloudpickle",)


def format_of(name: str) -> str:
    """The format of a stored file named ``name`` (``'parquet'``, ``'npz'``, ``'safetensors'``, ``'skops'``,
    ``'xgboost-ubj'``, ``'catboost-cbm'``, ``'json'``, ``'cloudpickle'``; ``'bytes'`` for another name):
    what the store writes into the manifest beside each file."""
    return next((fmt for end, fmt in _FORMATS if name.endswith(end)), "bytes")


def runs_code(fmt: str) -> bool:
    """True for a format whose reading runs code (a pickle)."""
    return fmt in _RUNS_CODE


class EntryInfo:
    """What ``arlo_dag cache ls`` shows of one entry.

    Attributes:
        key (str), stage (str: the stage's label, '?' when unrecorded), pipeline (str: the pipeline or
        block whose run wrote it, '' when unrecorded), size (int: bytes as stored, compressed or not),
        created (float: epoch seconds), last_used (float: the last read, or ``created`` when never read),
        files (list[str]), kind (str: 'datasets', 'models', 'points', 'evaluations' or 'other': see
        :func:`~arlo_dag.engine.cache_admin.entry_kind`), raw_size (int: bytes once decompressed),
        meta (dict: the manifest's metadata, as it claims when untrusted), trusted (bool: signed with the
        store's key, or the store trusts unsigned entries; an untrusted entry is never read).
    """

    __slots__ = ("key", "stage", "size", "created", "files", "pipeline", "last_used", "kind", "raw_size", "meta",
                 "trusted")

    def __init__(self, key: str, stage: str, size: int, created: float, files: list[str], pipeline: str = "",
                 last_used: float | None = None, kind: str = "other", raw_size: int | None = None,
                 meta: dict[str, Any] | None = None, trusted: bool = True) -> None:
        self.key, self.stage, self.size, self.created, self.files = key, stage, size, created, files
        self.pipeline = pipeline
        self.last_used = created if last_used is None else max(created, last_used)
        self.kind = kind
        self.raw_size = size if raw_size is None else raw_size
        self.meta = meta or {}
        self.trusted = trusted

    @classmethod
    def of(cls, key: str, manifest: "Manifest", last_used: float | None = None) -> "EntryInfo":
        """The EntryInfo of the (well-formed) ``manifest`` of ``key``, last used at ``last_used`` (epoch
        seconds; None: when it was created)."""
        files = manifest["files"]
        meta = manifest.get("meta") or {}
        return cls(key, meta.get("stage", "?"), sum(f["size"] for f in files.values()), manifest.get("created", 0.0),
                   sorted(files), pipeline=meta.get("pipeline") or "", last_used=last_used,
                   kind=cache_admin.entry_kind(manifest),
                   raw_size=sum(f.get("raw_size", f["size"]) for f in files.values()), meta=meta)

    def __repr__(self) -> str:
        return f"EntryInfo({self.key[:12]}, {self.stage}, {self.size} B)"


def well_formed(manifest: Any) -> bool:
    """True when ``manifest`` (parsed JSON) is a dict whose ``files`` map names to records with an int
    ``size`` and a str ``sha256``."""
    if not isinstance(manifest, dict) or not isinstance(manifest.get("files"), dict):
        return False
    return all(isinstance(i, dict) and isinstance(i.get("size"), int) and isinstance(i.get("sha256"), str)
               for i in manifest["files"].values())


def write_synced(path: str, data: bytes) -> None:
    """Write ``data`` to the local file ``path`` and fsync it."""
    with open(path, "wb") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())


def write_plain(path: str, data: bytes) -> None:
    """Write without fsync (``Store.put(durable=False)``)."""
    with open(path, "wb") as fh:
        fh.write(data)


def write_object(fs: Any, path: str, data: bytes) -> None:
    """Write ``data`` to ``path`` on a (remote) fsspec filesystem, in chunks."""
    with fs.open(path, "wb") as fh:
        for start in range(0, len(data), _CHUNK):
            fh.write(data[start:start + _CHUNK])


_TRUST_STAMP = "\0trust"  # the memo's note of the key and trust its EntryInfos were judged with


def list_entries(store: "Store", memo: dict[str, Any] | None = None) -> list[EntryInfo]:
    """Every complete entry of ``store``, trusted or not, oldest first, as :class:`EntryInfo`.

    Args:
        store (Store): the store.
        memo (dict, None): ``{key: EntryInfo}`` already read, updated (see
            :meth:`arlo_dag.engine.cache.Store.entries`); one judged with another key or trust is emptied.
    """
    stamp = (hashlib.sha256(store._secret or b"").hexdigest(), store.trust_unsigned)
    if memo is not None and memo.get(_TRUST_STAMP) != stamp:
        memo.clear()
    try:
        store.fs.invalidate_cache()
        manifests = store.fs.glob(f"{store.base}/entries/*/*/{MANIFEST}")
    except (FileNotFoundError, OSError):
        return []
    used = cache_admin.last_uses(store)
    out = []
    for path in manifests:
        key = path.rstrip("/").split("/")[-2]
        info = memo.get(key) if memo is not None else None
        if info is None:
            m = store._read_manifest(key, trusted=False)
            if m is None:
                continue
            info = EntryInfo.of(key, m)
            info.trusted = store_trust.admit(store, key, m)
            if memo is not None:
                memo[key] = info
        out.append(EntryInfo(info.key, info.stage, info.size, info.created, info.files, info.pipeline, used.get(key),
                             info.kind, info.raw_size, info.meta, info.trusted))
    if memo is not None:
        for gone in set(memo) - {e.key for e in out} - {_TRUST_STAMP}:
            del memo[gone]
        memo[_TRUST_STAMP] = stamp
    return sorted(out, key=lambda e: e.created)
