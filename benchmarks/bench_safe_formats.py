"""Entries in formats that run no code, against cloudpickle: the default run's store, file by file, and how
long its entries take to load each way.

    OMP_NUM_THREADS=1 python benchmarks/bench_safe_formats.py [--repeat 5] [--cache DIR]

Runs the built-in default pipeline (``python -m arlo_dag run``: 50,000 random CarOnHill samples, FQI with
50 extra-trees for 20 iterations) in a fresh temporary folder (or reads the store ``--cache DIR`` of such a
run), then prints:

- **the store's listing**: each entry's kind and stage and each of its files with the format its
  manifest records and its stored size, and whether any dataset, array, forest or network is a pickle
  (the only pickles allowed are the small ``artefacts.pkl`` skeletons);
- **load times**, best of ``--repeat``, single process: the dataset (Parquet, what the store writes,
  against the same ``TabularDataSet`` cloudpickled), the FQI model's forests (skops shells with their
  trees' arrays in ``.npz``, against cloudpickle), the FQI output decoded from its files in memory,
  a budget point (JSON + ``.npz`` against cloudpickle), and each whole entry as a cache hit reads it
  (``load_output``: checksums, zstd, decoding) against the same entry written as before this change
  (one whole cloudpickle ``artefacts.pkl``, zstd-compressed by the same store);
- one JSON line with every figure.
"""

import argparse
import io
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)


def _cold_run(folder):
    env = {k: v for k, v in os.environ.items() if k not in ("ARLO_DAG_CACHE", "ARLO_DAG_POINT_EVERY",
                                                            "ARLO_DAG_NO_CONTINUATION")}
    env["PYTHONPATH"] = ROOT + os.pathsep + env.get("PYTHONPATH", "")
    start = time.perf_counter()
    out = subprocess.run([sys.executable, "-m", "arlo_dag", "run"], cwd=folder, env=env, capture_output=True,
                         text=True)
    if out.returncode != 0:
        raise RuntimeError(f"`python -m arlo_dag run` failed ({out.returncode}):\n{out.stderr[-3000:]}")
    return time.perf_counter() - start


def _best(fn, repeat):
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def _listing(store):
    """Lines of the store's listing, and the pickles that hold a dataset, an array, a forest or a network."""
    from arlo_dag.app.cache_command import human_size

    lines, bad = [], []
    for e in sorted(store.entries(), key=lambda e: (e.kind, e.stage)):
        manifest = store.manifest(e.key)
        lines.append(f"{e.key[:12]}  {e.kind:11} {e.stage}")
        for name, info in sorted(manifest["files"].items()):
            fmt = info.get("format", "?")
            lines.append(f"    {name:28} {fmt:13} {human_size(info['size']):>10}"
                         + (f"  ({info['codec']})" if info.get("codec") else ""))
            if fmt == "cloudpickle" and name != "artefacts.pkl":
                bad.append(f"{e.stage}: {name}")
    return lines, bad


