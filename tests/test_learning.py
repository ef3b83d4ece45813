"""``sweep.report.learning``: the Atari learning curves and the test against random play, against an
independent computation on episode tables built here, and the random agent on real ALE ROMs."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from sweep.report.learning import LAST_EPISODES, episode_frames, learning_curves, learning_vs_random
from trials.baselines import random_agent_atari


def _curves(seed: int = 3) -> pd.DataFrame:
    """Two configurations of one game, 3 trials each, episodes of random lengths (agent steps)."""
    rng = np.random.default_rng(seed)
    rows = []
    for h, shift in (("standard", 0.0), ("tug_of_war", 50.0)):
        for trial in range(3):
            n = int(rng.integers(150, 250))
            for ep in range(n):
                rows.append(dict(key=f"{h}#{trial}", env_id="ALE/Seaquest-v5", game="Seaquest", hashing=h, m=1000,
                                 alpha=0.5, episode=ep, length=int(rng.integers(100, 900)),
                                 **{"return": float(rng.normal(shift + ep * 0.1, 20.0))}))  # fmt: skip
    return pd.DataFrame(rows)


def test_frames_are_agent_steps_times_the_frame_skip_from_the_trials_start():
    c = episode_frames(_curves())
    for _, g in c.groupby("key"):
        assert g["frames"].tolist() == (np.cumsum(g["length"].to_numpy()) * 5).tolist()


def test_each_point_is_the_mean_over_trials_of_their_mean_in_the_bin():
    c = episode_frames(_curves())
    bins, width = 10, 50_000.0
    table = learning_curves(c, max_frames=bins * width, bins=bins)
    for (h, frames), row in table.set_index(["hashing", "frames"]).iterrows():
        lo, hi = frames - width, frames
        per_trial = []
        for _, g in c[c["hashing"] == h].groupby("key"):
            f = g["frames"].to_numpy()
            # the last bin also holds what ran past max_frames
            inside = (f > lo) & ((f <= hi) | (frames == bins * width))
            if lo == 0:
                inside |= f == 0
            if inside.any():
                per_trial.append(g["return"].to_numpy()[inside].mean())
        assert row["trials"] == len(per_trial)
        assert row["score_mean"] == pytest.approx(np.mean(per_trial), rel=1e-12)
    assert set(table["frames"]) <= {width * (i + 1) for i in range(bins)}


def test_the_last_episodes_of_each_trial_are_tested_against_random_play_with_welch():
    c = _curves()
    rand = np.random.default_rng(9).normal(0.0, 20.0, size=30)
    table = learning_vs_random(c, {"ALE/Seaquest-v5": rand}).set_index("hashing")
    for h in ("standard", "tug_of_war"):
        last = np.concatenate(
            [
                g.sort_values("episode")["return"].to_numpy()[-LAST_EPISODES:]
                for _, g in c[c["hashing"] == h].groupby("key")
            ]
        )
        res = stats.ttest_ind(last, rand, equal_var=False)
        assert table.loc[h, "episodes"] == last.size == 3 * LAST_EPISODES
        assert table.loc[h, "p_value"] == pytest.approx(res.pvalue, rel=1e-9)
        assert table.loc[h, "score_mean"] == pytest.approx(last.mean(), rel=1e-12)
        first = np.concatenate(
            [
                g.sort_values("episode")["return"].to_numpy()[:LAST_EPISODES]
                for _, g in c[c["hashing"] == h].groupby("key")
            ]
        )
        vs_start = stats.ttest_ind(last, first, equal_var=False)
        assert table.loc[h, "p_value_vs_start"] == pytest.approx(vs_start.pvalue, rel=1e-9)
        assert table.loc[h, "start_mean"] == pytest.approx(first.mean(), rel=1e-12)
    # standard's last episodes sit near +20 (the drift), tug-of-war's near +70; random play near 0; each
    # config's drift of 0.1 a episode puts its last 100 episodes about +10 to +15 above its first 100
    assert table.loc["tug_of_war", "verdict"] == "better than random"
    assert (table["verdict_vs_start"] == "better than start").all()
    assert table.loc["tug_of_war", "random_episodes"] == 30
    missing = learning_vs_random(c, {})
    assert (missing["verdict"] == "not tested").all()


def test_random_play_is_the_protocols_and_repeats_from_its_seed():
    scores, lengths = random_agent_atari("ALE/Breakout-v5", 3, seed=4)
    again, again_lengths = random_agent_atari("ALE/Breakout-v5", 3, seed=4)
    assert np.array_equal(scores, again) and np.array_equal(lengths, again_lengths)
    assert (lengths > 0).all() and (lengths <= 18_000 // 5).all()  # the paper's 18,000-frame cap at frame skip 5
    assert (scores >= 0).all() and (scores <= 30).all()  # random Breakout: a few bricks at most


def test_a_configuration_whose_trials_all_diverged_before_an_episode_ended_is_listed_as_not_tested():
    """learning_vs_random has no episode of it to test; the row says so, with its diverged count, instead of
    the configuration vanishing from learning_vs_random.csv (Seaquest's standard m = 1,000, alpha = 0.5)."""
    cfg = {"game": "Seaquest", "env_id": "ALE/Seaquest-v5", "hashing": "standard", "m": 1000}
    curves = pd.DataFrame(
        {**cfg, "alpha": 0.01, "key": f"k{i}", "episode": e, "return": float(10 * i + e)}
        for i in range(2)
        for e in range(3)
    )
    outcomes = [(0.01, "completed"), (0.01, "diverged"), (0.5, "diverged"), (0.5, "diverged")]
    trials = pd.DataFrame({**cfg, "alpha": a, "key": f"k{i}", "outcome": o} for i, (a, o) in enumerate(outcomes))
    out = learning_vs_random(curves, {"ALE/Seaquest-v5": np.array([0.0, 1.0, 2.0])}, trials=trials)
    assert out["alpha"].tolist() == [0.01, 0.5]
    tested, untested = out.iloc[0], out.iloc[1]
    assert (tested["trials"], tested["episodes"], tested["diverged"]) == (2, 6, 1)
    assert tested["score_mean"] == pytest.approx(np.mean([0, 1, 2, 10, 11, 12]))
    assert (untested["trials"], untested["episodes"], untested["diverged"]) == (0, 0, 2)
    assert untested["verdict"] == untested["verdict_vs_start"] == "not tested"
