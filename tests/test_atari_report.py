"""``sweep report`` on Atari runs (Sec. 4.2.2, Figure 3): normalised scores, score distributions and
Welch counts, against an independent computation on scores planted in a real SQLite MLflow store.

The runs are written the way a sweep writes them (``sweep.tracking.Tracking``: parent run, child
runs with their tags, params, metrics and artifacts), from a sweep file with ``features.kind: atari``.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from sweep.cli import main
from sweep.report.atari import game_name
from sweep.report.build import make_report
from sweep.report.random_play import RANDOM_PLAY_FILE, random_play
from sweep.spec import parse_spec
from sweep.tracking import TAG_ROLE, Tracking
from trials.baselines import random_agent_atari
from trials.config import TrialResult

SWEEP = """\
name: atari-report-test
seed: 7
env: {id: [ALE/Pong-v5, ALE/Breakout-v5, ALE/MontezumaRevenge-v5, ALE/Freeway-v5, ALE/SpaceInvaders-v5]}
features: {kind: atari}
cases:
  - {hashing: standard,   m: 1000, alpha: 0.01}
  - {hashing: standard,   m: 5000, alpha: 0.05}
  - {hashing: tug_of_war, m: 1000, alpha: 0.5}
  - {hashing: tug_of_war, m: 5000, alpha: 0.5}
