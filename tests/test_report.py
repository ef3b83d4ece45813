"""``sweep report`` against runs written to a real SQLite MLflow store with known returns."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from sweep.cli import main
from sweep.report.build import make_report
from sweep.report.summary import best_alpha
from sweep.tracking import TAG_KEY, Tracking
from tests.planted import figure2_result
from trials.config import TrialResult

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
    rep = make_report(spec.name, uri, tmp_path / "out", figures=False)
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

    # trials.csv: one row per FINISHED trial, with its numbers and the seeds that rerun it.
    rows = pd.read_csv(tmp_path / "out" / "trials.csv", dtype={"seed": str, "hash_seed": str})
    assert sorted(rows["key"]) == sorted(results) and failed_key not in set(rows["key"])
    for r in rows.itertuples():
        t, res = spec.trial(r.key), results[r.key]
        assert (r.trial, r.seed, r.hash_seed) == (t.index, str(t.config.seed), str(t.config.hash_seed))
        assert (r.outcome, r.steps) == (res.outcome, res.steps)
        assert r.final_score == pytest.approx(res.episode_returns[-500:].mean(), rel=1e-12)
        if res.eval_returns.size:
            assert r.eval_length_mean == pytest.approx(res.eval_lengths.mean(), rel=1e-12)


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
    assert pngs == [
        "divergence_vs_m.png",
        "final_score_vs_m-MountainCar-v0.png",
        "performance_vs_alpha.png",
        "performance_vs_m.png",
    ]
    assert (tmp_path / "out" / "final_score_vs_m-MountainCar-v0.png").stat().st_size > 10_000
    logged = {f.path for f in Tracking(uri).client.list_artifacts(parent, "report")}
    assert {"report/summary.csv", "report/best_alpha.csv", "report/final_score_vs_m-MountainCar-v0.png"} <= logged


def test_cli_report_takes_the_sweep_file(store, tmp_path, capsys):
    spec, uri, _, _, _ = store
    f = tmp_path / "sweep.yaml"
    f.write_text(SWEEP)
    assert main(["report", str(f), "--tracking-uri", uri, "--out", str(tmp_path / "rep"), "--no-figures"]) == 0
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
        result = figure2_result(c, steps)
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
    from trials.baselines import random_agent_lengths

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
            assert math.isnan(row.reached_goal)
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
    assert list(comp.columns[:8]) == [
        "env_id",
        "m",
        "method",
        "baseline",
        "method_steps",
        "baseline_steps",
        "verdict",
        "p_value",
    ]
    # No dependent_sign runs: only the paper's pair is compared.
    assert set(zip(comp["method"], comp["baseline"], strict=True)) == {("tug_of_war", "standard")}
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
            assert row.baseline_steps == pytest.approx(std[1].mean())
            assert row.method_steps == pytest.approx(tow[1].mean())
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


def _wilson(k: int, n: int, z: float = stats.norm.ppf(0.975)) -> tuple[float, float]:
    """The Wilson score interval from its formula, independently of scipy's binomtest."""
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return centre - half, centre + half


def test_no_figures_writes_the_same_tables_and_logs_them_without_drawing(fig2_store, fig2_report, tmp_path, capsys):
    """``sweep report --no-figures``: every CSV of the full report, byte for byte, and not one figure."""
    from sweep.cli import main

    spec, uri, _, parent = fig2_store
    _, drawn = fig2_report
    out = tmp_path / "tables"
    assert main(["report", spec.name, "--tracking-uri", uri, "--out", str(out), "--no-figures"]) == 0
    assert "performance_vs_m" in capsys.readouterr().out  # the printed summary is there too
    assert not list(out.glob("*.png"))
    full = {p.name: p.read_bytes() for p in drawn.glob("*.csv")}
    assert len(full) >= 7 and list(drawn.glob("*.png"))
    assert {p.name: p.read_bytes() for p in out.glob("*.csv")} == full
    logged = {f.path for f in Tracking(uri).client.list_artifacts(parent, "report")}
    assert {f"report/{name}" for name in full} <= logged


