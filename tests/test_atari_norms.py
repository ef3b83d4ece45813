"""``benchmarks.atari_norms``: k and ||phi~||^2 / k on real ALE screens, against the hashing's expectations."""

from __future__ import annotations

import math

from benchmarks.atari_norms import SIZES, main, measure


def test_the_ratios_on_real_screens_are_what_each_hashing_predicts(capsys):
    """Tug-of-war: ||phi~||^2 / k = 1 in expectation; standard: 1 + (k - 1) / m.  Both have a relative
    standard deviation of about sqrt(2 / m) over hash functions and screens with k >> m, so 6 of them
    bound the difference whatever the seed (about 0.27 at m = 1,000)."""
    row = measure("Breakout", steps=41, every=20, seed=3)
    assert row["screens"] == 3 and 1000 < row["k_absolute"] < row["k"]
    k = row["k"]
    for m in SIZES:
        tol = 6 * math.sqrt(2 / m)
        assert abs(row[f"tug_of_war_{m}_mean"] - 1) < tol, (m, row)
        assert abs(row[f"standard_{m}_mean"] / (1 + (k - 1) / m) - 1) < tol, (m, row)
        assert row[f"standard_{m}_min"] >= 1.0  # standard hashing: every collision adds


def test_an_unknown_game_is_refused_before_any_play(capsys):
    assert main(["--games", "Freeway,NoSuchGame"]) == 2
    assert capsys.readouterr().err.startswith("atari_norms: --games: ")
    assert main(["--steps", "0"]) == 2
    assert "--steps: must be at least 1" in capsys.readouterr().err