lambda: 0.0
gamma: 0.999
epsilon: 0.05
episodes: 600
max_frames: 100000
trials: 4
"""

# Planted per-trial final scores, per (game, hashing, m): one value per trial index.
SCORES = {
    # Tug-of-war clearly better at both m.
    ("Pong", "standard", 1000): [-20.1, -19.5, -20.6, -19.8],
    ("Pong", "standard", 5000): [-18.0, -17.2, -18.5, -17.9],
    ("Pong", "tug_of_war", 1000): [-10.3, -9.1, -11.0, -10.2],
    ("Pong", "tug_of_war", 5000): [-8.2, -7.9, -9.4, -8.8],
    # Standard better at m = 1000, no significant difference at m = 5000.
    ("Breakout", "standard", 1000): [10.2, 9.8, 10.5, 9.9],
    ("Breakout", "standard", 5000): [8.0, 11.0, 6.0, 9.0],
    ("Breakout", "tug_of_war", 1000): [5.1, 4.8, 5.3, 4.6],
    ("Breakout", "tug_of_war", 5000): [7.0, 10.0, 9.5, 6.5],
    # Every configuration scores 0 in every trial: the all-equal rule, and equal constants for Welch.
    ("MontezumaRevenge", "standard", 1000): [0.0] * 4,
    ("MontezumaRevenge", "standard", 5000): [0.0] * 4,
    ("MontezumaRevenge", "tug_of_war", 1000): [0.0] * 4,
    ("MontezumaRevenge", "tug_of_war", 5000): [0.0] * 4,
    # Zero variance on both sides at m = 1000 (different constants), on one side at m = 5000.
    ("Freeway", "standard", 1000): [0.0] * 4,
    ("Freeway", "standard", 5000): [0.0] * 4,
    ("Freeway", "tug_of_war", 1000): [21.0] * 4,
    ("Freeway", "tug_of_war", 5000): [20.0, 21.0, 22.0, 21.0],
    # Standard at m = 5000 has one FINISHED trial (the others FAILED): not testable there.
    ("SpaceInvaders", "standard", 1000): [150.0, 162.0, 171.0, 149.0],
    ("SpaceInvaders", "standard", 5000): [180.0, None, None, None],
    ("SpaceInvaders", "tug_of_war", 1000): [240.0, 251.0, 228.0, 262.0],
    ("SpaceInvaders", "tug_of_war", 5000): [201.0, 170.0, 215.0, 188.0],
}
# This trial diverged: its final score (over the episodes before divergence) still counts.
DIVERGED = ("Pong", "standard", 5000, 3)


def _result(config, score: float, diverged: bool) -> TrialResult:
    """600 training episodes whose last 500 average exactly ``score`` (the first 100 are far off)."""
    n = 300 if diverged else config.episodes
    returns = np.concatenate([np.full(n - 500 if n > 500 else 0, -999.0), np.full(min(n, 500), score)])
    return TrialResult(
        config=config,
        outcome="diverged" if diverged else "completed",
        episode_returns=returns,
        episode_lengths=np.full(returns.size, 700, dtype=np.int64),
        eval_returns=np.zeros(0),
        eval_lengths=np.zeros(0, dtype=np.int64),
        steps=700 * returns.size,
        seconds=1.0,
        path="atari",
        n_features=569_856_000,
        diverged_episode=returns.size if diverged else None,
        extra={"frames": 3500 * returns.size, "probe_frames": 0},
    )


@pytest.fixture(scope="module")
def store(make_sweep_store):
    uri, tr, spec, exp, parent = make_sweep_store("atari-report-store", SWEEP)
    assert spec.feature_kind == "atari" and spec.trials[0].config.eval_episodes == 0
    for t in spec.trials:
        c = t.config
        cell = (game_name(c.env_id), c.hashing, c.m)
        score = SCORES[cell][t.index]
        run_id = tr.start_trial(exp, parent, spec.name, t, 1, spec.feature_kind)
        if score is None:
            tr.fail_trial(run_id, spec.name, t, RuntimeError("emulator lost"), 1, spec.feature_kind)
            continue
        result = _result(c, score, (*cell, t.index) == DIVERGED)
        # A thin per-episode history keeps the fixture fast; the report reads only final_score.
        tr.finish_trial(run_id, spec.name, t, result, 1, spec.feature_kind, every=300)
    tr.end_parent(parent, "FINISHED", {})
    return spec, uri, parent


@pytest.fixture(scope="module")
def report(store, tmp_path_factory):
    spec, uri, _ = store
    out = tmp_path_factory.mktemp("atari-report")
    return make_report(spec.name, uri, out, random_episodes=0, figures=False), out  # its tests read the tables


def _planted() -> dict[tuple[str, str, int], np.ndarray]:
    return {k: np.asarray([v for v in vs if v is not None], dtype=float) for k, vs in SCORES.items()}


def _expected_z() -> dict[tuple[str, str, int], float]:
    """z = (s - r_min) / (r_max - r_min) per game; 1 for every configuration of an all-equal game."""
    planted = _planted()
    means = {k: v.mean() for k, v in planted.items()}
    z = {}
    for game in {k[0] for k in means}:
        s = {k: v for k, v in means.items() if k[0] == game}
        lo, hi = min(s.values()), max(s.values())
        for k, v in s.items():
            z[k] = 1.0 if hi == lo else (v - lo) / (hi - lo)
    return z


def _expected_welch(level: float = 0.99) -> dict[int, dict[str, int]]:
    """The documented counting rules, applied with scipy directly to the planted scores."""
    planted = _planted()
    counts: dict[int, dict[str, int]] = {}
    for m in (1000, 5000):
        c = counts.setdefault(m, {"better": 0, "worse": 0, "no_difference": 0})
        for game in sorted({k[0] for k in planted}):
            tow, std = planted[(game, "tug_of_war", m)], planted[(game, "standard", m)]
            if tow.size < 2 or std.size < 2:
                c["no_difference"] += 1
                continue
            if tow.var() == 0 and std.var() == 0:
                significant = tow[0] != std[0]
            else:
                significant = stats.ttest_ind(tow, std, equal_var=False).pvalue < 1 - level
            c["no_difference" if not significant else ("better" if tow.mean() > std.mean() else "worse")] += 1
    return counts


def test_normalized_scores_match_an_independent_computation(report):
    rep, out = report
    table = pd.read_csv(out / "normalized_scores.csv")
    assert list(table.columns[:7]) == ["game", "hashing", "m", "score_mean", "score_std", "n", "z"]
    planted, z = _planted(), _expected_z()
    assert len(table) == len(planted) == 5 * 4
    for row in table.itertuples():
        key = (row.game, row.hashing, int(row.m))
        x = planted[key]
        assert row.n == x.size
        assert row.score_mean == pytest.approx(x.mean(), rel=1e-12, abs=1e-12)
        if x.size > 1:
            assert row.score_std == pytest.approx(x.std(ddof=1), rel=1e-9, abs=1e-12)
        else:
            assert math.isnan(row.score_std)
        assert row.z == pytest.approx(z[key], abs=1e-12)
    # The all-equal rule: every configuration of Montezuma's Revenge gets z = 1.
    assert (table[table["game"] == "MontezumaRevenge"]["z"] == 1.0).all()
    # The diverged trial is counted, with the score of the episodes before divergence.
    pong = table[(table["game"] == "Pong") & (table["hashing"] == "standard") & (table["m"] == 5000)]
    assert int(pong["diverged"].iloc[0]) == 1 and int(pong["n"].iloc[0]) == 4


def test_welch_counts_match_scipy_on_the_planted_scores(report):
    rep, out = report
    welch = pd.read_csv(out / "welch.csv")
    counts = ["better", "worse", "no_difference"]
    paper = ["paper_better", "paper_worse", "paper_no_difference", "paper_games"]
    assert list(welch.columns) == ["method", "baseline", "m", *counts, "games", *paper]
    assert (welch["games"] == welch[counts].sum(axis=1)).all() and (welch["games"] == 5).all()
    # The paper's counts (Sec. 4.2.2) beside them, at its m, for its pair.
    by_m = welch.set_index("m")
    assert by_m.loc[1000, paper].tolist() == [38, 5, 12, 55] and by_m.loc[5000, paper].tolist() == [41, 7, 7, 55]
    # No dependent_sign runs: only the paper's pair.
    assert set(zip(welch["method"], welch["baseline"], strict=True)) == {("tug_of_war", "standard")}
    expected = _expected_welch()
    got = {
        int(r.m): {"better": r.better, "worse": r.worse, "no_difference": r.no_difference} for r in welch.itertuples()
    }
    assert got == expected
    # The planted games exercise every outcome, so the counts can tell the rules apart.
    assert expected == {
        1000: {"better": 3, "worse": 1, "no_difference": 1},
        5000: {"better": 2, "worse": 0, "no_difference": 3},
    }
    games = pd.read_csv(out / "welch_games.csv").set_index(["m", "game"])
    assert not games.loc[(5000, "SpaceInvaders"), "testable"]
    assert games.loc[(5000, "SpaceInvaders"), "baseline_n"] == 1
    assert games.loc[(1000, "Freeway"), "p_value"] == 0.0
    assert games.loc[(1000, "MontezumaRevenge"), "p_value"] == 1.0
    tow, std = _planted()[("Pong", "tug_of_war", 1000)], _planted()[("Pong", "standard", 1000)]
    assert games.loc[(1000, "Pong"), "p_value"] == pytest.approx(stats.ttest_ind(tow, std, equal_var=False).pvalue)


def test_score_distribution_is_the_fraction_of_games_at_or_above_x(report):
    rep, out = report
    dist = pd.read_csv(out / "score_distribution.csv")
    z = _expected_z()
    games = len({k[0] for k in z})
    for (hashing, m), g in dist.groupby(["hashing", "m"]):
        zs = np.array([v for k, v in z.items() if k[1:] == (hashing, m)])
        for x in (0.0, 0.25, 0.5, 0.9, 1.0):
            (frac,) = g.loc[np.isclose(g["x"], x), "fraction"]
            assert frac == pytest.approx((zs >= x).sum() / games)
    assert dist["x"].min() == 0.0 and dist["x"].max() == 1.0
    assert (dist[dist["x"] == 0.0]["fraction"] == 1.0).all()


def test_atari_outputs_are_logged_on_the_parent_run_and_printed(store, tmp_path, capsys):
    spec, uri, parent = store
    out = tmp_path / "rep"
    assert main(["report", spec.name, "--tracking-uri", uri, "--out", str(out), "--random-episodes", "2"]) == 0
    printed = capsys.readouterr().out
    assert "Welch test at 99%" in printed and "no_difference" in printed
    assert (out / "score_distribution.png").stat().st_size > 20_000
    assert not (out / "performance_vs_m.csv").exists()  # no Figure 2 for Atari runs
    # Against random play: the last 100 training episodes of every FINISHED trial, pooled, and the same
    # 2 episodes of random play that an independent call draws.
    against = pd.read_csv(out / "learning_vs_random.csv")
    assert len(against) == 5 * 4
    for (game, h, m), planted in SCORES.items():
        row = against[(against["game"] == game) & (against["hashing"] == h) & (against["m"] == m)].iloc[0]
        kept = [v for v in planted if v is not None]
        assert row["trials"] == len(kept) and row["episodes"] == 100 * len(kept)
        assert row["score_mean"] == pytest.approx(np.mean(kept), rel=1e-12)
        assert row["diverged"] == int((game, h, m) == DIVERGED[:3])  # of the configuration's trials
    freeway = random_agent_atari("ALE/Freeway-v5", 2)[0]
    assert (against.loc[against["game"] == "Freeway", "random_mean"] == freeway.mean()).all()
    # Every episode of random play is kept, so the test against it can be checked from the files alone.
    kept = pd.read_csv(out / "random_play.csv")
    assert kept.groupby("env_id").size().to_dict() == {f"ALE/{g}-v5": 2 for g in {k[0] for k in SCORES}}
    assert kept.loc[kept["env_id"] == "ALE/Freeway-v5", "score"].tolist() == freeway.tolist()
    # The next report into the same --out reads them back (sweep report draws in a private directory and
    # moves the files into --out, so it must read the kept file from --out, not from where it draws).
    again = ["report", spec.name, "--tracking-uri", uri, "--out", str(out), "--random-episodes", "2", "--no-figures"]
    assert main(again) == 0
    assert f"random play reused for 5 of 5 games from {out / 'random_play.csv'}" in capsys.readouterr().out
    pd.testing.assert_frame_equal(pd.read_csv(out / "random_play.csv"), kept)
    pd.testing.assert_frame_equal(pd.read_csv(out / "learning_vs_random.csv"), against)
    logged = {f.path for f in Tracking(uri).client.list_artifacts(parent, "report")}
    want = {"normalized_scores.csv", "welch.csv", "score_distribution.png", "summary.csv"}
    want |= {"learning_curves.csv", "learning_curves.png", "learning_vs_random.csv", "random_play.csv"}
    assert {f"report/{f}" for f in want} <= logged
    # The child runs are the documented schema: the feature kind is a param, eval metrics are absent.
    runs = Tracking(uri).trial_runs(Tracking(uri).experiment_id(spec.name))
    finished = [r for r in runs if r.info.status == "FINISHED"]
    assert len(finished) == 5 * 4 * 4 - 3
    assert all(r.data.tags[TAG_ROLE] == "trial" and r.data.params["features"] == "atari" for r in finished)
    assert all("eval_length_mean" not in r.data.metrics for r in finished)


def test_random_play_is_reused_from_the_report_only_when_drawn_alike(tmp_path):
    """A report keeps its random play in random_play.csv; the next report into the same directory reads
    a game's episodes back when protocol, seed, episode count and ale-py version all match."""
    game = "ALE/Breakout-v5"  # short random episodes
    truth = random_agent_atari(game, 2)
    scores, table, reused = random_play([game], 2, "paper", tmp_path)
    assert reused == [] and scores[game].tolist() == truth[0].tolist()
    assert table["length"].tolist() == truth[1].tolist()
    # Planted scores under the same inputs are what the next call returns: it read them, it did not play.
    planted = table.assign(score=[7.0, 9.0])
    planted.to_csv(tmp_path / RANDOM_PLAY_FILE, index=False)
    scores, again, reused = random_play([game], 2, "paper", tmp_path)
    assert reused == [game] and scores[game].tolist() == [7.0, 9.0]
    pd.testing.assert_frame_equal(again, planted, check_dtype=False)
    # Any input that differs draws the episodes again.
    for changed in (planted.assign(ale_py="0.0.1"), planted.assign(seed=1), planted.assign(protocol="other")):
        changed.to_csv(tmp_path / RANDOM_PLAY_FILE, index=False)
        scores, _, reused = random_play([game], 2, "paper", tmp_path)
        assert reused == [] and scores[game].tolist() == truth[0].tolist()
    planted.to_csv(tmp_path / RANDOM_PLAY_FILE, index=False)
    scores, table, reused = random_play([game], 3, "paper", tmp_path)
    assert reused == [] and scores[game].tolist() == random_agent_atari(game, 3)[0].tolist()
    (tmp_path / RANDOM_PLAY_FILE).write_text("not,the,format\n1,2,3\n")
    assert random_play([game], 2, "paper", tmp_path)[2] == []
    # A link is not read, as the report never writes through one (sweep.safe_files).
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    planted.to_csv(elsewhere / RANDOM_PLAY_FILE, index=False)
    (tmp_path / RANDOM_PLAY_FILE).unlink()
    (tmp_path / RANDOM_PLAY_FILE).symlink_to(elsewhere / RANDOM_PLAY_FILE)
    assert random_play([game], 2, "paper", tmp_path)[2] == []