def test_divergence_counts_every_diverged_trial_with_a_wilson_interval(fig2_store, fig2_report):
    """``divergence_vs_m``: one row per (env, method, m, alpha) with the planted counts, and a figure."""
    spec, uri, planted, parent = fig2_store
    rep, out = fig2_report
    div = pd.read_csv(out / "divergence_vs_m.csv")
    assert len(div) == len(planted) == 2 * 2 * 3 * 2
    for r in div.itertuples():
        trials = planted[(r.env_id, r.hashing, r.m, r.alpha)]
        k = sum(1 for _, _, d in trials if d)
        assert (r.trials, r.diverged) == (len(trials), k)
        assert r.fraction == pytest.approx(k / len(trials), abs=1e-15)
        assert (r.fraction_low, r.fraction_high) == pytest.approx(_wilson(k, len(trials)), abs=1e-12)
        assert 0.0 <= r.fraction_low <= r.fraction <= r.fraction_high <= 1.0
    assert div["diverged"].sum() == len(_DIVERGED)
    none = div[div["diverged"] == 0].iloc[0]  # 0 of 3 still allows a rate of up to 56%
    assert none.fraction_low == pytest.approx(0.0, abs=1e-15) and none.fraction_high == pytest.approx(0.5615, abs=1e-4)
    png = out / "divergence_vs_m.png"
    assert png.stat().st_size > 20_000
    assert all(_has_colour(png, style_colour) for style_colour in ("#D55E00", "#0072B2"))
    logged = {f.path for f in Tracking(uri).client.list_artifacts(parent, "report")}
    assert {"report/divergence_vs_m.png", "report/divergence_vs_m.csv"} <= logged


@pytest.mark.filterwarnings("ignore:Precision loss occurred:RuntimeWarning")  # scipy, on a constant side
def test_diverged_at_cap_scores_diverged_trials_at_the_cap_beside_the_papers_rule(
    fig2_store, fig2_report, tmp_path, capsys
):
    """``--diverged-at-cap``: every alpha admissible, a diverged trial counted as the cap; the paper's
    files are written unchanged beside it."""
    spec, uri, planted, parent = fig2_store
    _, paper_out = fig2_report
    out = tmp_path / "rep"
    assert main(["report", spec.name, "--tracking-uri", uri, "--out", str(out), "--diverged-at-cap"]) == 0
    printed = capsys.readouterr().out
    assert "--diverged-at-cap (not the paper's rule)" in printed
    for f in ("performance_vs_m.csv", "comparison.csv", "divergence_vs_m.csv"):
        assert (out / f).read_bytes() == (paper_out / f).read_bytes()
    perf = pd.read_csv(out / "performance_vs_m_diverged_at_cap.csv")
    cap = 5000.0
    assert (perf["max_episode_steps"] == cap).all()
    # The rule computed on the planted values: the lowest mean over all alphas, diverged trials at the cap.
    want = {}
    for (env, h, m, alpha), trials in planted.items():
        steps = np.asarray([cap if d else s for _, s, d in trials], dtype=float)
        best = want.get((env, h, m))
        if best is None or (steps.mean(), alpha) < (best[1].mean(), best[0]):
            want[(env, h, m)] = (alpha, steps)
    assert len(perf) == len(want) == 12
    for row in perf.itertuples():
        alpha, steps = want[(row.env_id, row.hashing, int(row.m))]
        assert (row.alpha, row.n) == (alpha, steps.size)
        assert row.steps_mean == pytest.approx(steps.mean(), rel=1e-12)
        assert row.reached_goal == int((steps < cap).sum())
        assert "not the paper's rule" in row.selected_by
    # Standard hashing at Mountain Car's m = 20 has no point under the paper's rule, and one here.
    std20 = perf.set_index(["env_id", "hashing", "m"]).loc[("MountainCar-v0", "standard", 20)]
    assert std20["diverged_alphas"] == "[0.1, 0.5]" and std20["steps_mean"] > 1000
    comp = pd.read_csv(out / "comparison_diverged_at_cap.csv")
    assert len(comp) == 6 and "not tested" not in set(comp["verdict"])
    for row in comp.itertuples():
        tow, std = want[(row.env_id, "tug_of_war", row.m)][1], want[(row.env_id, "standard", row.m)][1]
        assert row.p_value == pytest.approx(stats.ttest_ind(tow, std, equal_var=False).pvalue, rel=1e-9)
    assert (out / "performance_vs_m_diverged_at_cap.png").stat().st_size > 20_000
    logged = {f.path for f in Tracking(uri).client.list_artifacts(parent, "report")}
    assert {"report/performance_vs_m_diverged_at_cap.csv", "report/comparison_diverged_at_cap.csv"} <= logged
    assert not (paper_out / "performance_vs_m_diverged_at_cap.csv").exists()


