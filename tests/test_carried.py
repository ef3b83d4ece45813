"""``sweep report FILE --trials-csv CSV``: trials carried in a committed trials.csv report as the store's do.

The store is a real SQLite MLflow store with planted Figure 2 trials; the reports are the CLI's.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from sweep.cli import main
from tests.planted import figure2_result

SWEEP = """\
name: carried-test
seed: 29
env: {id: MountainCar-v0}
features: {kind: tiles}
hashing: [standard, tug_of_war]
m: [20, 100]
alpha: [0.1, 0.5]
episodes: 10
eval_episodes: 3
trials: 4
"""


@pytest.fixture(scope="module")
def carried(make_sweep_store, tmp_path_factory):
    """The sweep's file, its store (every trial FINISHED, one diverged per cell at alpha 0.5) and the
    store's report."""
    uri, tr, spec, exp, parent = make_sweep_store("carried-store", SWEEP)
    rng = np.random.default_rng(8)
    for t in spec.trials:
        c = t.config
        diverged = c.alpha == 0.5 and t.index == 3
        steps = float(rng.integers(150, 4000))
        returns = -rng.integers(100, 5000, c.episodes).astype(np.float64)
        q = {"q_min": -steps * rng.uniform(0.5, 2), "q_max": 0.0, "q_abs_max": steps, "q_start": -steps}
        result = figure2_result(c, None if diverged else steps, returns, extra=q)
        run_id = tr.start_trial(exp, parent, spec.name, t, 1, spec.feature_kind)
        tr.finish_trial(run_id, spec.name, t, result, 1, spec.feature_kind)
    tr.end_parent(parent, "FINISHED", {})
    root = tmp_path_factory.mktemp("carried")
    sweep_file = root / "carried.yaml"
    sweep_file.write_text(SWEEP)
    full = root / "from-store"
    # The tests here read the CSVs: no figures (test_report.py draws them).
    args = ["report", str(sweep_file), "--tracking-uri", uri, "--out", str(full), "--diverged-at-cap", "--no-figures"]
    assert main(args) == 0
    return sweep_file, uri, full, root


def _csvs(folder: Path) -> dict[str, str]:
    return {p.name: p.read_text() for p in sorted(folder.glob("*.csv"))}


def _report(sweep_file: Path, out: Path, csvs: list[Path], uri: str | None = None) -> int:
    store = uri or f"sqlite:///{out.parent / 'no-store' / 'mlflow.db'}"
    args = ["report", str(sweep_file), "--tracking-uri", store, "--out", str(out), "--diverged-at-cap", "--no-figures"]
    for csv in csvs:
        args += ["--trials-csv", str(csv)]
    return main(args)


def test_the_report_rebuilt_from_its_trials_csv_alone_is_the_stores(carried, capsys):
    sweep_file, _, full, root = carried
    capsys.readouterr()
    assert _report(sweep_file, root / "rebuilt", [full / "trials.csv"]) == 0
    assert "reporting the --trials-csv trials only" in capsys.readouterr().out
    want, got = _csvs(full), _csvs(root / "rebuilt")
    assert set(want) == set(got) and {"comparison.csv", "performance_vs_m.csv", "value_estimates.csv"} <= set(want)
    for name in want:
        assert got[name] == want[name], name


def test_parts_in_two_files_in_any_row_order_make_the_whole_report(carried):
    sweep_file, _, full, root = carried
    trials = pd.read_csv(full / "trials.csv", dtype=str)
    shuffled = trials.sample(frac=1.0, random_state=3)  # the order a store returns runs in is not fixed
    first, second = root / "part-a.csv", root / "part-b.csv"
    shuffled[shuffled["trial"] == "0"].to_csv(first, index=False)
    shuffled[shuffled["trial"] != "0"].to_csv(second, index=False)
    assert _report(sweep_file, root / "parts", [second, first]) == 0
    assert _csvs(root / "parts") == _csvs(full)


def test_a_file_that_repeats_the_store_confirms_it(carried, capsys):
    sweep_file, uri, full, root = carried
    assert _report(sweep_file, root / "both", [full / "trials.csv"], uri) == 0
    # Each trial once, from the store: a carried copy of a stored trial is a check, not a second trial.
    assert "32 FINISHED trials: 32 from the store, 0 from --trials-csv" in capsys.readouterr().out
    assert _csvs(root / "both") == _csvs(full)


def _edited(full: Path, root: Path, name: str, column: str, value: str, row: int = 0) -> Path:
    trials = pd.read_csv(full / "trials.csv", dtype=str)
    trials.loc[row, column] = value
    path = root / name
    trials.to_csv(path, index=False)
    return path