def test_game_names():
    assert game_name("ALE/SpaceInvaders-v5") == "SpaceInvaders"
    assert game_name("ALE/UpNDown-v5") == "UpNDown"
    assert game_name("ALE/Pong") == "Pong"


# ------------------------------------------------- an alpha sweep: the paper's game-independent alpha

ALPHA_SWEEP = """\
name: atari-alpha-test
seed: 8
env: {id: [ALE/Pong-v5, ALE/Freeway-v5]}
features: {kind: atari}
hashing: [standard, tug_of_war]
m: 1000
alpha: [0.1, 0.5]
lambda: 0.0
gamma: 0.999
epsilon: 0.05
episodes: 600
trials: 2
"""
# (game, hashing, alpha) -> per-trial scores.  Standard's alpha 0.5 scores best but diverges once on
# Freeway, so the rule must pick 0.1 for standard hashing and 0.5 for tug-of-war.
ALPHA_SCORES = {
    ("Pong", "standard", 0.1): [-15.0, -14.0],
    ("Pong", "standard", 0.5): [-5.0, -6.0],
    ("Pong", "tug_of_war", 0.1): [-12.0, -13.0],
    ("Pong", "tug_of_war", 0.5): [-8.0, -7.0],
    ("Freeway", "standard", 0.1): [10.0, 11.0],
    ("Freeway", "standard", 0.5): [20.0, 19.0],
    ("Freeway", "tug_of_war", 0.1): [5.0, 6.0],
    ("Freeway", "tug_of_war", 0.5): [15.0, 16.0],
}
ALPHA_DIVERGED = ("Freeway", "standard", 0.5, 1)


