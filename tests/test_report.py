"""``sweep report`` against runs written to a real SQLite MLflow store with known returns."""

from __future__ import annotations

import math
import shutil

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from agents.config import TrialResult
from sweep.cli import main
from sweep.report import best_alpha, make_report, mean_ci
from sweep.spec import parse_spec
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
def store(tmp_path_factory, _mlflow_template):
    """The sweep's runs: standard hashing at alpha 0.5 diverges once per m; one trial only FAILED."""
    db = tmp_path_factory.mktemp("report-store") / "mlflow.db"
    shutil.copy(_mlflow_template, db)
    tracking_uri = f"sqlite:///{db}"
    spec = parse_spec(SWEEP)
    tr = Tracking(tracking_uri)
    tr.prepare()
    exp = tr.experiment_id(spec.name)
    parent = tr.parent_run(exp, spec)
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
    assert pngs == ["final_score_vs_m-MountainCar-v0.png"]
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
