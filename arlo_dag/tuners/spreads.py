"""Honest spreads of scores over seeds: the interquartile mean (IQM) and its bootstrap confidence interval.

A mean over 3-5 seeds misleads (Agarwal et al., "Deep RL at the Edge of the Statistical Precipice",
NeurIPS 2021): the field reports the IQM (the mean of the middle 50 % of the runs, robust to an outlier
seed, more efficient than the median) with a percentile bootstrap confidence interval.  This is the
computation of that paper's ``rliable`` package for one task (the scores of one configuration over its
seeds, where its stratified bootstrap is a plain one), done with ``scipy.stats.bootstrap``: rliable itself
does not import beside pandas 3 (its ``arch`` dependency fails).  The resampling is seeded, so a tuning's
table and report are the same on a rerun.

:func:`iqm_with_ci` is what the trial table (``eval_iqm``, ``eval_ci_low``, ``eval_ci_high``), the held-out
re-evaluation in ``summary.json`` and the report show.
"""

import math
from collections.abc import Iterable
from typing import Any

import numpy as np

__all__ = ["iqm", "iqm_with_ci", "CONFIDENCE", "N_RESAMPLES"]

CONFIDENCE = 0.95
N_RESAMPLES = 2000
_SEED = 0


def iqm(values: Iterable[float]) -> float:
    """The interquartile mean of ``values``: the mean of the middle 50 % (``scipy.stats.trim_mean`` cutting a
    quarter at each end, as rliable's ``aggregate_iqm``); NaN for no value.

    Args:
        values (sequence of float): scores, one per seed; NaNs are left out.

    Returns:
        float: the IQM, NaN when no value is left.
    """
    from scipy.stats import trim_mean

    x = _finite(values)
    return float(trim_mean(x, 0.25)) if x.size else math.nan


def iqm_with_ci(values: Iterable[float], confidence: float = CONFIDENCE, n_resamples: int = N_RESAMPLES,
                seed: int = _SEED) -> dict[str, Any]:
    """The IQM of ``values`` and its percentile bootstrap confidence interval.

    Args:
        values (sequence of float): scores, one per seed (NaNs left out).
        confidence (float, 0.95): the interval's coverage, in (0, 1).
        n_resamples (int, 2000): bootstrap resamples.
        seed (int, 0): the resampling's seed (the interval is the same on every call).

    Returns:
        dict: ``iqm``, ``ci_low``, ``ci_high`` (a single value gives an interval of that value; none gives
        NaNs), ``n`` (the values used), ``confidence`` and ``method`` ('percentile bootstrap', or 'exact' when all values are equal).

    Raises:
        ValueError: ``confidence`` outside (0, 1) or ``n_resamples`` < 1.
    """
    if not 0 < confidence < 1:
        raise ValueError(f"iqm_with_ci: 'confidence' must be in (0, 1), got {confidence!r}.")
    if int(n_resamples) < 1:
        raise ValueError(f"iqm_with_ci: 'n_resamples' must be >= 1, got {n_resamples!r}.")
    x = _finite(values)
    out = {"iqm": iqm(x), "n": int(x.size), "confidence": confidence}
    if x.size == 0 or np.all(x == x[0]):  # nothing to resample: the interval is the value itself
        return {**out, "ci_low": out["iqm"], "ci_high": out["iqm"], "method": "exact"}
    low, high = _percentile_bootstrap(x, confidence, int(n_resamples), seed)
    return {**out, "ci_low": float(low), "ci_high": float(high), "method": "percentile bootstrap"}


def _finite(values: Iterable[float]) -> np.ndarray:
    x = np.asarray(list(values) if not isinstance(values, np.ndarray) else values, dtype=float).ravel()
    return x[~np.isnan(x)]


def _percentile_bootstrap(x: np.ndarray, confidence: float, n_resamples: int, seed: int) -> tuple[float, float]:
    """The percentile bootstrap interval of the IQM of ``x`` (``scipy.stats.bootstrap``)."""
    from scipy.stats import bootstrap, trim_mean

    res = bootstrap((x,), lambda s, axis=-1: trim_mean(s, 0.25, axis=axis), n_resamples=n_resamples,
                    confidence_level=confidence, method="percentile", random_state=np.random.default_rng(seed))
    return res.confidence_interval.low, res.confidence_interval.high