def _plant_alpha_sweep(tracking_uri: str):
    """ALPHA_SWEEP's trials with ALPHA_SCORES, logged as a sweep logs them; returns (spec, parent run id)."""
    spec = parse_spec(ALPHA_SWEEP)
    tr = Tracking(tracking_uri)
    exp = tr.experiment_id(spec.name)
    parent = tr.parent_run(exp, spec)
    for t in spec.trials:
        c = t.config
        cell = (game_name(c.env_id), c.hashing, c.alpha)
        result = _result(c, ALPHA_SCORES[cell][t.index], (*cell, t.index) == ALPHA_DIVERGED)
        run_id = tr.start_trial(exp, parent, spec.name, t, 1, spec.feature_kind)
        tr.finish_trial(run_id, spec.name, t, result, 1, spec.feature_kind, every=300)
    return spec, parent


def test_an_alpha_sweep_selects_the_best_never_diverged_alpha_across_games(tmp_path, tracking_uri, capsys):
    spec, _ = _plant_alpha_sweep(tracking_uri)
    rep = make_report(spec.name, tracking_uri, tmp_path / "out", random_episodes=0)
    capsys.readouterr()
    argv = ["report", spec.name, "--tracking-uri", tracking_uri, "--random-episodes", "0", "--no-figures"]
    assert main([*argv, "--out", str(tmp_path / "cli")]) == 0
    printed = capsys.readouterr().out
    assert "note: Atari, standard, m=1000: the selected alpha 0.1 is the lowest run" in printed
    assert "note: Atari, tug_of_war, m=1000: the selected alpha 0.5 is the highest run" in printed
    assert "note: Atari: alpha selected on these same trials (alpha_selection.csv)" in printed
    assert (tmp_path / "out" / "alpha_selection.png").stat().st_size > 20_000  # the rule, drawn

    # Independently: z over all four configurations of each game, then the mean over games.
    means = {k: np.mean(v) for k, v in ALPHA_SCORES.items()}
    z = {}
    for game in ("Pong", "Freeway"):
        s = {k: v for k, v in means.items() if k[0] == game}
        lo, hi = min(s.values()), max(s.values())
        z.update({k: (v - lo) / (hi - lo) for k, v in s.items()})
    selection = pd.read_csv(tmp_path / "out" / "alpha_selection.csv")
    for row in selection.itertuples():
        assert row.mean_z == pytest.approx(np.mean([z[(g, row.hashing, row.alpha)] for g in ("Pong", "Freeway")]))
        assert row.diverged_games == int((row.hashing, row.alpha) == ("standard", 0.5))
    chosen = {r.hashing: r.alpha for r in selection.itertuples() if r.selected}
    assert chosen == {"standard": 0.1, "tug_of_war": 0.5}
    # Each is an end of the two alphas run, so marked as one (the best may lie beyond); no other row is.
    edges = {r.hashing: r.alpha_edge for r in selection.itertuples() if isinstance(r.alpha_edge, str)}
    assert edges == {"standard": "lowest", "tug_of_war": "highest"}
    # Beside each selection, the paper's own alpha for that (hashing, m = 1,000) (Sec. 4.2.2).
    assert dict(zip(selection["hashing"], selection["paper_alpha"], strict=False)) == {
        "standard": 0.01,
        "tug_of_war": 0.5,
    }
    # The cross-game analysis then runs on the selected configurations only.
    assert set(zip(rep.scores["hashing"], rep.scores["alpha"], strict=True)) == set(chosen.items())
    assert (rep.scores[rep.scores["hashing"] == "tug_of_war"]["z"] == 1.0).all()
    assert set(rep.welch_games["baseline_alpha"]) == {0.1}
    for game in ("Pong", "Freeway"):
        tow, std = ALPHA_SCORES[(game, "tug_of_war", 0.5)], ALPHA_SCORES[(game, "standard", 0.1)]
        (p,) = rep.welch_games[rep.welch_games["game"] == game]["p_value"]
        assert p == pytest.approx(stats.ttest_ind(tow, std, equal_var=False).pvalue)


