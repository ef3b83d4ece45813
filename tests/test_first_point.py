"""benchmarks.first_point: the first scoring episode per trial, and the rates it is tested with."""

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from benchmarks.first_point import (
    effective_steps,
    events_and_exposure,
    first_points,
    main,
    rate_interval,
    rates_differ,
    summarise,
    window_against_step,
)

GAME = "ALE/Freeway-v5"


def _report(returns: dict[str, list[float]]) -> tuple[pd.DataFrame, pd.DataFrame]:
    """curves and trials tables of a report whose trial ``key`` played episodes with these returns."""
    curves = pd.DataFrame(
        [{"key": k, "episode": i, "return": r, "length": 1639} for k, rs in returns.items() for i, r in enumerate(rs)]
    )
    trials = pd.DataFrame(
        [
            {"key": k, "env_id": GAME, "hashing": "standard" if n % 2 else "tug_of_war", "m": 1000, "alpha": 0.5}
            for n, k in enumerate(returns)
        ]
    )
    return curves, trials


def test_first_points_and_the_episodes_at_risk():
    curves, trials = _report({"a": [0, 0, 1, 3], "b": [0, 0, 0, 0], "c": [2, 0, 0, 4]})
    trials = pd.concat([trials, trials.assign(key="x", env_id="ALE/Pong-v5")])  # another game: left out
    table = first_points(curves, trials, GAME).set_index("key")
    assert table.loc["a", "first_point"] == 2 and table.loc["a", "return_after"] == 3
    assert np.isnan(table.loc["b", "first_point"]) and np.isnan(table.loc["b", "return_after"])
    assert table.loc["c", "first_point"] == 0 and table.loc["c", "return_after"] == pytest.approx(4 / 3)
    # at risk: a's episodes 0-2, all 4 of b's, c's episode 0
    assert events_and_exposure(table) == (2, 3 + 4 + 1)
    # episodes 2 and 3 only: a (its first point at 2) and b are at risk there, c is not
    assert events_and_exposure(table, 2, None) == (1, 1 + 2)
    assert events_and_exposure(table, 0, 2) == (1, 2 + 2 + 1)
    # the window after the first point: a has 1 episode after it, c has 3
    one = first_points(curves, trials, GAME, window=1).set_index("key")["return_window"]
    two = first_points(curves, trials, GAME, window=2).set_index("key")["return_window"]
    assert one["a"] == 3 and np.isnan(two["a"]) and one["c"] == 0 and two["c"] == 0 and np.isnan(one["b"])


def test_rates_are_tested_exactly():
    # Garwood: no event in E gives an upper bound of -ln(0.025) / E
    assert rate_interval(0, 1000) == (0.0, pytest.approx(-np.log(0.025) / 1000))
    lo, hi = rate_interval(46, 11551)
    assert lo < 46 / 11551 < hi
    assert stats.poisson.sf(45, lo * 11551) == pytest.approx(0.025) and stats.poisson.cdf(46, hi * 11551) == (
        pytest.approx(0.025)
    )
    # equal rates on equal exposure: symmetric counts give p = 1; far apart ones a small p
    assert rates_differ(5, 100, 5, 100) == pytest.approx(1.0)
    assert rates_differ(46, 11551, 20, 600) < 1e-6
    assert rates_differ(0, 10, 0, 10) == 1.0


def test_a_constant_rate_predicts_the_share_that_never_scored():
    """Trials drawn from a known per-episode rate: the summary recovers it, and random play at the same
    rate is not told apart, while random play at 8 times the rate is."""
    rng = np.random.default_rng(11)
    p, episodes = 0.01, 120
    first = rng.geometric(p, 400) - 1
    returns = {f"t{i}": [float(e == f) for e in range(episodes)] for i, f in enumerate(first)}
    table = first_points(*_report(returns), GAME)
    same = summarise(table, (rng.random(3000) < p).astype(float))
    lo, hi = same["agents_rate_interval"]
    assert lo < p < hi
    # the never-scored share: binomial sd of 400 trials at (1 - p)^120 = 0.30 is 0.023; 4 sd
    assert abs(same["observed_never_scored_share"] - same["predicted_never_scored_share"]) < 4 * 0.023
    assert same["p_agents_vs_random"] > 1e-3 and same["p_first_vs_second_half"] > 1e-3
    more = summarise(table, (rng.random(3000) < 8 * p).astype(float))
    assert more["p_agents_vs_random"] < 1e-6


def test_bad_arguments_name_the_flag(tmp_path, capsys):
    assert main([str(tmp_path), "--game", GAME]) == 2
    assert "report: no file" in capsys.readouterr().err
    curves, trials = _report({"a": [0, 1]})
    curves.to_csv(tmp_path / "curves.csv.gz", index=False)
    trials.to_csv(tmp_path / "trials.csv", index=False)
    assert main([str(tmp_path), "--game", "ALE/Pong-v5"]) == 2
    assert "--game: ALE/Pong-v5 is not in" in capsys.readouterr().err
    assert main([str(tmp_path), "--game", GAME, "--random-episodes", "0"]) == 2
    assert "--random-episodes: must be 1 or more" in capsys.readouterr().err
    assert main([str(tmp_path), "--game", GAME, "--window", "0"]) == 2
    assert "--window: must be 1 or more" in capsys.readouterr().err


def test_the_window_is_read_against_the_effective_step():
    """Returns built to fall with log(alpha ||phi~||^2 / k) and not to depend on the method: the fit finds
    the slope within its standard errors and no method effect; the effective step uses the game's norm."""
    norms = pd.DataFrame([{"game": "Freeway", "standard_1000_mean": 20.0, "tug_of_war_1000_mean": 1.0}])
    rng = np.random.default_rng(5)
    rows = []
    for method in ("standard", "tug_of_war"):
        for alpha in (0.001, 0.01, 0.05, 0.2, 0.5):
            for _ in range(6):
                rows.append({"hashing": method, "m": 1000, "alpha": alpha})
    table = pd.DataFrame(rows)
    table["effective_step"] = effective_steps(table, norms, "Freeway")
    assert table["effective_step"].iloc[0] == pytest.approx(0.02) and table["effective_step"].iloc[-1] == 0.5
    assert np.isnan(effective_steps(table, norms, "Pong")).all()
    table["return_window"] = 5.0 - 3.0 * np.log(table["effective_step"]) + rng.normal(0, 1.0, len(table))
    fit = window_against_step(table)
    slope, se, _ = fit["per_log_step"]
    assert abs(slope + 3.0) < 4 * se and fit["spearman_cases"] < -0.9
    assert fit["tug_of_war_given_step"][2] > 1e-3
    shifted = table.assign(return_window=table["return_window"] + 4.0 * (table["hashing"] == "tug_of_war"))
    effect, se, p = window_against_step(shifted)["tug_of_war_given_step"]
    assert abs(effect - 4.0) < 4 * se and p < 1e-3