# ------------------------------------- honest figures: bimodal outcomes, dependent_sign, one colour per method

DEP_SWEEP = """\
name: bimodal-test
seed: 21
env: {id: MountainCar-v0}
features: {kind: tiles}
hashing: [standard, tug_of_war, dependent_sign]
m: [50, 500]
alpha: [0.1, 0.5]
episodes: 10
eval_episodes: 2
trials: 4
"""
CAP = 5000
# Per (hashing, m, alpha), the evaluation steps of the 4 trials: half of standard's trials at m=50 are
# stuck at the cap (bimodal), the case where a Student-t band leaves [0, cap].
_BIMODAL = {
    ("standard", 50, 0.1): [CAP, CAP, 160, 170],
    ("standard", 50, 0.5): [CAP, CAP, CAP, 150],
    ("standard", 500, 0.1): [300, 320, 310, 330],
    ("standard", 500, 0.5): [CAP, 200, 210, 220],
    ("tug_of_war", 50, 0.1): [400, 420, 410, 430],
    ("tug_of_war", 50, 0.5): [CAP, 180, 190, 200],
    ("tug_of_war", 500, 0.1): [250, 260, 240, 270],
    ("tug_of_war", 500, 0.5): [150, 155, 160, 165],
    ("dependent_sign", 50, 0.1): [600, 650, 620, 640],
    ("dependent_sign", 50, 0.5): [500, 510, 520, 530],
    ("dependent_sign", 500, 0.1): [170, 175, 180, 185],
    ("dependent_sign", 500, 0.5): [300, 305, 310, 315],
}


@pytest.fixture(scope="module")
def bimodal_report(make_sweep_store, tmp_path_factory):
    """Training returns are minus 1.1 x the evaluation steps (capped): bimodal too, and always <= 0."""
    uri, tr, spec, exp, parent = make_sweep_store("bimodal-store", DEP_SWEEP)
    for t in spec.trials:
        c = t.config
        steps = float(_BIMODAL[(c.hashing, c.m, c.alpha)][t.index])
        ev = np.full(c.eval_episodes, -steps)
        returns = np.full(c.episodes, -min(1.1 * steps, CAP))
        result = TrialResult(
            config=c,
            outcome="completed",
            episode_returns=returns,
            episode_lengths=(-returns).astype(np.int64),
            eval_returns=ev,
            eval_lengths=(-ev).astype(np.int64),
            steps=int(-returns.sum()),
            seconds=1.0,
            path="compiled",
            n_features=810,
            diverged_episode=None,
        )
        run_id = tr.start_trial(exp, parent, spec.name, t, 1, spec.feature_kind)
        tr.finish_trial(run_id, spec.name, t, result, 1, spec.feature_kind)
    out = tmp_path_factory.mktemp("bimodal-out")
    return make_report(spec.name, uri, out), out


def test_intervals_stay_within_what_is_possible_on_bimodal_outcomes(bimodal_report):
    rep, out = bimodal_report
    perf = pd.read_csv(out / "performance_vs_m.csv")
    std50 = perf[(perf["hashing"] == "standard") & (perf["m"] == 50)].iloc[0]
    # The premise: the Student-t band of this point runs past the cap and below zero.
    assert std50["steps_mean"] + std50["ci95"] > CAP and std50["steps_mean"] - std50["ci95"] < 0
    assert (perf["ci_low"] >= 0).all() and (perf["ci_high"] <= perf["max_episode_steps"]).all()
    assert (perf["ci_low"] <= perf["steps_mean"]).all() and (perf["steps_mean"] <= perf["ci_high"]).all()
    # reached_goal counts the selected alpha's trials that evaluate below the cap: 2 of 4 at standard's m=50.
    for row in perf.itertuples():
        planted = np.asarray(_BIMODAL[(row.hashing, row.m, row.alpha)])
        assert row.reached_goal == (planted < CAP).sum()
    assert std50["reached_goal"] == 2
    best = pd.read_csv(out / "best_alpha.csv")
    assert (best["final_score_ci_high"] <= 0).all() and (best["final_score_ci_low"] >= -CAP).all()
    assert (best["final_score_mean"] + best["final_score_ci95"] > 0).any()  # what the old bars drew
    # The bootstrap interval is the percentile interval of the selected alpha's trials, as sweep.stats gives it.
    from sweep.stats import bootstrap_ci

    steps = np.asarray(_BIMODAL[("standard", 50, std50["alpha"])], dtype=float)
    assert (std50["ci_low"], std50["ci_high"]) == pytest.approx(bootstrap_ci(steps, bounds=(0, CAP))[1:3])


