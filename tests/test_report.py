"""``sweep report`` against runs written to a real SQLite MLflow store with known returns."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from agents.config import TrialResult
from sweep.cli import main
from sweep.report import best_alpha, make_report, mean_ci, welch
from sweep.tracking import TAG_KEY, Tracking

SWEEP = """\
name: report-test
seed: 3
env: {id: MountainCar-v0}
features: {kind: tiles, tilings: 10, bins: 9}
hashing: [standard, tug_of_war]
m: [100, 1000]
alpha: [0.1, 0.5]
episodes: 600
eval_episodes: 4
trials: 3
"""


def _result(trial, rng, diverged: bool) -> TrialResult:
    c = trial.config
    level = {"standard": -400.0, "tug_of_war": -300.0}[c.hashing] + 0.05 * c.m + 100 * c.alpha
    n = 250 if diverged else c.episodes  # a diverged trial stops early and is not evaluated
    returns = np.round(level + rng.normal(0, 30, n))
    lengths = (-returns).astype(np.int64)
    ev = np.zeros(0) if diverged else np.round(level + rng.normal(0, 10, c.eval_episodes))
    return TrialResult(
        config=c,
        outcome="diverged" if diverged else "completed",
        episode_returns=returns,
        episode_lengths=lengths,
        eval_returns=ev,
        eval_lengths=(-ev).astype(np.int64),
        steps=int(lengths.sum()),
        seconds=1.0,
        path="compiled",
        n_features=810,
        diverged_episode=n if diverged else None,
    )


@pytest.fixture(scope="module")
def store(make_sweep_store):
    """The sweep's runs: standard hashing at alpha 0.5 diverges once per m; one trial only FAILED."""
    tracking_uri, tr, spec, exp, parent = make_sweep_store("report-store", SWEEP)
    rng = np.random.default_rng(0)
    results = {}
    failed_key = spec.trials[-1].key
    for t in spec.trials:
        run_id = tr.start_trial(exp, parent, spec.name, t, 1, "tiles")
        if t.key == failed_key:
            tr.fail_trial(run_id, spec.name, t, RuntimeError("boom"), 1, "tiles")
            continue
        diverged = t.config.hashing == "standard" and t.config.alpha == 0.5 and t.index == 0
        results[t.key] = r = _result(t, rng, diverged)
        tr.finish_trial(run_id, spec.name, t, r, 1, "tiles", every=100)
    tr.end_parent(parent, "FINISHED", {})
    return spec, tracking_uri, results, failed_key, parent


def test_summary_matches_an_independent_computation(store, tmp_path):
    spec, uri, results, failed_key, _ = store
    rep = make_report(spec.name, uri, tmp_path / "out")
    table = pd.read_csv(tmp_path / "out" / "summary.csv")
    assert len(table) == 8
    for _, row in table.iterrows():
        keys = [
            t.key
            for t in spec.trials
            if (t.config.hashing, t.config.m, t.config.alpha) == (row["hashing"], row["m"], row["alpha"])
        ]
        rs = [results[k] for k in keys if k in results]
        scores = np.array([r.episode_returns[-500:].mean() for r in rs])
        n = len(scores)
        lo, hi = stats.t.interval(0.95, n - 1, loc=scores.mean(), scale=stats.sem(scores))
        assert row["trials"] == n
        assert row["final_score_n"] == n
        assert row["final_score_mean"] == pytest.approx(scores.mean(), rel=1e-12)
        assert row["final_score_ci95"] == pytest.approx((hi - lo) / 2, rel=1e-9)
        assert row["diverged"] == sum(r.outcome == "diverged" for r in rs)
        assert row["failed"] == int(failed_key in keys)
        evals = [r.eval_returns.mean() for r in rs if r.eval_returns.size]
        assert row["eval_return_n"] == len(evals)
        assert row["eval_return_mean"] == pytest.approx(np.mean(evals), rel=1e-12)
        assert row["eval_length_mean"] == pytest.approx(
            np.mean([r.eval_lengths.mean() for r in rs if r.eval_returns.size])
        )
    assert rep.table.shape[0] == 8


