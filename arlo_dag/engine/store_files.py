"""The files of the store's entries: how an entry is committed on a local disk, the small markers beside
the entries, and :class:`EntryInfo`, what a listing shows of an entry.

:class:`~arlo_dag.engine.cache.Store` decides what to write (files, manifest, signature); this module
holds the file operations it does it with.
"""

import hashlib
import os
import shutil

from arlo_dag.engine import cache_admin, store_trust

__all__ = ["EntryInfo", "MANIFEST", "format_of", "runs_code", "well_formed", "write_synced", "write_plain", "write_object", "touch_marker",
           "probe", "commit_local_entry", "list_entries"]

MANIFEST = "manifest.json"
_CHUNK = 4 * 2**20
# a stored file's format by its name's ending (:mod:`arlo_dag.engine.safe_formats`); the first match wins
_FORMATS = ((".parquet", "parquet"), (".npz", "npz"), (".safetensors", "safetensors"), (".skops", "skops"),
            (".ubj.json", "json"), (".cbm.json", "json"), (".ubj", "xgboost-ubj"), (".cbm", "catboost-cbm"),
            (".json", "json"), (".pkl", "cloudpickle"), (".pkl.zlib", "cloudpickle"))
_RUNS_CODE = ("cloudpickle",)


def format_of(name):
    """The format of a stored file named ``name`` (``'parquet'``, ``'npz'``, ``'safetensors'``, ``'skops'``,
    ``'xgboost-ubj'``, ``'catboost-cbm'``, ``'json'``, ``'cloudpickle'``; ``'bytes'`` for another name):
    what the store writes into the manifest beside each file."""
    return next((fmt for end, fmt in _FORMATS if name.endswith(end)), "bytes")


def runs_code(fmt):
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

    def __init__(self, key, stage, size, created, files, pipeline="", last_used=None, kind="other", raw_size=None,
                 meta=None, trusted=True):
        self.key, self.stage, self.size, self.created, self.files = key, stage, size, created, files
        self.pipeline = pipeline
        self.last_used = created if last_used is None else max(created, last_used)
        self.kind = kind
        self.raw_size = size if raw_size is None else raw_size
        self.meta = meta or {}
        self.trusted = trusted

    @classmethod
    def of(cls, key, manifest, last_used=None):
        """The EntryInfo of a (well-formed) manifest."""
        files = manifest["files"]
        meta = manifest.get("meta") or {}
        return cls(key, meta.get("stage", "?"), sum(f["size"] for f in files.values()), manifest.get("created", 0.0),
                   sorted(files), pipeline=meta.get("pipeline") or "", last_used=last_used,
                   kind=cache_admin.entry_kind(manifest),
                   raw_size=sum(f.get("raw_size", f["size"]) for f in files.values()), meta=meta)

    def __repr__(self):
        return f"EntryInfo({self.key[:12]}, {self.stage}, {self.size} B)"


def well_formed(manifest):
    if not isinstance(manifest, dict) or not isinstance(manifest.get("files"), dict):
        return False
    return all(isinstance(i, dict) and isinstance(i.get("size"), int) and isinstance(i.get("sha256"), str)
               for i in manifest["files"].values())


def write_synced(path, data):
    with open(path, "wb") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())


def write_plain(path, data):
    """Write without fsync (``Store.put(durable=False)``)."""
    with open(path, "wb") as fh:
        fh.write(data)


def write_object(fs, path, data):
    """Write ``data`` to ``path`` on a (remote) fsspec filesystem, in chunks."""
    with fs.open(path, "wb") as fh:
        for start in range(0, len(data), _CHUNK):
            fh.write(data[start:start + _CHUNK])


def touch_marker(fs, local, marker):
    """Create ``marker`` or set its modification time to now (best effort, no fsync)."""
    try:
        if local:
            try:
                os.utime(marker)
            except FileNotFoundError:
                os.makedirs(os.path.dirname(marker), exist_ok=True)
                with open(marker, "ab"):
                    pass
        else:
            fs.pipe_file(marker, b"")
    except Exception:  # noqa: BLE001 - every backend has its own errors; the date is not worth a failed read
        pass


def probe(fs, local, path):
    """Write and remove a small file at ``path`` (raises what the backend raises when it cannot)."""
    if local:
        os.makedirs(os.path.dirname(path), exist_ok=True)
        try:
            with open(path, "wb") as fh:
                fh.write(b"probe")
        finally:
            if os.path.exists(path):
                os.remove(path)
    else:
        fs.pipe_file(path, b"probe")
        fs.rm(path)


def commit_local_entry(tmp, final, files, payload, durable, is_valid):
    """Write an entry's ``files`` and manifest ``payload`` in the folder ``tmp`` and rename it to ``final``.

    A folder already at ``final`` that is not a valid entry (``is_valid()`` False: a damaged or missing
    manifest) is renamed aside and replaced; a valid one, stored by a concurrent writer, is kept.
    ``durable`` fsyncs each file.  Nothing of a failed write stays behind.

    Raises:
        OSError: the write or the rename failed (after 8 turns of losing races to concurrent writers).
    """
    try:
        os.makedirs(tmp)
        write = write_synced if durable else write_plain
        for name, data in files.items():
            write(os.path.join(tmp, name), data)
        write(os.path.join(tmp, MANIFEST), payload)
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
            if is_valid():
                return  # a concurrent writer stored this key first: keep theirs
            trash = f"{tmp}.broken"
            try:
                os.rename(final, trash)  # readers now see the entry as missing, as it is
            except FileNotFoundError:
                continue  # another writer moved it first
            shutil.rmtree(trash, ignore_errors=True)
        raise error
    finally:
        if os.path.exists(tmp):
            shutil.rmtree(tmp, ignore_errors=True)


_TRUST_STAMP = "\0trust"  # the memo's note of the key and trust its EntryInfos were judged with


def list_entries(store, memo=None):
    """Every complete entry of ``store``, trusted or not, oldest first, as :class:`EntryInfo` (see
    :meth:`arlo_dag.engine.cache.Store.entries`; a ``memo`` judged with another key or trust is dropped)."""
    stamp = (hashlib.sha256(store._secret or b"").hexdigest(), store.trust_unsigned)
    if memo is not None and memo.get(_TRUST_STAMP) != stamp:
        memo.clear()
    try:
        store.fs.invalidate_cache()
        manifests = store.fs.glob(f"{store._base}/entries/*/*/{MANIFEST}")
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