def test_alpha_from_judges_the_methods_at_given_alphas_not_at_the_best_on_the_same_trials(
    tmp_path, tracking_uri, capsys, monkeypatch
):
    """``--alpha-from``: the comparison at the alphas an alpha sweep selected (its alpha_selection.csv) or at
    the paper's, as the paper judged its methods on trials the alpha was not chosen on."""
    spec, parent = _plant_alpha_sweep(tracking_uri)
    chosen = tmp_path / "alpha_selection.csv"  # against this sweep's own best: standard 0.1, tug-of-war 0.5
    pd.DataFrame(
        {"hashing": ["standard", "standard", "tug_of_war", "tug_of_war"], "m": 1000, "alpha": [0.1, 0.5, 0.1, 0.5],
         "selected": [False, True, True, False]}
    ).to_csv(chosen, index=False)  # fmt: skip
    out = tmp_path / "given"
    argv = ["report", spec.name, "--tracking-uri", tracking_uri, "--random-episodes", "0", "--no-figures"]
    assert main([*argv, "--out", str(out), "--alpha-from", str(chosen)]) == 0
    assert "at the alphas of --alpha-from" in capsys.readouterr().out
    pairing = pd.read_csv(out / "alpha_pairing.csv")
    assert pairing[["hashing", "m", "alpha", "trials"]].values.tolist() == [
        ["standard", 1000, 0.5, 4],
        ["tug_of_war", 1000, 0.1, 4],
    ]
    assert not (out / "alpha_selection.csv").exists()  # nothing selected on these trials
    games = pd.read_csv(out / "welch_games.csv")
    assert set(games["method_alpha"]) == {0.1} and set(games["baseline_alpha"]) == {0.5}
    for game in ("Pong", "Freeway"):
        tow, std = ALPHA_SCORES[(game, "tug_of_war", 0.1)], ALPHA_SCORES[(game, "standard", 0.5)]
        (p,) = games[games["game"] == game]["p_value"]
        assert p == pytest.approx(stats.ttest_ind(tow, std, equal_var=False).pvalue)
    logged = {f.path for f in Tracking(tracking_uri).client.list_artifacts(parent, "report/alpha-from-file")}
    assert "report/alpha-from-file/welch.csv" in logged
    # The paper's pairing at m = 1,000: standard 0.01, which this sweep did not run, and tug-of-war 0.5.  By
    # default beside the default report's folder, not in it: the two analyses share every file name.
    monkeypatch.chdir(tmp_path)
    paper = tmp_path / "reports" / f"{spec.name}-alpha-from-paper"
    assert main([*argv, "--alpha-from", "paper"]) == 0
    printed = capsys.readouterr().out
    assert "standard, m=1000: alpha 0.01 (--alpha-from paper) was not run; left out" in printed
    assert pd.read_csv(paper / "alpha_pairing.csv")[["hashing", "alpha"]].values.tolist() == [["tug_of_war", 0.5]]
    # Refused before any work, naming the option: no output directory is made.
    for bad, said in (
        (tmp_path / "none.csv", "no such file"),
        (out / "welch.csv", "no column alpha, hashing, selected"),
    ):
        assert main([*argv, "--out", str(tmp_path / "refused"), "--alpha-from", str(bad)]) == 2
        err = capsys.readouterr().err
        assert err.startswith("sweep report: --alpha-from: ") and said in err, err
        assert not (tmp_path / "refused").exists()


