"""sweep.tracking against real SQLite MLflow stores: the schema's params, old runs, store creation."""

from __future__ import annotations

import subprocess
import sys
import textwrap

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


def test_resuming_an_old_sweep_under_exact_traces_is_refused(make_sweep_store, tmp_path):
    """Old FINISHED runs dropped traces below 0.01; the file now asks for exact traces: exit 2, naming it.

    With ``trace_threshold: 0.01`` in the file the same store resumes (the trial is already done).
    """
    uri, tracking, spec, exp, _ = make_sweep_store("legacy-resume", SWEEP)
    trial = spec.trials[0]
    old = {k: v for k, v in trial_params(trial.config, spec.feature_kind).items() if k != "trace_threshold"}
    _plant_finished(tracking, exp, trial.key, old)
    f = tmp_path / "sweep.yaml"
    f.write_text(SWEEP)
    cmd = [sys.executable, "-m", "sweep.cli", "run", str(f), "--tracking-uri", uri]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert p.returncode == 2, p.stderr
    assert "trace_threshold was 0.01" in p.stderr
    f.write_text(SWEEP + "trace_threshold: 0.01\n")
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    assert "1 already FINISHED, 0 to run" in p.stderr + p.stdout
