"""How the files of a store entry are compressed: zstandard, level 1, for files that are large and shrink.

A file of at least :data:`MIN_BYTES` is written zstd-compressed when that saves at least a tenth of its
bytes; Parquet files keep their own codec and are written as they are.  Whether a large file is worth
compressing is first judged on a sample (its first MiB): a file that the sample says will not shrink
(random bytes, already compressed data) is not compressed at all.

The manifest of the entry says, per file, ``codec`` (``'zstd'``) and ``raw_size`` (the bytes a reader
gets back) beside ``size`` and ``sha256``, which are those of the stored bytes: checksums are checked
before anything is decompressed, and the signature of a signed store covers the codec too.  Readers
get the original bytes back (:func:`decode`); entries written before compression (no ``codec``) read
as they are.

Why zstd level 1: on the files of real entries (a budget point and the final model of the default
FQI pipeline, ~91 MiB of pickled forests each) it stores 2.8-2.9x smaller, lz4 2.2-2.3x; it costs
0.2-0.8 s more per 100 MB to compress and decompress, the compression in the background writer
(``benchmarks/bench_store_codecs.py``; figures in ``benchmarks/README.md``).  Under a size cap the
bytes are what counts.
"""

from collections.abc import Mapping
from typing import Any

__all__ = ["CODEC", "LEVEL", "MIN_BYTES", "encode", "decode", "estimate", "worth_compressing"]

CODEC = "zstd"
LEVEL = 1
MIN_BYTES = 64 * 1024
_SAMPLE = 2**20
_KEEP_BELOW = 0.9  # compressed / raw: kept only when it saves at least a tenth
_OWN_CODEC = (".parquet",)  # formats compressed by their own codec


def _zstd() -> Any:
    import zstandard

    return zstandard


def _candidate(name: str, data: bytes) -> bool:
    return len(data) >= MIN_BYTES and not name.endswith(_OWN_CODEC)


def _sample_ratio(data: bytes) -> float:
    """Compressed / raw size of the first MiB of ``data``."""
    sample = bytes(memoryview(data)[:_SAMPLE])
    return len(_zstd().ZstdCompressor(level=LEVEL).compress(sample)) / max(len(sample), 1)


def worth_compressing(name: str, data: bytes) -> bool:
    """True when ``name``'s ``data`` is large, not a format with its own codec, and (judged on a 1 MiB
    sample when it is larger than two) shrinks by at least a tenth."""
    if not _candidate(name, data):
        return False
    return len(data) <= 2 * _SAMPLE or _sample_ratio(data) < _KEEP_BELOW  # a small one is tried whole


def encode(name: str, data: bytes) -> tuple[bytes, str | None]:
    """``(stored bytes, codec or None)`` for a file ``name`` holding ``data``."""
    if not worth_compressing(name, data):
        return data, None
    packed: bytes = _zstd().ZstdCompressor(level=LEVEL).compress(data)
    if len(packed) >= _KEEP_BELOW * len(data):
        return data, None
    return packed, CODEC


def decode(codec: str | None, data: bytes, raw_size: int | None = None) -> bytes:
    """The original bytes of a stored file (``codec`` None: ``data`` itself).

    Raises:
        ValueError: an unknown codec, bytes that do not decompress, or a result of the wrong size.
    """
    if codec is None:
        return data
    if codec != CODEC:
        raise ValueError(f"unknown codec {codec!r}")
    zstd = _zstd()
    try:
        out: bytes = zstd.ZstdDecompressor().decompress(data)
    except zstd.ZstdError as exc:
        raise ValueError(f"zstd: {exc}") from exc
    if raw_size is not None and len(out) != raw_size:
        raise ValueError(f"decompressed to {len(out)} bytes, the manifest says {raw_size}")
    return out


def estimate(files: Mapping[str, bytes]) -> tuple[int, int]:
    """``(stored bytes, raw bytes compressed)`` that :func:`encode` would give ``files``, estimated from a
    1 MiB sample of each large file (what the store policy weighs before the write; a few ms)."""
    stored = packed = 0
    for name, data in files.items():
        ratio = _sample_ratio(data) if _candidate(name, data) else 1.0
        if ratio < _KEEP_BELOW:
            stored += int(len(data) * ratio)
            packed += len(data)
        else:
            stored += len(data)
    return stored, packed