def test_best_alpha_skips_diverged_configurations_and_the_plot_is_logged(store, tmp_path):
    spec, uri, _, _, parent = store
    rep = make_report(spec.name, uri, tmp_path / "out")
    best = rep.best
    # Standard hashing at alpha 0.5 scores higher but diverged once per m: alpha 0.1 is chosen.
    chosen = {(r.hashing, int(r.m)): r.alpha for r in best.itertuples()}
    assert chosen == {
        ("standard", 100): 0.1,
        ("standard", 1000): 0.1,
        ("tug_of_war", 100): 0.5,
        ("tug_of_war", 1000): 0.5,
    }
    pngs = sorted(p.name for p in (tmp_path / "out").glob("*.png"))
    assert pngs == ["final_score_vs_m-MountainCar-v0.png", "performance_vs_m.png"]
    assert (tmp_path / "out" / "final_score_vs_m-MountainCar-v0.png").stat().st_size > 10_000
    logged = {f.path for f in Tracking(uri).client.list_artifacts(parent, "report")}
    assert {"report/summary.csv", "report/best_alpha.csv", "report/final_score_vs_m-MountainCar-v0.png"} <= logged


def test_cli_report_takes_the_sweep_file(store, tmp_path, capsys):
    spec, uri, _, _, _ = store
    f = tmp_path / "sweep.yaml"
    f.write_text(SWEEP)
    assert main(["report", str(f), "--tracking-uri", uri, "--out", str(tmp_path / "rep")]) == 0
    out = capsys.readouterr().out
    assert "tug_of_war" in out and "final_score_mean" in out
    assert (tmp_path / "rep" / "summary.csv").exists()
    assert main(["report", "no-such-sweep", "--tracking-uri", uri]) == 2


def test_logged_history_and_curve_agree(store):
    spec, uri, results, _, _ = store
    tr = Tracking(uri)
    t = spec.trials[1]
    run = tr.trial_runs(tr.experiment_id(spec.name), t.key)[0]
    assert run.data.tags[TAG_KEY] == t.key
    history = tr.client.get_metric_history(run.info.run_id, "episode_return")
    steps = [m.step for m in history]
    assert steps == list(range(0, 600, 100)) + [599]
    r = results[t.key]
    assert [m.value for m in sorted(history, key=lambda m: m.step)] == [float(r.episode_returns[s]) for s in steps]
    assert run.data.metrics["final_score"] == pytest.approx(r.episode_returns[-500:].mean())


def test_mean_ci_edge_cases():
    assert math.isnan(mean_ci([])[0])
    m, h, n = mean_ci([2.0])
    assert (m, n) == (2.0, 1) and math.isnan(h)
    m, h, n = mean_ci([1.0, 3.0, float("nan")])
    assert (m, n) == (2.0, 2)
    assert h == pytest.approx(stats.t.ppf(0.975, 1) * math.sqrt(2) / math.sqrt(2))


def test_best_alpha_of_all_diverged_is_empty():
    table = pd.DataFrame(
        {
            "env_id": ["E"],
            "hashing": ["standard"],
            "m": [10],
            "alpha": [0.5],
            "diverged": [2],
            "final_score_n": [2],
            "final_score_mean": [1.0],
        }
    )
    assert best_alpha(table).empty


# ------------------------------------------------------------------ Figure 2 (Sec. 4.2.1) and its tests

FIG2_SWEEP = """\
name: figure2-test
seed: 11
env: {id: [MountainCar-v0, Acrobot-v1]}
features: {kind: tiles}
hashing: [standard, tug_of_war]
m: [20, 100, 500]
alpha: [0.1, 0.5]
episodes: 10
eval_episodes: 3
trials: 3
"""

