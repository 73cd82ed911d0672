"""Compression in the store: large files written zstd-compressed, transparently for readers, checksums
and signatures; small, incompressible and Parquet files written as they are."""

import json
import os
import random

import pytest

from arlo_dag import Store
from arlo_dag.engine import store_codec
from arlo_dag.engine.store_signing import UntrustedEntryWarning

KEY = "c0" * 32
BIG = b"0123456789abcdef" * (2**20 // 16) * 3  # 3 MiB, compressible
RANDOM = random.Random(0).randbytes(3 * 2**20)  # incompressible


def _manifest(store, key=KEY):
    with open(os.path.join(store._entry_dir(key), "manifest.json")) as fh:
        return json.load(fh)


def test_large_compressible_files_are_stored_compressed_and_read_back_whole(tmp_path):
    store = Store(str(tmp_path))
    files = {"artefacts.pkl": BIG, "small.pkl": b"x" * 100, "noise.bin": RANDOM, "train_data.parquet": BIG}
    store.put(KEY, files, meta={"stage": "S(s)"})
    info = _manifest(store)["files"]
    assert info["artefacts.pkl"]["codec"] == "zstd" and info["artefacts.pkl"]["raw_size"] == len(BIG)
    assert info["artefacts.pkl"]["size"] < len(BIG) / 10
    on_disk = os.path.getsize(os.path.join(store._entry_dir(KEY), "artefacts.pkl"))
    assert on_disk == info["artefacts.pkl"]["size"]  # size and sha256 are those of the stored bytes
    for name in ("small.pkl", "noise.bin", "train_data.parquet"):  # too small, incompressible, own codec
        assert "codec" not in info[name] and info[name]["size"] == len(files[name])
    got, _ = store.get(KEY)
    assert got == files
    (entry,) = store.entries()
    assert entry.raw_size == sum(len(b) for b in files.values()) > entry.size


def test_a_corrupted_compressed_file_fails_its_checksum_and_the_entry_is_dropped(tmp_path):
    store = Store(str(tmp_path))
    store.put(KEY, {"artefacts.pkl": BIG})
    path = os.path.join(store._entry_dir(KEY), "artefacts.pkl")
    with open(path, "r+b") as fh:
        fh.seek(10)
        fh.write(b"\xff\xff")
    assert store.get(KEY) is None and not os.path.exists(store._entry_dir(KEY))


def test_a_signed_compressed_entry_verifies_and_its_codec_cannot_be_tampered_with(tmp_path):
    store = Store(str(tmp_path), secret="s3cret")
    store.put(KEY, {"artefacts.pkl": BIG})
    assert store.get(KEY)[0]["artefacts.pkl"] == BIG
    manifest = _manifest(store)
    manifest["files"]["artefacts.pkl"]["codec"] = "lz4"  # a changed codec is a changed manifest
    with open(os.path.join(store._entry_dir(KEY), "manifest.json"), "w") as fh:
        json.dump(manifest, fh)
    with pytest.warns(UntrustedEntryWarning):
        assert store.get(KEY) is None


def test_decode_refuses_unknown_codecs_and_wrong_sizes():
    packed, codec = store_codec.encode("a.pkl", BIG)
    assert codec == "zstd" and store_codec.decode(codec, packed, len(BIG)) == BIG
    with pytest.raises(ValueError, match="unknown codec"):
        store_codec.decode("lz4", packed)
    with pytest.raises(ValueError, match="manifest says"):
        store_codec.decode(codec, packed, len(BIG) + 1)
    assert store_codec.encode("a.pkl", RANDOM) == (RANDOM, None)  # the sample says it will not shrink


def test_estimate_matches_what_encode_does():
    files = {"artefacts.pkl": BIG, "noise.bin": RANDOM, "train_data.parquet": BIG}
    stored, packed = store_codec.estimate(files)
    assert packed == len(BIG)  # only the compressible pickle
    real = sum(len(store_codec.encode(n, b)[0]) for n, b in files.items())
    assert abs(stored - real) < 0.01 * real
