"""Statistics of a campaign: quantiles, failure-rate bounds, paired comparisons, sensitivities.

* :func:`quantiles`: P50/P95/P99/max over the finite values (linear interpolation between order
  statistics, numpy's default), with the count of non-finite values beside them.
* :func:`clopper_pearson`: the exact binomial two-sided interval of a rate (k failures in n
  runs): the Beta quantiles B(α/2; k, n−k+1) and B(1−α/2; k+1, n−k).
* :func:`paired`: two laws on the same draws: d_i = a_i − b_i; the mean of d with its
  Student-t interval, the median of d, the Wilcoxon signed-rank p-value, and the fraction of
  draws each law wins (lower value by more than ``tie_rel`` of the smaller magnitude; else a
  tie).
* :func:`spearman`: the rank correlation of each drawn parameter with a metric (which
  parameter drives the worst cases).
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np

CONFIDENCE = 0.95


def quantiles(values: np.ndarray, ps: Sequence[float] = (50.0, 95.0, 99.0)) -> dict[str, float]:
    v = np.asarray(values, dtype=float)
    finite = v[np.isfinite(v)]
    out = {f'p{p:g}': float(np.percentile(finite, p)) if finite.size else math.nan for p in ps}
    out['max'] = float(finite.max()) if finite.size else math.nan
    out['non_finite'] = int(v.size - finite.size)
    return out


def clopper_pearson(k: int, n: int, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """Exact two-sided interval of a binomial rate (k of n)."""
    from scipy.stats import beta
    if n <= 0:
        return (math.nan, math.nan)
    a = 1.0 - confidence
    lo = 0.0 if k == 0 else float(beta.ppf(a / 2, k, n - k + 1))
    hi = 1.0 if k == n else float(beta.ppf(1 - a / 2, k + 1, n - k))
    return (lo, hi)


@dataclasses.dataclass(frozen=True)
class Paired:
    n: int                      # draws where both values are finite
    mean_diff: float            # mean of a − b
    ci: tuple[float, float]     # CONFIDENCE interval of the mean difference (Student t)
    median_diff: float
    wilcoxon_p: float           # two-sided signed-rank p-value (NaN: all differences zero)
    a_wins: float               # fraction of draws where a is lower (beyond the tie band)
    b_wins: float
    ties: float


def paired(a: np.ndarray, b: np.ndarray, tie_rel: float,
           confidence: float = CONFIDENCE) -> Paired:
    from scipy import stats
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    ok = np.isfinite(a) & np.isfinite(b)
    a, b = a[ok], b[ok]
    n = int(a.size)
    if n == 0:
        return Paired(0, math.nan, (math.nan, math.nan), math.nan, math.nan, math.nan,
                      math.nan, math.nan)
    d = a - b
    mean = float(d.mean())
    if n > 1:
        half = float(stats.t.ppf(0.5 + confidence / 2, n - 1) * d.std(ddof=1) / math.sqrt(n))
    else:
        half = math.inf
    band = tie_rel * np.minimum(np.abs(a), np.abs(b))
    a_wins = float(np.mean(d < -band))
    b_wins = float(np.mean(d > band))
    try:
        p = float(stats.wilcoxon(d).pvalue) if np.any(d != 0) else math.nan
    except ValueError:
        p = math.nan
    return Paired(n, mean, (mean - half, mean + half), float(np.median(d)), p, a_wins, b_wins,
                  1.0 - a_wins - b_wins)


def spearman(x: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """(rho, p-value) over the pairs where both are finite; NaN when x or y is constant."""
    from scipy import stats
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    ok = np.isfinite(x) & np.isfinite(y)
    if ok.sum() < 3 or np.ptp(x[ok]) == 0 or np.ptp(y[ok]) == 0:
        return (math.nan, math.nan)
    r = stats.spearmanr(x[ok], y[ok])
    return (float(r.statistic), float(r.pvalue))