@pytest.mark.parametrize(
    ("column", "value", "says"),
    [
        ("seed", "12345", "seed: '12345', where sweep 'carried-test' has"),
        ("key", "env_id=MountainCar-v0,hashing=standard,m=20,alpha=0.1,trial=9", "is not a trial of sweep"),
        ("alpha", "0.2", "alpha: 0.2, where sweep 'carried-test' has 0.1"),
    ],
)
def test_a_row_that_is_not_one_of_the_files_trials_is_refused_before_any_work(carried, capsys, column, value, says):
    sweep_file, _, full, root = carried
    bad = _edited(full, root, f"bad-{column}.csv", column, value)
    out = root / f"refused-{column}"
    assert _report(sweep_file, out, [bad]) == 2
    err = capsys.readouterr().err
    assert "--trials-csv" in err and "line 2" in err and says in err
    assert not out.exists()


def test_two_records_of_one_trial_that_differ_are_refused(carried, capsys):
    sweep_file, uri, full, root = carried
    trials = pd.read_csv(full / "trials.csv", dtype=str)
    other = float(trials.loc[5, "final_score"]) - 1.0
    bad = _edited(full, root, "disagrees.csv", "final_score", repr(other), row=5)
    assert _report(sweep_file, root / "refused-pair", [full / "trials.csv", bad]) == 2
    assert "different final_score" in capsys.readouterr().err
    assert _report(sweep_file, root / "refused-store", [bad], uri) == 2  # the store's record differs too
    assert "the store and" in capsys.readouterr().err


def test_carried_trials_need_the_sweep_file(carried, capsys):
    _, uri, full, root = carried
    args = ["report", "carried-test", "--tracking-uri", uri, "--out", str(root / "by-name")]
    assert main(args + ["--trials-csv", str(full / "trials.csv")]) == 2
    assert "give the sweep file" in capsys.readouterr().err


PARTS = """\
name: carried-parts
seed: 5
env: {id: MountainCar-v0, max_episode_steps: 200}
hashing: [standard, tug_of_war]
m: 50
alpha: 0.5
episodes: 5
eval_episodes: 2
trials: 2
"""


def test_a_second_machine_runs_only_what_the_committed_file_does_not_hold(
    ray_local, make_sweep_store, tmp_path, capsys
):
    """Machine A's store (planted) holds trial 0 of each cell and its report is committed; machine B, with a
    store of its own, runs only trial 1 (--trials-csv), and B's report carries A's trials in."""
    uri_a, tr_a, spec, exp, parent = make_sweep_store("carried-machine-a", PARTS)
    rng = np.random.default_rng(2)
    for t in (t for t in spec.trials if t.index == 0):
        returns = -rng.integers(100, 200, t.config.episodes).astype(np.float64)
        result = figure2_result(t.config, float(rng.integers(100, 200)), returns, length=150)
        run_id = tr_a.start_trial(exp, parent, spec.name, t, 1, spec.feature_kind)
        tr_a.finish_trial(run_id, spec.name, t, result, 1, spec.feature_kind)
    sweep_file = tmp_path / "parts.yaml"
    sweep_file.write_text(PARTS)
    assert main(["report", str(sweep_file), "--tracking-uri", uri_a, "--out", str(tmp_path / "a"), "--no-figures"]) == 0
    committed = tmp_path / "a" / "trials.csv"
    capsys.readouterr()

    uri_b = f"sqlite:///{tmp_path / 'b' / 'mlflow.db'}"
    (tmp_path / "b").mkdir()
    run = ["run", str(sweep_file), "--tracking-uri", uri_b, "--trials-csv", str(committed), "--max-concurrent", "1"]
    assert main(run + ["--dry-run"]) == 0
    listed = capsys.readouterr().out
    assert "2 of the 4 selected trials are done elsewhere" in listed and "trial=0 " not in listed
    assert main(run) == 0
    from sweep.tracking import TAG_TRIAL, Tracking

    tr_b = Tracking(uri_b)
    ran_here = tr_b.trial_runs(tr_b.experiment_id("carried-parts", create=False))
    assert sorted(r.data.tags[TAG_TRIAL] for r in ran_here) == ["1", "1"]  # trial 0 was not run again
    assert main(run) == 0  # everything is done: nothing runs, nothing is written twice
    assert len(tr_b.trial_runs(tr_b.experiment_id("carried-parts", create=False))) == 2

    assert _report(sweep_file, tmp_path / "b-report", [committed], uri_b) == 0
    assert "4 FINISHED trials: 2 from the store, 2 from --trials-csv" in capsys.readouterr().out
    both = pd.read_csv(tmp_path / "b-report" / "trials.csv", dtype=str).set_index("key")
    mine = pd.read_csv(committed, dtype=str).set_index("key")
    pd.testing.assert_frame_equal(both.loc[mine.index], mine)  # A's trials exactly as committed
