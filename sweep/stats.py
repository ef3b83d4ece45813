"""The statistics shared by the driver's end-of-sweep table and ``sweep report``.

Only numpy is imported at module level: the driver prints ``mean_ci`` in its summary, and should not
pull in the report (pandas, matplotlib) for it.  scipy is imported inside the functions that need it.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence

import numpy as np

__all__ = ["mean_ci", "welch", "bootstrap_ci", "wilson_ci", "BOOTSTRAP_RESAMPLES", "BOOTSTRAP_SEED"]

BOOTSTRAP_RESAMPLES = 10_000
"""Resamples per bootstrap interval: the Monte-Carlo error of a 2.5% quantile is then about 0.2% of n."""

BOOTSTRAP_SEED = 0
"""The bootstrap's fixed seed, so that a report drawn twice from the same runs is the same figure."""

_CHUNK = 1_000_000  # resampled values held in memory at once (8 MB), whatever the number of trials


def _finite(values: Sequence[float] | np.ndarray) -> np.ndarray:
    """The finite values, sorted.  Sorted so that every statistic here is a function of the sample, not
    of its order: a store returns a sweep's runs in the order they finished, which parallel workers and
    resumed sittings change, and a bootstrap resamples by position (and float sums round by order)."""
    return np.sort(np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=np.float64))


def mean_ci(values: Sequence[float] | np.ndarray) -> tuple[float, float, int]:
    """(mean, half-width of the Student-t 95% confidence interval of the mean, count).

    Non-finite values are dropped.  The half-width is NaN below two values, the mean below one.
    The interval assumes a roughly normal mean; on a bimodal sample of a few trials it can leave the
    possible range, so the figures use ``bootstrap_ci`` instead.
    """
    from scipy import stats

    x = _finite(values)
    n = int(x.size)
    if n == 0:
        return float("nan"), float("nan"), 0
    mean = float(x.mean())
    if n < 2:
        return mean, float("nan"), 1
    half = float(stats.t.ppf(0.975, n - 1) * x.std(ddof=1) / math.sqrt(n))
    return mean, half, n


def bootstrap_ci(
    values: Sequence[float] | np.ndarray,
    level: float = 0.95,
    bounds: tuple[float, float] = (-math.inf, math.inf),
    resamples: int = BOOTSTRAP_RESAMPLES,
    seed: int = BOOTSTRAP_SEED,
) -> tuple[float, float, float, int]:
    """(mean, low, high, count): the percentile-bootstrap ``level`` interval of the mean.

    The percentile interval is made of means of resampled trials, so it lies within the sample's own
    range and therefore within whatever range the values can take; it is clipped to ``bounds`` (the
    possible range, e.g. ``(0, cap)`` for steps) only as a guard.  It needs no normality, which a
    bimodal outcome (some trials capped at 5,000 steps, the rest near 150) does not have.
    Non-finite values are dropped; below two values ``low`` and ``high`` are NaN (a single trial
    says nothing about spread), below one the mean is NaN too.  The same values and seed always give
    the same interval.
    """
    x = _finite(values)
    n = int(x.size)
    if n == 0:
        return math.nan, math.nan, math.nan, 0
    mean = float(x.mean())
    if n < 2:
        return mean, math.nan, math.nan, 1
    rng = np.random.default_rng(seed)
    means = np.empty(resamples)
    per = max(1, _CHUNK // n)
    for start in range(0, resamples, per):
        stop = min(resamples, start + per)
        means[start:stop] = x[rng.integers(0, n, size=(stop - start, n))].mean(axis=1)
    tail = (1.0 - level) / 2.0
    low, high = np.quantile(means, [tail, 1.0 - tail])
    # A mean of resampled values lies within the sample's range; summation rounding can put it an
    # ulp outside, which would show as an interval past the cap when every trial is at the cap.
    low, high = max(low, x.min()), min(high, x.max())
    lo, hi = bounds
    return mean, float(min(max(low, lo), hi)), float(min(max(high, lo), hi)), n


def welch(x: Sequence[float] | np.ndarray, y: Sequence[float] | np.ndarray) -> tuple[float, float]:
    """Two-sided Welch t-test of ``x`` against ``y``: ``(t, p)``, with its edge cases made explicit.

    The test is ``scipy.stats.ttest_ind(x, y, equal_var=False)`` on the finite values.  Where it has
    no answer, the rules are:

    * fewer than 2 values on either side: ``(nan, nan)``, *not testable* (callers count it as no
      significant difference);
    * zero variance on both sides: the difference is exact, so ``(0, 1)`` when the two constants are
      equal (no difference) and ``(+-inf, 0)`` when they differ (significant at any level, in the
      direction of the difference).  With zero variance on one side only, scipy's test is defined
      and is used as it is.
    """
    from scipy import stats

    a, b = _finite(x), _finite(y)
    if a.size < 2 or b.size < 2:
        return float("nan"), float("nan")
    if np.ptp(a) == 0 and np.ptp(b) == 0:
        if a[0] == b[0]:
            return 0.0, 1.0
        return (math.inf if a[0] > b[0] else -math.inf), 0.0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # scipy's precision warning on near-constant data
        res = stats.ttest_ind(a, b, equal_var=False)
    return float(res.statistic), float(res.pvalue)


def wilson_ci(k: int, n: int, level: float = 0.95) -> tuple[float, float]:
    """The Wilson score ``level`` interval of a proportion of ``k`` in ``n`` (NaNs for ``n = 0``).

    Unlike the normal approximation it stays within [0, 1], and it does not collapse to a point at
    0 of n or n of n: 0 of 35 diverged trials still allows a divergence rate of up to 10%.
    """
    from scipy import stats

    if n <= 0:
        return float("nan"), float("nan")
    ci = stats.binomtest(int(k), int(n)).proportion_ci(confidence_level=level, method="wilson")
    return float(ci.low), float(ci.high)
