"""The statistics of campaign reports: intervals for rates and means, tests for changes.

Rates get Wilson score intervals (good at small n and near 0 or 100 %, where the normal
approximation is not); means get Student-t intervals; a change of a rate between two
campaigns is judged by Fisher's exact test, a change of a figure's distribution by the
Mann-Whitney U test (no normality assumed: plan times are skewed).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

__all__ = ["fisher_p", "mann_whitney_p", "mean_ci", "wilson_pct"]


def wilson_pct(k: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """Wilson score interval of ``k`` successes in ``n`` trials (95 % for the default
    ``z``) [%]; (0, 100) when ``n`` is 0.

    .. math:: \\frac{\\hat p + z^2/2n \\pm z\\sqrt{\\hat p(1-\\hat p)/n + z^2/4n^2}}{1 + z^2/n}
    """
    if n <= 0:
        return 0.0, 100.0
    p = k / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return 100.0 * max(0.0, centre - half), 100.0 * min(1.0, centre + half)


def mean_ci(values: Sequence[float], level: float = 0.95) -> tuple[float, float, float]:
    """(mean, lo, hi): the mean and its Student-t interval at ``level``; the bounds are
    NaN with fewer than two values, the mean NaN with none."""
    n = len(values)
    if n == 0:
        return math.nan, math.nan, math.nan
    mean = math.fsum(values) / n
    if n < 2:
        return mean, math.nan, math.nan
    from scipy import stats

    sd = math.sqrt(math.fsum((v - mean) ** 2 for v in values) / (n - 1))
    half = float(stats.t.ppf(0.5 + level / 2, n - 1)) * sd / math.sqrt(n)
    return mean, mean - half, mean + half


def fisher_p(k_a: int, n_a: int, k_b: int, n_b: int) -> float:
    """Two-sided p-value of Fisher's exact test that ``k_a/n_a`` and ``k_b/n_b`` come
    from the same rate (1 when either side has no trials)."""
    if n_a <= 0 or n_b <= 0:
        return 1.0
    from scipy import stats

    res = stats.fisher_exact([[k_a, n_a - k_a], [k_b, n_b - k_b]])
    return float(res.pvalue)


def mann_whitney_p(a: Sequence[float], b: Sequence[float]) -> float:
    """Two-sided p-value of the Mann-Whitney U test that ``a`` and ``b`` come from the
    same distribution (1 when either is empty or every value is equal)."""
    if not a or not b:
        return 1.0
    if len(set(a) | set(b)) == 1:
        return 1.0
    from scipy import stats

    return float(stats.mannwhitneyu(a, b, alternative="two-sided").pvalue)
