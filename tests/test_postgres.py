"""The cluster's tracking path on this machine: a real PostgreSQL, a real ``mlflow server`` on it with
MLflow's basic-auth app and served artifacts (127.0.0.1, a free port), and real ``sweep run`` /
``sweep report`` processes that authenticate from their environment.

Opt-in (``python -m pytest -n 0 -m postgres``): it needs PostgreSQL's binaries and ``pip install -e
'.[postgres]'``, and starting the server takes minutes on a loaded 2-core machine.  Every process is
stopped by the PID (or session) this module started.
"""

from __future__ import annotations

import contextlib
import csv
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections import Counter
from collections.abc import Iterator
from pathlib import Path

import pytest

from benchmarks.servers import (
    RayNode,
    create_user,
    free_port,
    kill_session,
    postgres_bin,
    start_mlflow_server,
    start_postgres,
)

pytestmark = pytest.mark.postgres

REPO = Path(__file__).resolve().parents[1]

# alpha = 0: nothing is learned, so every episode runs to the cap: long enough (seconds a trial) for the
# driver to be killed part-way, with numbers that do not depend on the learner's tuning.
SWEEP = """\
name: pg-auth
seed: 11
env: {id: MountainCar-v0, max_episode_steps: 5000}
features: {kind: tiles, tilings: 10, bins: 9}
hashing: [standard, tug_of_war]
m: [50, 200]
alpha: 0.0
episodes: 600
eval_episodes: 2
trials: 1
"""
KEYS = {
    f"env_id=MountainCar-v0,hashing={h},m={m},alpha=0.0,trial=0" for h in ("standard", "tug_of_war") for m in (50, 200)
}


class Served:
    def __init__(self, uri: str, users: dict[str, str]) -> None:
        self.uri = uri
        self.users = users

    def env(self, user: str | None, **extra: str) -> dict[str, str]:
        """A client's environment: this repository on the path, and ``user``'s credentials (none for None)."""
        env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""), **extra)
        for key in ("RAY_ADDRESS", "MLFLOW_TRACKING_URI", "MLFLOW_TRACKING_USERNAME", "MLFLOW_TRACKING_PASSWORD"):
            env.pop(key, None)
        env["RAY_USAGE_STATS_ENABLED"] = "0"
        if user is not None:
            env.update(MLFLOW_TRACKING_USERNAME=user, MLFLOW_TRACKING_PASSWORD=self.users[user])
        return env


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Served]:
    if postgres_bin() is None:
        pytest.skip("PostgreSQL's binaries are not installed")
    pytest.importorskip("psycopg2", reason="pip install -e '.[postgres]'")
    pg = start_postgres(("mlflow", "mlflow_auth"))
    server = None
    try:
        server = start_mlflow_server(
            pg.uri("mlflow"), tmp_path_factory.mktemp("mlflow-server"), auth_db_uri=pg.uri("mlflow_auth"), workers=2
        )
        # `sweep` runs the sweeps; `reader` is another user of the same server, with the default READ.
        users = {name: create_user(server, name) for name in ("sweep", "reader")}
        yield Served(server.uri, users)
    finally:
        if server is not None:
            server.stop()
        pg.stop()


@pytest.fixture
def ray_head(served) -> Iterator[str]:
    """A one-CPU Ray node (``ray start --head``) that both drivers join: trials run one at a time,
    and the drivers do not each pay a Ray start-up.  It is started as ``cluster.yaml`` starts a
    node, with the ``sweep`` user's credentials in its environment, which its actors inherit."""
    root = Path(tempfile.mkdtemp(prefix="hs-", dir="/tmp"))  # short: Ray's socket paths
    port = free_port()
    args = ["--head", f"--port={port}", "--num-cpus=1", "--include-dashboard=false", "--node-ip-address=127.0.0.1",
            f"--temp-dir={root / 'ray'}", "--disable-usage-stats", "--include-log-monitor=false"]  # fmt: skip
    node = RayNode(args, served.env("sweep"))
    try:
        yield f"127.0.0.1:{port}"
    finally:
        node.kill()
        shutil.rmtree(root, ignore_errors=True)


def _sweep(*args: str) -> list[str]:
    return [sys.executable, "-m", "sweep.cli", *args]


@contextlib.contextmanager
def _client(served: Served, user: str) -> Iterator:
    """An MlflowClient of the server that authenticates as ``user`` (from the environment, as any client)."""
    from mlflow import MlflowClient

    saved = {k: os.environ.get(k) for k in ("MLFLOW_TRACKING_USERNAME", "MLFLOW_TRACKING_PASSWORD")}
    os.environ.update(MLFLOW_TRACKING_USERNAME=user, MLFLOW_TRACKING_PASSWORD=served.users[user])
    try:
        yield MlflowClient(served.uri)
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _runs(served: Served, user: str = "sweep") -> list:
    """The sweep's trial runs, read through the server as ``user``."""
    from sweep.tracking import TAG_ROLE

    with _client(served, user) as client:
        exp = client.get_experiment_by_name("pg-auth")
        if exp is None:
            return []
        return client.search_runs([exp.experiment_id], f"tags.`{TAG_ROLE}` = 'trial'", max_results=1000)


def _finished(served: Served) -> Counter:
    from sweep.tracking import TAG_KEY

    return Counter(r.data.tags[TAG_KEY] for r in _runs(served) if r.info.status == "FINISHED")


