"""The summary table of bench_workloads.py: each figure beside its performance target and whether it is met."""

__all__ = ["report", "TARGETS"]

# (name, comparison, bound); "le": ratio <= bound, "ge": ratio >= bound, None: recorded only
TARGETS = {
    "w1_cold": ("le", 1.05), "w1_warm": ("le", 0.05), "w1_swap": ("le", 1.1),
    "w3_serial": ("le", 1.05), "w2_scaling": ("ge", 1.7), "w3_scaling": ("ge", 1.8),
}


def _met(key, ratio):
    if key not in TARGETS:
        return "", ""
    op, bound = TARGETS[key]
    text = f"{'<=' if op == 'le' else '>='} {bound:g} x"
    ok = ratio <= bound if op == "le" else ratio >= bound
    return text, "yes" if ok else "**no**"


def _row(rows, key, label, figure, ratio, against):
    target, met = _met(key, ratio)
    rows.append(f"| {label} | {figure} | {against} | {ratio:.3f} x | {target} | {met} |")


def _tuner_rows(rows, name, res, key_serial, key_scaling):
    counts = [w for w in res["runs"]]
    if 0 in counts:
        _row(rows, key_serial, f"{name} serial (1 worker) vs plain, {res['n_trials']} trials",
             f"{res[0]:.2f} s", res[0] / res["plain"], f"plain {res['plain']:.2f} s")
    for w in counts:
        if not w:
            continue
        start = f" (+ {res[f'start_{w}']:.1f} s cluster start)"
        rows.append(f"| {name} Dask {w} worker(s) | {res[w]:.2f} s{start} | {res[f'tpm_{w}']:.1f} trials/min | "
                    f"{res[w] / res['plain']:.3f} x plain | | |")
    if 0 in counts and 2 in counts:
        _row(rows, key_scaling, f"{name} trials/min, serial -> 2 workers", f"{res['tpm_0']:.1f} -> {res['tpm_2']:.1f}",
             res["tpm_2"] / res["tpm_0"], "serial")
    if 1 in counts and 2 in counts:
        _row(rows, None, f"{name} trials/min, Dask 1 -> 2 workers", f"{res['tpm_1']:.1f} -> {res['tpm_2']:.1f}",
             res["tpm_2"] / res["tpm_1"], "Dask 1 worker")


def report(results, quick=False, repeats=3):
    """A markdown table of the figures in ``results`` (what bench_workloads.main collected)."""
    sizes = "--quick sizes, not the full workloads" if quick else "full sizes"
    rows = [f"Workloads vs plain MushroomRL ({sizes}; medians of {repeats})", "",
            "| measure | arlo_dag | baseline | ratio | target | met |", "| --- | --- | --- | --- | --- | --- |"]
    if "W1" in results:
        r = results["W1"]
        _row(rows, "w1_cold", "W1 first learn() (cold, fresh store)", f"{r['cold']:.3f} s", r["cold"] / r["plain"],
             f"plain {r['plain']:.3f} s")
        _row(rows, None, "W1 cold, first learn() in the process", f"{r['first_cold']:.3f} s",
             r["first_cold"] / r["plain"], f"plain {r['plain']:.3f} s")
        _row(rows, "w1_warm", "W1 unchanged second learn()", f"{r['warm'] * 1000:.1f} ms", r["warm"] / r["cold"],
             f"cold {r['cold']:.3f} s")
        _row(rows, "w1_swap", "W1 swap FQI n_estimators", f"{r['swap']:.3f} s", r["swap"] / r["plain_swap"],
             f"swapped stage alone (plain) {r['plain_swap']:.3f} s")
    if "W2" in results:
        _tuner_rows(rows, "W2", results["W2"], None, "w2_scaling")
    if "W3" in results:
        _tuner_rows(rows, "W3", results["W3"], "w3_serial", "w3_scaling")
    if "W4" in results:
        r = results["W4"]
        rows.append(f"| W4 batch vs loop speed-up (ARLO: 25 x) | {r['loop'] / r['batch']:.1f} x | plain "
                    f"{r['plain_loop'] / r['plain_batch']:.1f} x | | parity | |")
        _row(rows, None, "W4 batch DiscountedReward vs plain lock-step", f"{r['batch']:.3f} s",
             r["batch"] / r["plain_batch"], f"plain {r['plain_batch']:.3f} s")
        _row(rows, None, "W4 loop DiscountedReward vs plain loop", f"{r['loop']:.3f} s", r["loop"] / r["plain_loop"],
             f"plain {r['plain_loop']:.3f} s")
    return "\n".join(rows)