def _models(output):
    """The scikit-learn estimators inside the FQI output's policy (its action regressor's forests)."""
    from stages.common.budget_state import _models

    return list(_models(output.policy.approximator))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5, help="best of this many loads (default 5)")
    ap.add_argument("--cache", default=None, help="the store of a default run (default: run one in a temp folder)")
    args = ap.parse_args(argv)

    import cloudpickle

    from arlo_dag.engine import safe_formats
    from arlo_dag.engine.cache import Store
    from arlo_dag.engine.outputs_io import load_output
    from arlo_dag.engine.point_sink import decode_state
    from arlo_dag.units.dataset import read_parquet

    tmp = None
    figures = {}
    if args.cache is None:
        tmp = tempfile.mkdtemp(prefix="arlo_safe_formats_")
        figures["cold_run_s"] = round(_cold_run(tmp), 1)
        cache = os.path.join(tmp, ".arlo_cache")
    else:
        cache = args.cache
    try:
        store = Store(cache)
        lines, bad = _listing(store)
        print("== the default run's store (format as each manifest records it)")
        print("\n".join(lines))
        print(f"pickles holding a dataset, an array, a forest or a network: {bad or 'none'}")
        figures["pickled_data_files"] = bad
        entries = store.entries()
        data_e = next(e for e in entries if e.kind == "datasets")
        model_e = next(e for e in entries if e.kind == "models" and "FQI" in e.stage)
        point_e = max((e for e in entries if e.kind == "points"), key=lambda e: e.size)

        # the old layout: the same outputs as one whole cloudpickle, in a store beside (same codec, same key)
        old = Store(os.path.join(os.path.dirname(cache), ".old_layout"))
        for e in (data_e, model_e):
            files, manifest = store.get(e.key)
            rest = safe_formats.decode(files, "artefacts")
            legacy = {"artefacts.pkl": cloudpickle.dumps(rest)}
            if "train_data.parquet" in files:
                legacy["train_data.parquet"] = files["train_data.parquet"]
            old.put(e.key, legacy, meta=manifest["meta"])

        data_files = store.get(data_e.key)[0]
        dataset = read_parquet(io.BytesIO(data_files["train_data.parquet"]))
        data_pickle = cloudpickle.dumps(dataset)
        t = {"dataset_parquet": _best(lambda: read_parquet(io.BytesIO(data_files["train_data.parquet"])), args.repeat),
             "dataset_cloudpickle": _best(lambda: cloudpickle.loads(data_pickle), args.repeat)}
        model_files = store.get(model_e.key)[0]
        output, _ = load_output(store, model_e.key)
        forests = _models(output)
        forest_pickle = cloudpickle.dumps(forests)
        forest_files = safe_formats.encode(forests, "forests")  # skops shells, the trees' arrays in .npz
        t["forests_skops"] = _best(lambda: safe_formats.decode(forest_files, "forests"), args.repeat)
        t["forests_cloudpickle"] = _best(lambda: cloudpickle.loads(forest_pickle), args.repeat)
        old_files = old.get(model_e.key)[0]
        t["fqi_decode_new"] = _best(lambda: safe_formats.decode(model_files, "artefacts"), args.repeat)
        t["fqi_decode_old"] = _best(lambda: cloudpickle.loads(old_files["artefacts.pkl"]), args.repeat)
        point_files = store.get(point_e.key)[0]
        point_pickle = cloudpickle.dumps(decode_state(point_files))
        t["point_json_npz"] = _best(lambda: decode_state(point_files), args.repeat)
        t["point_cloudpickle"] = _best(lambda: cloudpickle.loads(point_pickle), args.repeat)
        for label, e in (("dataset_entry", data_e), ("fqi_entry", model_e)):
            t[f"{label}_new"] = _best(lambda e=e: load_output(store, e.key), args.repeat)
            t[f"{label}_old"] = _best(lambda e=e: load_output(old, e.key), args.repeat)
        rest = output.replace(train_data=None)  # what a write serialises (in the stage's process, before the put)
        t["fqi_write_new"] = _best(lambda: safe_formats.encode(rest, "artefacts"), max(1, args.repeat // 2))
        t["fqi_write_old"] = _best(lambda: cloudpickle.dumps(rest), max(1, args.repeat // 2))
        figures.update({k: round(v, 4) for k, v in t.items()})
        figures["fqi_entry_mib_new"] = round(model_e.size / 2**20, 1)
        figures["fqi_entry_mib_old"] = round(next(x for x in old.entries() if x.key == model_e.key).size / 2**20, 1)
        figures["n_forests"], figures["n_trees"] = len(forests), sum(len(f.estimators_) for f in forests)
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
        else:
            shutil.rmtree(os.path.join(os.path.dirname(cache), ".old_layout"), ignore_errors=True)
    print(f"\n== load times, best of {args.repeat} (seconds; new format vs cloudpickle)")
    for what, new, old_ in (("dataset (50,000 samples)", "dataset_parquet", "dataset_cloudpickle"),
                            (f"FQI forests ({figures['n_forests']} x {figures['n_trees'] // figures['n_forests']} "
                             "trees)", "forests_skops", "forests_cloudpickle"),
                            ("largest budget point", "point_json_npz", "point_cloudpickle"),
                            ("FQI output decoded (files in memory)", "fqi_decode_new", "fqi_decode_old"),
                            ("dataset entry, as a hit loads it", "dataset_entry_new", "dataset_entry_old"),
                            ("FQI entry, as a hit loads it", "fqi_entry_new", "fqi_entry_old"),
                            ("FQI output serialised (a write)", "fqi_write_new", "fqi_write_old")):
        print(f"{what:40} {figures[new]:8.4f}  vs {figures[old_]:8.4f}  ({figures[new] / max(figures[old_], 1e-6):.2f}x)")
    print(f"FQI entry stored: {figures['fqi_entry_mib_new']} MiB (skops) vs {figures['fqi_entry_mib_old']} MiB "
          "(cloudpickle), both zstd-compressed by the store")
    print(json.dumps(figures))
    return figures


if __name__ == "__main__":
    main()