def test_each_figure_labels_its_alpha_rule(bimodal_report):
    rep, out = bimodal_report
    best, perf = pd.read_csv(out / "best_alpha.csv"), pd.read_csv(out / "performance_vs_m.csv")
    assert set(best["selected_by"]) == {"highest mean final_score (training) among never-diverged alphas"}
    assert set(perf["selected_by"]) == {"lowest mean eval_length_mean (evaluation steps) among never-diverged alphas"}
    sel = {(r.hashing, r.m): r.alpha for r in perf.itertuples()}
    assert sel[("standard", 500)] == 0.1 and sel[("standard", 50)] == 0.1  # 315 vs 1407.5, 2582.5 vs 3787.5 steps
    # Each table's alpha is the best never-diverged one by its own measure (ties to the smaller alpha).
    for r in best.itertuples():
        scores = {a: -np.mean([min(1.1 * s, CAP) for s in _BIMODAL[(r.hashing, r.m, a)]]) for a in (0.1, 0.5)}
        assert r.alpha == max(scores, key=lambda a: (scores[a], -a))
    for r in perf.itertuples():
        means = {a: np.mean(_BIMODAL[(r.hashing, r.m, a)]) for a in (0.1, 0.5)}
        assert r.alpha == min(means, key=lambda a: (means[a], a))


def test_dependent_sign_is_compared_with_both_other_methods(bimodal_report):
    rep, out = bimodal_report
    comp = pd.read_csv(out / "comparison.csv")
    pairs = set(zip(comp["method"], comp["baseline"], strict=True))
    assert pairs == {("tug_of_war", "standard"), ("dependent_sign", "standard"), ("tug_of_war", "dependent_sign")}
    perf = pd.read_csv(out / "performance_vs_m.csv").set_index(["hashing", "m"])
    for row in comp.itertuples():
        x = np.asarray(_BIMODAL[(row.method, row.m, perf.loc[(row.method, row.m), "alpha"])], dtype=float)
        y = np.asarray(_BIMODAL[(row.baseline, row.m, perf.loc[(row.baseline, row.m), "alpha"])], dtype=float)
        p = stats.ttest_ind(x, y, equal_var=False).pvalue
        assert row.p_value == pytest.approx(p, rel=1e-9)
        want = "indistinguishable" if p >= 0.05 else f"{row.method if x.mean() < y.mean() else row.baseline} better"
        assert row.verdict == want
    verdicts = {(r.method, r.baseline, r.m): r.verdict for r in comp.itertuples()}
    # The planted values give both directions, so the verdict's wording is tested, not just its p.
    assert verdicts[("tug_of_war", "dependent_sign", 50)] == "tug_of_war better"
    assert verdicts[("tug_of_war", "dependent_sign", 500)] == "tug_of_war better"
    assert verdicts[("dependent_sign", "standard", 500)] == "dependent_sign better"
    assert set(rep.best["hashing"]) == {"standard", "tug_of_war", "dependent_sign"}


def _has_colour(png, hex_colour: str, min_pixels: int = 30) -> bool:
    import matplotlib.image

    rgb = matplotlib.image.imread(png)[..., :3]
    want = np.array([int(hex_colour[i : i + 2], 16) for i in (1, 3, 5)]) / 255.0
    return int(np.all(np.abs(rgb - want) < 1.5 / 255, axis=-1).sum()) >= min_pixels


