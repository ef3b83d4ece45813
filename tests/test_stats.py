"""``sweep.stats``: the Student-t and bootstrap intervals and Welch's test, against scipy and by simulation."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest
from scipy import stats

from sweep.stats import bootstrap_ci, mean_ci, welch

CAP = 5000.0
# Two trials stuck at the episode cap and one that learned: the bimodal outcome of a small table.
BIMODAL = [CAP, CAP, 150.0]


def test_the_bimodal_sample_is_one_where_the_t_interval_leaves_the_possible_range():
    """The premise of the bootstrap: on this sample the normal-theory interval is impossible."""
    mean, half, n = mean_ci(BIMODAL)
    assert n == 3 and mean + half > CAP and mean - half < 0.0


def test_the_bootstrap_interval_stays_within_the_possible_range_on_bimodal_samples():
    rng = np.random.default_rng(1)
    for _ in range(200):
        n = int(rng.integers(2, 12))
        x = np.where(rng.random(n) < 0.5, CAP, rng.uniform(100.0, 400.0, n))
        mean, low, high, k = bootstrap_ci(x, bounds=(0.0, CAP))
        assert k == n
        assert 0.0 <= low <= mean <= high <= CAP
        # Means of resampled trials never leave the sample's own range, clipped or not.
        assert x.min() <= low and high <= x.max()


def test_returns_are_clipped_to_zero_from_above():
    # A guard for bounds tighter than the sample (a planted or corrupt value above the possible maximum).
    _, low, high, _ = bootstrap_ci([-5.0, 3.0, 4.0], bounds=(-CAP, 0.0))
    assert high == 0.0 and low <= 0.0


def test_the_bootstrap_interval_covers_the_true_mean_at_about_its_level():
    """Coverage over 400 normal samples of 30 trials.

    The percentile bootstrap of the mean behaves like a z-interval with the ddof=0 standard deviation,
    about 0.94 at n = 30; the binomial standard error of 400 replicates is sqrt(0.95 * 0.05 / 400) =
    0.011, so [0.90, 0.985] is that expectation +- about 4 standard errors.
    """
    rng = np.random.default_rng(2)
    hits = 0
    for i in range(400):
        x = rng.normal(10.0, 3.0, 30)
        _, low, high, _ = bootstrap_ci(x, resamples=2000, seed=i)
        hits += low <= 10.0 <= high
    assert 0.90 <= hits / 400 <= 0.985


def test_the_bootstrap_interval_is_fixed_by_its_seed_and_contains_the_sample_mean():
    x = np.random.default_rng(3).exponential(200.0, 25)
    a, b = bootstrap_ci(x), bootstrap_ci(x)
    assert a == b
    mean, low, high, n = a
    assert low < mean < high and mean == pytest.approx(x.mean(), rel=1e-12)
    # Another seed moves the ends by Monte-Carlo error only: the 2.5% quantile of 10,000 resampled
    # means has a standard error of about sd/sqrt(n) * 0.06, so 0.5 sd/sqrt(n) is far outside it.
    _, low2, high2, _ = bootstrap_ci(x, seed=99)
    se = x.std(ddof=1) / math.sqrt(x.size)
    assert (low2, high2) != (low, high)
    assert abs(low2 - low) < 0.5 * se and abs(high2 - high) < 0.5 * se
    # Its width is close to the t-interval's on a sample this regular (within 25%).
    _, half, _ = mean_ci(x)
    assert (high - low) == pytest.approx(2 * half, rel=0.25)


def test_bootstrap_edge_cases():
    assert all(math.isnan(v) for v in bootstrap_ci([])[:3]) and bootstrap_ci([])[3] == 0
    mean, low, high, n = bootstrap_ci([7.0, float("nan")])
    assert (mean, n) == (7.0, 1) and math.isnan(low) and math.isnan(high)
    assert bootstrap_ci([4.0, 4.0, 4.0]) == (4.0, 4.0, 4.0, 3)


def test_mean_ci_edge_cases():
    assert math.isnan(mean_ci([])[0])
    m, h, n = mean_ci([2.0])
    assert (m, n) == (2.0, 1) and math.isnan(h)
    m, h, n = mean_ci([1.0, 3.0, float("nan")])
    assert (m, n) == (2.0, 2)
    assert h == pytest.approx(stats.t.ppf(0.975, 1) * math.sqrt(2) / math.sqrt(2))


@pytest.mark.filterwarnings("ignore:Precision loss occurred:RuntimeWarning")  # scipy, on a constant side
def test_welch_edge_cases():
    assert all(math.isnan(v) for v in welch([1.0], [1.0, 2.0, 3.0]))  # fewer than 2: not testable
    assert welch([5.0, 5.0], [5.0, 5.0, 5.0]) == (0.0, 1.0)  # identical constants
    assert welch([6.0, 6.0], [5.0, 5.0]) == (math.inf, 0.0)  # different constants: an exact difference
    assert welch([5.0, 5.0], [6.0, 6.0])[0] == -math.inf
    x, y = [1.0, 2.0, 4.0], [3.0, 3.0, 3.0]  # zero variance on one side only: scipy's test
    assert welch(x, y)[1] == pytest.approx(stats.ttest_ind(x, y, equal_var=False).pvalue)
    assert welch([1.0, 2.0, float("nan")], [2.0, 3.0])[1] == pytest.approx(
        stats.ttest_ind([1.0, 2.0], [2.0, 3.0], equal_var=False).pvalue
    )


def test_the_statistics_do_not_load_the_report():
    """The driver's summary calls ``mean_ci``: that must not load the report or pandas (scipy is
    loaded on the first call, for the t quantile)."""
    code = (
        "import sys, sweep.stats; sweep.stats.mean_ci([1.0, 2.0]); sweep.stats.bootstrap_ci([1.0, 2.0]); "
        "print([m for m in ('sweep.report', 'pandas') if m in sys.modules])"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
