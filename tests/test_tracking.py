"""sweep.tracking against real SQLite MLflow stores: the schema's params, old runs, store creation."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

from mlflow.entities import Param

from sweep.tracking import TAG_KEY, TAG_ROLE, Tracking, trial_params

SWEEP = textwrap.dedent(
    """\
    name: legacy
    env: {id: MountainCar-v0}
    hashing: standard
    m: 50
    alpha: 0.5
    episodes: 2
    eval_episodes: 0
    """
)


def _plant_finished(tracking: Tracking, exp: str, key: str, params: dict[str, str]) -> str:
    """A FINISHED trial run with exactly ``params``, as an older version of the package logged it."""
    run = tracking.client.create_run(exp, tags={TAG_ROLE: "trial", TAG_KEY: key, "outcome": "completed"})
    tracking.client.log_batch(run.info.run_id, params=[Param(k, v) for k, v in params.items()])
    tracking.log_files(run.info.run_id, {"curve.csv": "episode,return,length\n", "config.json": "{}"})
    tracking.client.set_terminated(run.info.run_id, "FINISHED")
    return run.info.run_id


def test_a_run_recorded_before_trace_threshold_existed_reads_as_the_old_cut_off(make_sweep_store):
    _, tracking, spec, exp, _ = make_sweep_store("legacy-read", SWEEP)
    trial = spec.trials[0]
    params = trial_params(trial.config, spec.feature_kind)
    assert params["trace_threshold"] == "0.0"
    old = {k: v for k, v in params.items() if k != "trace_threshold"}
    _plant_finished(tracking, exp, trial.key, old)
    (run,) = tracking.trial_runs(exp)
    assert run.data.params["trace_threshold"] == "0.01"
    # A run that has the param keeps its own value.
    _plant_finished(tracking, exp, trial.key + "x", params)
    assert [r.data.params["trace_threshold"] for r in tracking.trial_runs(exp)] == ["0.01", "0.0"]


def test_resuming_an_old_sweep_under_exact_traces_is_refused(make_sweep_store, tmp_path, ray_local, capsys):
    """Old FINISHED runs dropped traces below 0.01; the file now asks for exact traces: exit 2, naming it.

    With ``trace_threshold: 0.01`` in the file the same store resumes (the trial is already done).  In this
    process (``sweep.cli.main``), on the session's Ray: what is tested is the resume check, not start-up.
    """
    from sweep.cli import main

    uri, tracking, spec, exp, _ = make_sweep_store("legacy-resume", SWEEP)
    trial = spec.trials[0]
    old = {k: v for k, v in trial_params(trial.config, spec.feature_kind).items() if k != "trace_threshold"}
    _plant_finished(tracking, exp, trial.key, old)
    f = tmp_path / "sweep.yaml"
    f.write_text(SWEEP)
    cmd = ["run", str(f), "--tracking-uri", uri]
    assert main(cmd) == 2
    assert "trace_threshold was 0.01" in capsys.readouterr().err
    f.write_text(SWEEP + "trace_threshold: 0.01\n")
    assert main(cmd) == 0
    printed = capsys.readouterr()
    assert "1 already FINISHED, 0 to run" in printed.err + printed.out


_RACER = textwrap.dedent(
    """\
    import sys, time
    from pathlib import Path
    from sweep.spec import parse_spec
    from sweep.tracking import Tracking

    spec = parse_spec(sys.argv[3])
    go = Path(sys.argv[2])
    Path(sys.argv[4]).touch()  # ready: imports done
    while not go.exists():  # every process has imported MLflow: start together
        time.sleep(0.001)
    t = Tracking(sys.argv[1])
    t.prepare()
    print(t.parent_run(t.experiment_id(spec.name), spec))
    """
)


def test_drivers_starting_together_on_a_fresh_sqlite_store_share_one_store_and_one_parent_run(tmp_path):
    """Three real processes create the same new database at once.  Unlocked, MLflow's migrations crash
    each other (``table _alembic_tmp_metrics already exists``, ``duplicate column name: step``)."""
    from pathlib import Path

    repo = Path(__file__).resolve().parents[1]
    db = tmp_path / "store" / "mlflow.db"
    go = tmp_path / "go"
    racer = tmp_path / "racer.py"
    racer.write_text(_RACER)
    procs = [
        subprocess.Popen(
            [sys.executable, str(racer), f"sqlite:///{db}", str(go), SWEEP, str(tmp_path / f"ready{i}")],
            env={**os.environ, "PYTHONPATH": str(repo)},
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for i in range(3)
    ]
    import time

    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not all((tmp_path / f"ready{i}").exists() for i in range(3)):
        if any(p.poll() is not None for p in procs):
            break
        time.sleep(0.05)
    go.touch()
    outs = [p.communicate(timeout=300) for p in procs]
    assert [p.returncode for p in procs] == [0, 0, 0], [err[-1500:] for _, err in outs]
    parents = {out.strip() for out, _ in outs}
    assert len(parents) == 1
    tracking = Tracking(f"sqlite:///{db}")
    (exp,) = [e for e in tracking.client.search_experiments() if e.name == "legacy"]
    assert [r.info.run_id for r in tracking.search(exp.experiment_id, f"tags.`{TAG_ROLE}` = 'parent'")] == list(parents)


def test_editing_a_scalar_alpha_under_the_same_name_is_a_conflict(make_sweep_store):
    """alpha is in the key, so a new alpha makes new keys: the stored cell it replaced is what conflicts."""
    from sweep.spec import parse_spec
    from sweep.tracking import resume_conflicts

    _, tracking, spec, exp, _ = make_sweep_store("scalar-alpha", SWEEP)
    t = spec.trials[0]
    run = tracking.client.create_run(exp, tags={TAG_ROLE: "trial", TAG_KEY: t.key, "sweep.cell": t.cell})
    tracking.client.log_batch(
        run.info.run_id, params=[Param(k, v) for k, v in trial_params(t.config, spec.feature_kind).items()]
    )
    tracking.client.set_terminated(run.info.run_id, "FINISHED")
    runs = tracking.trial_runs(exp)
    assert resume_conflicts(spec, runs) == []
    grown = parse_spec(SWEEP.replace("m: 50", "m: [50, 100]") + "trials: 2\n")
    assert resume_conflicts(grown, runs) == []
    (why,) = resume_conflicts(parse_spec(SWEEP.replace("alpha: 0.5", "alpha: 0.2")), runs)
    assert "alpha=0.5" in why and "no longer has that grid cell" in why
    (why,) = resume_conflicts(parse_spec(SWEEP.replace("episodes: 2", "episodes: 3")), runs)
    assert "episodes was 2, the file now gives 3" in why


def test_run_names_lead_with_what_varies_and_the_experiment_opens_on_training_runs(make_sweep_store):
    from sweep.spec import parse_spec
    from sweep.tracking import EXPERIMENT_KIND, TAG_EXPERIMENT_KIND

    spec = parse_spec(
        SWEEP.replace("hashing: standard", "hashing: [standard, tug_of_war]").replace("m: 50", "m: [50, 200]")
        + "trials: 2\n"
    )
    assert [t.name for t in spec.trials][:2] == ["standard m=50 #0", "standard m=50 #1"]
    assert spec.trials[-1].name == "tug_of_war m=200 #1"
    assert len({t.name for t in spec.trials}) == len(spec.trials)
    _, tracking, _, exp, _ = make_sweep_store("names", SWEEP)
    assert tracking.client.get_experiment(exp).tags[TAG_EXPERIMENT_KIND] == EXPERIMENT_KIND
    run_id = tracking.start_trial(exp, "", spec.name, spec.trials[-1], 1, spec.feature_kind)
    run = tracking.client.get_run(run_id)
    assert run.info.run_name == "tug_of_war m=200 #1" and run.data.tags[TAG_KEY] == spec.trials[-1].key


def test_a_wal_store_commits_without_fsync_and_other_sqlite_files_keep_full(tmp_path):
    """synchronous=NORMAL (1) on the sweep's WAL store, whose commits then skip the fsync; a plain
    SQLite file opened through SQLAlchemy in the same process keeps SQLite's default FULL (2)."""
    import sqlalchemy

    tr = Tracking(f"sqlite:///{tmp_path / 'mlflow.db'}")
    tr.prepare()
    tr.client.search_experiments(max_results=1)  # MLflow's pooled connections predate WAL
    with tr.client._tracking_client.store.engine.connect() as con:
        assert con.exec_driver_sql("PRAGMA journal_mode").scalar() == "wal"
        assert con.exec_driver_sql("PRAGMA synchronous").scalar() == 1
    other = sqlalchemy.create_engine(f"sqlite:///{tmp_path / 'other.db'}")
    with other.connect() as con:
        assert con.exec_driver_sql("PRAGMA journal_mode").scalar() == "delete"
        assert con.exec_driver_sql("PRAGMA synchronous").scalar() == 2