# ------------------------------------------------ dependent_sign: a third method in the cross-game analysis

DEP_SWEEP = """\
name: atari-dependent-sign-test
seed: 9
env: {id: [ALE/Pong-v5, ALE/Freeway-v5]}
features: {kind: atari}
hashing: [standard, tug_of_war, dependent_sign]
m: 1000
alpha: 0.1
lambda: 0.0
gamma: 0.999
epsilon: 0.05
episodes: 600
trials: 3
"""
# (game, hashing) -> per-trial scores: on Pong dependent sign sits between the two, on Freeway it ties tug-of-war.
DEP_SCORES = {
    ("Pong", "standard"): [-20.0, -19.0, -21.0],
    ("Pong", "tug_of_war"): [-8.0, -9.0, -7.0],
    ("Pong", "dependent_sign"): [-14.0, -13.5, -14.5],
    ("Freeway", "standard"): [10.0, 11.0, 12.0],
    ("Freeway", "tug_of_war"): [15.0, 16.0, 17.0],
    ("Freeway", "dependent_sign"): [15.5, 16.0, 16.5],
}


def test_dependent_sign_gets_welch_counts_against_both_methods_and_its_own_colour(tmp_path, tracking_uri):
    from sweep.report.style import METHOD_COLOURS

    spec = parse_spec(DEP_SWEEP)
    tr = Tracking(tracking_uri)
    exp = tr.experiment_id(spec.name)
    parent = tr.parent_run(exp, spec)
    for t in spec.trials:
        c = t.config
        result = _result(c, DEP_SCORES[(game_name(c.env_id), c.hashing)][t.index], False)
        run_id = tr.start_trial(exp, parent, spec.name, t, 1, spec.feature_kind)
        tr.finish_trial(run_id, spec.name, t, result, 1, spec.feature_kind, every=300)
    rep = make_report(spec.name, tracking_uri, tmp_path / "out", random_episodes=0)

    welch = pd.read_csv(tmp_path / "out" / "welch.csv")
    pairs = [("tug_of_war", "standard"), ("dependent_sign", "standard"), ("tug_of_war", "dependent_sign")]
    assert list(zip(welch["method"], welch["baseline"], strict=True)) == pairs
    # The paper's counts are its pair's alone: blank on the dependent-sign rows.
    assert welch["paper_better"].notna().tolist() == [p == ("tug_of_war", "standard") for p in pairs]
    expected = {}
    for method, baseline in pairs:
        c = {"better": 0, "worse": 0, "no_difference": 0}
        for game in ("Pong", "Freeway"):
            x, y = DEP_SCORES[(game, method)], DEP_SCORES[(game, baseline)]
            p = stats.ttest_ind(x, y, equal_var=False).pvalue
            c["no_difference" if p >= 0.01 else ("better" if np.mean(x) > np.mean(y) else "worse")] += 1
        expected[(method, baseline)] = c
    got = {
        (r.method, r.baseline): dict(better=r.better, worse=r.worse, no_difference=r.no_difference)
        for r in welch.itertuples()
    }
    assert got == expected
    # The planted scores make the pairs differ, so a mixed-up pair would show.
    assert expected == {
        ("tug_of_war", "standard"): {"better": 2, "worse": 0, "no_difference": 0},
        ("dependent_sign", "standard"): {"better": 2, "worse": 0, "no_difference": 0},
        ("tug_of_war", "dependent_sign"): {"better": 1, "worse": 0, "no_difference": 1},
    }
    assert set(rep.scores["hashing"]) == {"standard", "tug_of_war", "dependent_sign"}

    import matplotlib.image

    rgb = matplotlib.image.imread(tmp_path / "out" / "score_distribution.png")[..., :3]
    for method, colour in METHOD_COLOURS.items():
        if method == "none":
            continue
        want = np.array([int(colour[i : i + 2], 16) for i in (1, 3, 5)]) / 255.0
        assert np.all(np.abs(rgb - want) < 1.5 / 255, axis=-1).sum() >= 30, method