def test_without_credentials_the_server_refuses_the_sweep_and_the_report(served, tmp_path):
    sweep_file = tmp_path / "pg-auth.yaml"
    sweep_file.write_text(SWEEP)
    env = served.env(None)
    for cmd in (
        _sweep("run", str(sweep_file), "--tracking-uri", served.uri),
        _sweep("report", "pg-auth", "--tracking-uri", served.uri, "--out", str(tmp_path / "report")),
    ):
        p = subprocess.run(cmd, env=env, cwd=tmp_path, capture_output=True, text=True, timeout=600)
        assert p.returncode != 0, p.stdout + p.stderr
        assert "401" in p.stderr or "not authenticated" in p.stderr.lower(), p.stderr
    assert not (tmp_path / "report").exists()
    wrong = dict(env, MLFLOW_TRACKING_USERNAME="sweep", MLFLOW_TRACKING_PASSWORD="not-the-password")
    p = subprocess.run(_sweep("run", str(sweep_file), "--tracking-uri", served.uri), env=wrong, cwd=tmp_path,
                       capture_output=True, text=True, timeout=600)  # fmt: skip
    assert p.returncode != 0 and ("401" in p.stderr or "not authenticated" in p.stderr.lower()), p.stderr


def test_a_sweep_on_postgres_resumes_exactly_once_after_a_sigkilled_driver_and_reports_from_outside(
    served, tmp_path, ray_head
):
    """The driver is SIGKILLed after its first FINISHED trial, as a lost laptop would be.  The rerun
    marks what it left RUNNING as FAILED, runs only the rest,
    and every trial key ends with exactly one FINISHED run.  ``sweep report`` then reads it, as
    another process, through the server.  Another user of the server can read the runs but cannot
    plant one in the sweep's experiment: resume would skip a trial that has a FINISHED run."""
    from mlflow.exceptions import MlflowException

    from sweep.tracking import TAG_ERROR, TAG_KEY

    sweep_file = tmp_path / "pg-auth.yaml"
    sweep_file.write_text(SWEEP)
    env = served.env("sweep")
    cmd = _sweep("run", str(sweep_file), "--tracking-uri", served.uri, "--address", ray_head)
    proc = subprocess.Popen(cmd, env=env, cwd=tmp_path, start_new_session=True, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)  # fmt: skip
    try:
        deadline = time.monotonic() + 900
        # killed once a trial has FINISHED and another is RUNNING: between two trials (a loaded machine
        # may leave one waiting) the kill would test nothing mid-sweep
        while sum(_finished(served).values()) < 1 or not any(r.info.status == "RUNNING" for r in _runs(served)):
            assert proc.poll() is None, proc.stdout.read()
            assert time.monotonic() < deadline, "the driver finished no trial in time"
            time.sleep(1.0)
    finally:
        kill_session(proc.pid)  # the driver, with no clean-up at all; Ray then kills the actors it owned
        proc.wait(timeout=60)
    done_before = sum(_finished(served).values())
    assert 1 <= done_before < len(KEYS)
    left_running = {r.info.run_id for r in _runs(served) if r.info.status == "RUNNING"}
    assert left_running, "the killed driver left no trial RUNNING: it was not killed mid-sweep"

    p = subprocess.run(cmd, env=env, cwd=tmp_path, capture_output=True, text=True, timeout=1200)
    assert p.returncode == 0, p.stdout + p.stderr
    assert f"{done_before} already FINISHED" in p.stdout + p.stderr
    assert _finished(served) == Counter({k: 1 for k in KEYS})
    runs = _runs(served)
    assert not [r for r in runs if r.info.status == "RUNNING"]
    lost = [r for r in runs if r.info.run_id in left_running]
    assert lost and all(r.info.status == "FAILED" and "attempt lost" in r.data.tags[TAG_ERROR] for r in lost)

    out = tmp_path / "report"
    report = _sweep("report", "pg-auth", "--tracking-uri", served.uri, "--out", str(out))
    p = subprocess.run(report, env=served.env("sweep"), cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stdout + p.stderr
    with open(out / "trials.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert {row["key"] for row in rows} == KEYS and len(rows) == len(KEYS)
    finished = {r.data.tags[TAG_KEY]: r for r in runs if r.info.status == "FINISHED"}
    for row in rows:  # the report's numbers are the store's
        assert float(row["final_score"]) == pytest.approx(finished[row["key"]].data.metrics["final_score"])

    # The artifacts went through the server (served artifacts), and are there for every FINISHED run.
    with _client(served, "sweep") as client:
        for run in finished.values():
            assert run.info.artifact_uri.startswith("mlflow-artifacts:")
            assert {"curve.csv", "config.json"} <= {f.path for f in client.list_artifacts(run.info.run_id)}

    assert len(_runs(served, "reader")) == len(runs)  # READ: the team can browse the results
    with _client(served, "reader") as client:
        exp = client.get_experiment_by_name("pg-auth").experiment_id
        with pytest.raises(MlflowException, match="403|PERMISSION_DENIED|[Pp]ermission"):
            client.create_run(exp, tags={TAG_KEY: next(iter(KEYS)), "sweep.role": "trial"})
    assert _finished(served) == Counter({k: 1 for k in KEYS})