# Planted evaluation steps to goal per (env, hashing, m, alpha): the base level of every trial.
_LEVELS = {
    # Mountain Car, m=20: both standard alphas diverge somewhere, so standard has no point.
    ("MountainCar-v0", "tug_of_war", 20, 0.1): 330,
    ("MountainCar-v0", "tug_of_war", 20, 0.5): 300,
    # m=100: standard's alpha 0.5 is better but diverges once, so 0.1 is chosen; tug-of-war clearly better.
    ("MountainCar-v0", "standard", 100, 0.1): 420,
    ("MountainCar-v0", "standard", 100, 0.5): 180,
    ("MountainCar-v0", "tug_of_war", 100, 0.1): 250,
    ("MountainCar-v0", "tug_of_war", 100, 0.5): 260,
    # Acrobot, m=500: standard clearly better.
    ("Acrobot-v1", "standard", 500, 0.5): 150,
    ("Acrobot-v1", "tug_of_war", 500, 0.1): 300,
}
# Mountain Car, m=500: the same spread for both methods, trial by trial (Welch's p is 0.88).
_EXPLICIT = {
    ("MountainCar-v0", "standard", 500, 0.1): [200, 260, 230],
    ("MountainCar-v0", "standard", 500, 0.5): [300, 310, 320],
    ("MountainCar-v0", "tug_of_war", 500, 0.1): [250, 210, 240],
    ("MountainCar-v0", "tug_of_war", 500, 0.5): [330, 340, 350],
}
_DIVERGED = {
    ("MountainCar-v0", "standard", 20, 0.1, 1),
    ("MountainCar-v0", "standard", 20, 0.5, 0),
    ("MountainCar-v0", "standard", 100, 0.5, 2),
}


def _eval_steps(trial, rng) -> int:
    c = trial.config
    cell = (c.env_id, c.hashing, c.m, c.alpha)
    if cell in _EXPLICIT:
        return _EXPLICIT[cell][trial.index]
    return int(_LEVELS.get(cell, 200 + 100 * c.alpha) + rng.integers(-4, 5))


@pytest.fixture(scope="module")
def fig2_store(make_sweep_store):
    """A Mountain Car + Acrobot sweep whose evaluation lengths are planted; returns the planted values."""
    uri, tr, spec, exp, parent = make_sweep_store("fig2-store", FIG2_SWEEP)
    rng = np.random.default_rng(4)
    planted = {}  # (env, hashing, m, alpha) -> [(trial index, eval steps or None, diverged)]
    for t in spec.trials:
        c = t.config
        diverged = (c.env_id, c.hashing, c.m, c.alpha, t.index) in _DIVERGED
        steps = None if diverged else _eval_steps(t, rng)
        ev = np.zeros(0) if diverged else np.full(c.eval_episodes, -float(steps))
        result = TrialResult(
            config=c,
            outcome="diverged" if diverged else "completed",
            episode_returns=np.full(c.episodes, -500.0),
            episode_lengths=np.full(c.episodes, 500, dtype=np.int64),
            eval_returns=ev,
            eval_lengths=(-ev).astype(np.int64),
            steps=500 * c.episodes,
            seconds=1.0,
            path="compiled",
            n_features=810,
            diverged_episode=c.episodes if diverged else None,
        )
        run_id = tr.start_trial(exp, parent, spec.name, t, 1, spec.feature_kind)
        tr.finish_trial(run_id, spec.name, t, result, 1, spec.feature_kind)
        planted.setdefault((c.env_id, c.hashing, c.m, c.alpha), []).append((t.index, steps, diverged))
    tr.end_parent(parent, "FINISHED", {})
    return spec, uri, planted, parent


@pytest.fixture(scope="module")
def fig2_report(fig2_store, tmp_path_factory):
    spec, uri, planted, parent = fig2_store
    out = tmp_path_factory.mktemp("fig2-out")
    return make_report(spec.name, uri, out), out


def _expected_selection(planted):
    """The paper's rule computed on the planted values: per (env, hashing, m), the lowest mean steps
    among the alphas with no diverged trial."""
    cells = {}
    for (env, h, m, alpha), trials in planted.items():
        cells.setdefault((env, h, m), {})[alpha] = trials
    out = {}
    for cell, by_alpha in cells.items():
        ok = {a: [s for _, s, _ in ts] for a, ts in by_alpha.items() if not any(d for _, _, d in ts)}
        if not ok:
            out[cell] = None
            continue
        alpha = min(ok, key=lambda a: (np.mean(ok[a]), a))
        out[cell] = (alpha, np.asarray(ok[alpha], dtype=float))
    return out