def test_a_report_rebuilt_from_its_committed_files_carries_the_learning_curves(report, tmp_path, capsys):
    """trials.csv and curves.csv.gz, as committed from a store that is gone, give the same Atari report."""
    import shutil

    _, out = report
    committed = tmp_path / "committed"
    committed.mkdir()
    for name in ("trials.csv", "curves.csv.gz"):
        shutil.copy(out / name, committed / name)
    sweep_file = tmp_path / "atari.yaml"
    sweep_file.write_text(SWEEP)
    args = ["report", str(sweep_file), "--tracking-uri", f"sqlite:///{tmp_path / 'gone' / 'mlflow.db'}"]
    args += ["--random-episodes", "0", "--trials-csv", str(committed / "trials.csv"), "--no-figures"]
    assert main(args + ["--out", str(tmp_path / "rebuilt")]) == 0
    # Not summary.csv: its failed column counts the store's FAILED runs, which a trials.csv does not hold.
    for name in ("learning_curves.csv", "normalized_scores.csv", "welch.csv", "score_distribution.csv"):
        assert (tmp_path / "rebuilt" / name).read_text() == (out / name).read_text(), name
    episodes = pd.read_csv(out / "curves.csv.gz")
    assert episodes["key"].nunique() == sum(v is not None for vs in SCORES.values() for v in vs)
    pd.testing.assert_frame_equal(pd.read_csv(tmp_path / "rebuilt" / "curves.csv.gz"), episodes)

    (committed / "curves.csv.gz").unlink()  # a trials.csv committed without the episodes
    capsys.readouterr()
    assert main(args + ["--out", str(tmp_path / "no-curves")]) == 0
    assert "the Atari learning curves leave out" in capsys.readouterr().out
    assert not (tmp_path / "no-curves" / "learning_curves.csv").exists()
    assert (tmp_path / "no-curves" / "welch.csv").read_text() == (out / "welch.csv").read_text()


def test_an_alpha_scored_on_fewer_games_than_the_sweep_is_not_selected():
    from sweep.report.atari import atari_alpha_selection

    rows = [("A", 0.01, 0.5), ("B", 0.01, 0.5), ("C", 0.01, 0.5), ("A", 0.005, 0.9), ("B", 0.005, 0.9)]
    scores = pd.DataFrame(
        [{"game": g, "hashing": "standard", "m": 1000, "alpha": a, "z": z, "diverged": 0} for g, a, z in rows]
    )
    sel = atari_alpha_selection(scores).set_index("alpha")
    assert sel.loc[0.01, "selected"] and not sel.loc[0.005, "selected"]
    assert sel.loc[0.005, "games"] == 2 and sel.loc[0.01, "alpha_edge"] == "highest"
    complete = pd.concat([scores, scores.iloc[[3]].assign(game="C")])
    assert atari_alpha_selection(complete).set_index("alpha").loc[0.005, "selected"]