def test_one_colour_per_method_in_every_figure(bimodal_report):
    """The figures draw from one mapping object, and each method's exact colour is in both PNGs."""
    from sweep.report import atari, classic, style, summary

    rep, out = bimodal_report
    assert classic.style.METHOD_COLOURS is summary.style.METHOD_COLOURS is atari.style.METHOD_COLOURS
    assert set(style.METHODS) == set(style.METHOD_COLOURS) == {"none", "standard", "tug_of_war", "dependent_sign"}
    assert len(set(style.METHOD_COLOURS.values())) == 4
    figures = [out / "performance_vs_m.png", out / "final_score_vs_m-MountainCar-v0.png"]
    for method in ("standard", "tug_of_war", "dependent_sign"):
        assert all(_has_colour(f, style.METHOD_COLOURS[method]) for f in figures), method
    # The old figures drew tug-of-war red in one and orange in the other; neither is left.
    for old in ("#d62728", "#ff7f0e"):
        assert not any(_has_colour(f, old, 1) for f in figures)


def test_summary_columns_do_not_depend_on_the_stores_column_order(fig2_store):
    # MLflow's search_runs orders the params columns differently from one process to the next.
    from sweep.report.summary import load_runs, summarize

    spec, uri, _, _ = fig2_store
    runs, _ = load_runs(uri, spec.name)
    params = [c for c in runs.columns if c.startswith("params.")]
    assert len(params) > 2
    reordered = runs[[c for c in runs.columns if c not in params] + params[::-1]]
    a, b = summarize(runs), summarize(reordered)
    assert list(a.columns) == list(b.columns)
    pd.testing.assert_frame_equal(a, b)


def test_a_single_m_still_shows_its_methods_side_by_side_not_as_different_m():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sweep.report import style

    fig, (one, many) = plt.subplots(1, 2)
    for ax, ms in ((one, [100]), (many, [20, 1000])):
        ax.set_xscale("log")
        ax.scatter([m * 10**d for m in ms for d in (-0.03, 0.03)], [1.0] * (2 * len(ms)))
    before = many.get_xlim()
    style.widen_log_x(one, [100])
    style.widen_log_x(many, [20, 1000])
    lo, hi = np.log10(one.get_xlim())
    assert hi - lo == pytest.approx(0.6) and (lo + hi) / 2 == pytest.approx(2.0)
    assert many.get_xlim() == before  # 1.7 decades already: left as matplotlib fitted it
    plt.close(fig)


def test_printed_comparisons_show_a_step_size_of_0_005_exactly_beside_two_decimal_steps():
    """The console tables print at two decimals; an alpha of 0.005 (the screen's lowest) once read as 0.01."""
    from sweep.report_cmd import _comparison_text

    row = dict(env_id="MountainCar-v0", m=20, method="tug_of_war", method_alpha=0.005, method_steps=1234.567,
               baseline="standard", baseline_alpha=0.01, baseline_steps=999.0, verdict="indistinguishable",
               p_value=0.5)  # fmt: skip
    with pd.option_context("display.float_format", "{:.2f}".format):
        text = _comparison_text(pd.DataFrame([row]))
    assert " 0.005 " in text and " 0.01 " in text and "1234.57" in text


def test_a_trial_in_flight_is_running_not_failed(make_sweep_store, tmp_path):
    # One cell of 3 trials: one finished, one FAILED, one started and not ended (RUNNING, as a partial
    # report of a sweep under way sees it).  Only the FAILED one is failed.
    text = SWEEP.replace("hashing: [standard, tug_of_war]", "hashing: standard").replace("m: [100, 1000]", "m: 100")
    text = text.replace("alpha: [0.1, 0.5]", "alpha: 0.1")
    uri, tr, spec, exp, parent = make_sweep_store("report-running", text)
    done, broken, in_flight = spec.trials
    run_id = tr.start_trial(exp, parent, spec.name, done, 1, "tiles")
    tr.finish_trial(run_id, spec.name, done, _result(done, np.random.default_rng(1), False), 1, "tiles", every=100)
    broken_id = tr.start_trial(exp, parent, spec.name, broken, 1, "tiles")
    tr.fail_trial(broken_id, spec.name, broken, RuntimeError("x"), 1, "tiles")
    tr.start_trial(exp, parent, spec.name, in_flight, 1, "tiles")
    make_report(spec.name, uri, tmp_path / "out", figures=False, include_incomplete=True)
    row = pd.read_csv(tmp_path / "out" / "summary.csv").iloc[0]
    assert (row["trials"], row["diverged"], row["failed"], row["running"]) == (1, 0, 1, 1)