def test_a_curve_in_a_local_artifact_folder_is_read_in_place_and_any_other_through_the_store(
    make_sweep_store, tmp_path
):
    """``read_curve`` with the run's artifact URI reads a ``file:`` folder's curve.csv where it is (no lookup, no
    copy); a server's or a cloud store's URI, or none, goes through the store.  Both give the same columns."""
    from sweep.tracking import local_artifact_dir
    from tests.planted import figure2_result

    _, tracking, spec, exp, parent = make_sweep_store("read-curve", SWEEP)
    trial = spec.trials[0]
    run_id = tracking.start_trial(exp, parent, spec.name, trial, 1, spec.feature_kind)
    tracking.finish_trial(run_id, spec.name, trial, figure2_result(trial.config, 150.0), 1, spec.feature_kind)
    uri = tracking.client.get_run(run_id).info.artifact_uri
    assert uri.startswith("file://") and local_artifact_dir(uri) == Path(uri.removeprefix("file://"))
    through_store = tracking.read_curve(run_id)
    assert through_store["length"] and tracking.read_curve(run_id, uri) == through_store
    # In place: a folder given as the URI is what is read, not the store's copy of the run's file.
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (elsewhere / "curve.csv").write_text("episode,return,length\n0,-7.0,7\n")
    expected = {"episode": [0], "return": [-7.0], "length": [7]}
    assert tracking.read_curve(run_id, elsewhere.as_uri()) == tracking.read_curve(run_id, str(elsewhere)) == expected
    for remote in ("mlflow-artifacts:/1/abc/artifacts", "s3://bucket/1/abc/artifacts", "file://host/x", "", None):
        assert local_artifact_dir(remote) is None
        if remote is not None and remote.startswith("mlflow"):
            assert tracking.read_curve(run_id, remote) == through_store  # through the store: the run's own file
