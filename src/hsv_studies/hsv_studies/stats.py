"""Statistics of a campaign: quantiles, failure-rate bounds, paired comparisons, sensitivities.

* :func:`quantiles`: P50/P95/P99/max over the finite values (linear interpolation between order
  statistics, numpy's default), with the count of non-finite values beside them.
* :func:`clopper_pearson`: the exact binomial two-sided interval of a rate (k failures in n
  runs): the Beta quantiles B(α/2; k, n−k+1) and B(1−α/2; k+1, n−k).
* :func:`paired`: two laws on the same draws: d_i = a_i − b_i; the mean of d with its
  Student-t interval, the median of d, the two-sided Wilcoxon signed-rank p-value
  (:func:`wilcoxon_p`: zero differences dropped; the exact null distribution where it applies,
  else the normal approximation, as ``scipy.stats.wilcoxon``'s default ``method='auto'``), and
  the fraction of draws each law wins (lower value by more than ``tie_rel`` of the smaller
  magnitude; else a tie).
* :func:`spearman`: the rank correlation of each drawn parameter with a metric (which
  parameter drives the worst cases), with its t-distribution p-value.

Only ``scipy.special`` is used (Beta and Student-t quantiles, the normal tail): importing
``scipy.stats`` would cost a campaign 0.8 s.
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
    from scipy.special import betaincinv
    if n <= 0:
        return (math.nan, math.nan)
    a = 1.0 - confidence
    lo = 0.0 if k == 0 else float(betaincinv(k, n - k + 1, a / 2))
    hi = 1.0 if k == n else float(betaincinv(k + 1, n - k, 1 - a / 2))
    return (lo, hi)


def ranks(x: np.ndarray) -> np.ndarray:
    """Ranks 1..n, ties given their average rank."""
    order = np.argsort(x, kind='mergesort')
    xs = x[order]
    first = np.r_[True, xs[1:] != xs[:-1]]
    group = np.cumsum(first) - 1
    starts = np.flatnonzero(first)
    counts = np.diff(np.r_[starts, len(x)])
    avg = starts + (counts + 1) / 2.0
    out = np.empty(len(x))
    out[order] = avg[group]
    return out


# Which null distribution wilcoxon_p uses, the rule of scipy.stats.wilcoxon(method='auto')
# (scipy 1.17, the pinned version), n counting the zero differences too:
WILCOXON_EXACT_MAX_N = 50         # no ties and no zeros: the exact distribution up to 50 pairs
WILCOXON_ENUMERATED_MAX_N = 13    # ties or zeros: all 2^n sign flips enumerated up to 13 pairs


def wilcoxon_method(d: np.ndarray) -> str:
    """'exact', 'exact-conditional' (the signed ranks' own distribution, ties and zeros as they
    are) or 'normal' (the approximation with the tie correction): what :func:`wilcoxon_p` uses
    for the differences ``d``."""
    n = len(d)
    nonzero = np.abs(d[d != 0])
    ties_or_zeros = len(nonzero) < n or len(np.unique(nonzero)) < len(nonzero)
    if n <= WILCOXON_EXACT_MAX_N and not ties_or_zeros:
        return 'exact'
    if n <= WILCOXON_ENUMERATED_MAX_N:
        return 'exact-conditional'
    return 'normal'


def wilcoxon_p(d: np.ndarray) -> float:
    """Two-sided signed-rank p-value of the differences ``d`` (zeros dropped, NaN if all are
    zero), 2 min(P(W ≤ w), P(W ≥ w)) of the sum of positive ranks W, by :func:`wilcoxon_method`:
    the exact or the exact conditional null distribution (:func:`signed_rank_counts`), else the
    normal approximation with the tie correction, no continuity correction."""
    from scipy.special import ndtr
    method = wilcoxon_method(d)
    d = d[d != 0]
    n = len(d)
    if n == 0:
        return math.nan
    r = ranks(np.abs(d))
    w = float(np.sum(r[d > 0]))
    if method != 'normal':
        counts = signed_rank_counts((2.0 * r).astype(np.int64))     # ranks are k/2: 2r is whole
        w2 = int(round(2.0 * w))
        tail = min(int(counts[:w2 + 1].sum()), int(counts[w2:].sum()))
        return min(1.0, 2.0 * tail / 2.0 ** n)
    mean = n * (n + 1) / 4.0
    _, counts = np.unique(np.abs(d), return_counts=True)
    var = n * (n + 1) * (2 * n + 1) / 24.0 - float(np.sum(counts ** 3 - counts)) / 48.0
    if var <= 0:
        return math.nan
    z = (w - mean) / math.sqrt(var)
    return float(2.0 * ndtr(-abs(z)))


def signed_rank_counts(weights: np.ndarray) -> np.ndarray:
    """counts[s] = how many of the 2^n sign assignments of the integer ``weights`` have positive
    weights summing to s: the null distribution of a signed-rank sum, exact in int64 for
    n <= 62 (a subset-sum recursion, n steps over at most Σ weights + 1 sums)."""
    counts = np.zeros(int(np.sum(weights)) + 1, dtype=np.int64)
    counts[0] = 1
    for w in weights.tolist():                  # every weight >= 1 (ranks start at 1)
        counts[w:] = counts[w:] + counts[:-w]
    return counts


@dataclasses.dataclass(frozen=True)
class Paired:
    n: int                      # draws where both values are finite
    mean_diff: float            # mean of a − b
    ci: tuple[float, float]     # CONFIDENCE interval of the mean difference (Student t)
    median_diff: float
    wilcoxon_p: float           # two-sided signed-rank p-value (wilcoxon_p; NaN: all d zero)
    a_wins: float               # fraction of draws where a is lower (beyond the tie band)
    b_wins: float
    ties: float


def paired(a: np.ndarray, b: np.ndarray, tie_rel: float,
           confidence: float = CONFIDENCE) -> Paired:
    from scipy.special import stdtrit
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
        half = float(stdtrit(n - 1, 0.5 + confidence / 2) * d.std(ddof=1) / math.sqrt(n))
    else:
        half = math.inf
    band = tie_rel * np.minimum(np.abs(a), np.abs(b))
    a_wins = float(np.mean(d < -band))
    b_wins = float(np.mean(d > band))
    p = wilcoxon_p(d)
    return Paired(n, mean, (mean - half, mean + half), float(np.median(d)), p, a_wins, b_wins,
                  1.0 - a_wins - b_wins)


def spearman(x: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """(rho, p-value) over the pairs where both are finite; NaN when x or y is constant."""
    from scipy.special import stdtr
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    ok = np.isfinite(x) & np.isfinite(y)
    n = int(ok.sum())
    if n < 3 or np.ptp(x[ok]) == 0 or np.ptp(y[ok]) == 0:
        return (math.nan, math.nan)
    rho = float(np.corrcoef(ranks(x[ok]), ranks(y[ok]))[0, 1])
    if abs(rho) >= 1.0:
        return (rho, 0.0)
    t = rho * math.sqrt((n - 2) / (1.0 - rho * rho))
    return (rho, float(2.0 * stdtr(n - 2, -abs(t))))
