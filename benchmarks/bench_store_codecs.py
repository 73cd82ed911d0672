"""Which codec the store compresses large entries with: zstandard or lz4 (and zlib, what it used before),
measured on the files of real entries.

    python benchmarks/bench_store_codecs.py [STORE_DIR ...] [--max-files 6] [--repeat 3]

For each store directory given (default ``.arlo_cache``), the largest file of each stage (a budget point's
``state.pkl``, a model's ``artefacts.pkl``...) is compressed and decompressed with each codec and level,
single-threaded, best of ``--repeat``; Parquet files are shown for their size only (they keep their own
codec).  Prints one row per file and codec: ratio (raw / compressed), compression and decompression
speed in MB/s of raw bytes, and the seconds a 100 MB entry would take to compress + decompress.
"""

import argparse
import glob
import json
import os
import time
import zlib


def _codecs():
    import lz4.frame
    import zstandard

    out = {"zlib-1 (before)": (lambda b: zlib.compress(b, 1), zlib.decompress)}
    for level in (-1, 1, 3):
        c, d = zstandard.ZstdCompressor(level=level), zstandard.ZstdDecompressor()
        out[f"zstd-{level}"] = (c.compress, d.decompress)
    out["lz4 (default)"] = (lambda b: lz4.frame.compress(b), lz4.frame.decompress)
    return out


def _files(root, max_files):
    """``[(label, name, path, size)]``: the largest non-Parquet file per stage (budget points of one stage
    count as one stage), largest first."""
    best = {}
    for manifest in glob.glob(os.path.join(root, "entries", "*", "*", "manifest.json")):
        with open(manifest) as fh:
            m = json.load(fh)
        stage = m.get("meta", {}).get("stage", "?")
        group = stage.split(" @")[0] + (" (budget point)" if "continuation" in m.get("meta", {}) else "")
        for name, info in m["files"].items():
            if name.endswith(".parquet") or info.get("codec"):
                continue
            path = os.path.join(os.path.dirname(manifest), info.get("object", name))
            if group not in best or info["size"] > best[group][3]:
                best[group] = (group, name, path, info["size"])
    return sorted(best.values(), key=lambda r: -r[3])[:max_files]


def _best(fn, arg, repeat):
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn(arg)
        times.append(time.perf_counter() - t)
    return min(times), out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("stores", nargs="*", default=[".arlo_cache"])
    ap.add_argument("--max-files", type=int, default=6)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    codecs = _codecs()
    print(f"{'file':58} {'codec':16} {'ratio':>6} {'comp MB/s':>10} {'dec MB/s':>9} {'s/100MB':>8}")
    for root in args.stores:
        for group, name, path, size in _files(root, args.max_files):
            with open(path, "rb") as fh:
                raw = fh.read()
            what = f"{group[:40]} {name} {size / 2**20:.1f} MiB"
            for codec, (comp, dec) in codecs.items():
                tc, packed = _best(comp, raw, args.repeat)
                td, back = _best(dec, packed, args.repeat)
                assert back == raw
                mb = len(raw) / 1e6
                print(f"{what:58} {codec:16} {len(raw) / len(packed):6.2f} {mb / tc:10.0f} {mb / td:9.0f} "
                      f"{(tc + td) * 100 / mb:8.2f}")
                what = ""
        for parquet in glob.glob(os.path.join(root, "entries", "*", "*", "*.parquet"))[:1]:
            print(f"{'(Parquet, kept as written) ' + os.path.basename(parquet):58} "
                  f"{os.path.getsize(parquet) / 2**20:.1f} MiB")


if __name__ == "__main__":
    main()