def test_figure2_points_follow_the_papers_selection_rule(fig2_store, fig2_report):
    from agents.baselines import random_agent_lengths

    spec, uri, planted, _ = fig2_store
    rep, out = fig2_report
    perf = pd.read_csv(out / "performance_vs_m.csv")
    assert {
        "env_id",
        "hashing",
        "m",
        "alpha",
        "steps_mean",
        "ci95",
        "n",
        "diverged_alphas",
        "random_agent_steps",
    } <= set(perf.columns)
    expected = _expected_selection(planted)
    assert len(perf) == len(expected) == 2 * 2 * 3
    for row in perf.itertuples():
        want = expected[(row.env_id, row.hashing, int(row.m))]
        if want is None:
            assert math.isnan(row.alpha) and math.isnan(row.steps_mean) and row.n == 0
            assert "every alpha diverged" in row.note
            continue
        alpha, steps = want
        assert row.alpha == alpha
        assert row.steps_mean == pytest.approx(steps.mean(), rel=1e-12)
        assert row.n == steps.size
        half = stats.t.ppf(0.975, steps.size - 1) * steps.std(ddof=1) / math.sqrt(steps.size)
        assert row.ci95 == pytest.approx(half, rel=1e-9, abs=1e-12)
    # The disqualified alphas are listed, and the diverged better alpha is not chosen.
    mc = perf.set_index(["env_id", "hashing", "m"])
    assert mc.loc[("MountainCar-v0", "standard", 20), "diverged_alphas"] == "[0.1, 0.5]"
    assert mc.loc[("MountainCar-v0", "standard", 100), "diverged_alphas"] == "[0.5]"
    assert mc.loc[("MountainCar-v0", "standard", 100), "alpha"] == 0.1
    for env in ("MountainCar-v0", "Acrobot-v1"):
        level = random_agent_lengths(env, episodes=500, max_episode_steps=5000, seed=0).mean()
        np.testing.assert_allclose(perf[perf["env_id"] == env]["random_agent_steps"], level, rtol=1e-12)
    assert any("MountainCar-v0, standard, m=20: no point" in n for n in rep.notes)


@pytest.mark.filterwarnings("ignore:Precision loss occurred:RuntimeWarning")  # scipy, on a constant side
def test_figure2_comparison_is_welchs_test_on_the_selected_alphas(fig2_store, fig2_report):
    _, _, planted, _ = fig2_store
    rep, out = fig2_report
    comp = pd.read_csv(out / "comparison.csv")
    assert list(comp.columns[:6]) == ["env_id", "m", "standard_steps", "tug_of_war_steps", "verdict", "p_value"]
    expected = _expected_selection(planted)
    verdicts = {}
    for row in comp.itertuples():
        std, tow = expected[(row.env_id, "standard", row.m)], expected[(row.env_id, "tug_of_war", row.m)]
        if std is None or tow is None:
            assert row.verdict == "not tested" and "every alpha diverged" in row.note
        else:
            p = stats.ttest_ind(tow[1], std[1], equal_var=False).pvalue
            assert row.p_value == pytest.approx(p, rel=1e-9)
            want = (
                "indistinguishable"
                if p >= 0.05
                else ("tug_of_war better" if tow[1].mean() < std[1].mean() else "standard better")
            )
            assert row.verdict == want
            assert row.standard_steps == pytest.approx(std[1].mean())
            assert row.tug_of_war_steps == pytest.approx(tow[1].mean())
        verdicts[(row.env_id, row.m)] = row.verdict
    # The planted levels cover every verdict, so the test can tell them apart.
    assert verdicts[("MountainCar-v0", 20)] == "not tested"
    assert verdicts[("MountainCar-v0", 100)] == "tug_of_war better"
    assert verdicts[("MountainCar-v0", 500)] == "indistinguishable"
    assert verdicts[("Acrobot-v1", 500)] == "standard better"
    assert len(comp) == 6


def test_figure2_files_are_drawn_and_logged_and_printed(fig2_store, tmp_path, capsys):
    spec, uri, _, parent = fig2_store
    assert main(["report", spec.name, "--tracking-uri", uri, "--out", str(tmp_path / "rep")]) == 0
    printed = capsys.readouterr().out
    assert "Figure 2" in printed and "tug_of_war better" in printed and "standard better" in printed
    assert "random agent on MountainCar-v0" in printed
    png = tmp_path / "rep" / "performance_vs_m.png"
    assert png.stat().st_size > 20_000
    logged = {f.path for f in Tracking(uri).client.list_artifacts(parent, "report")}
    assert {"report/performance_vs_m.png", "report/performance_vs_m.csv", "report/comparison.csv"} <= logged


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
