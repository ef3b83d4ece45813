"""The sweep service end to end, on a real local Ray (2 CPUs) and a real SQLite MLflow store.

Nothing is mocked: trials run ``agents.trial.run_trial`` in Ray actors that log to MLflow; worker
processes and drivers are killed with real signals.
"""

from __future__ import annotations

import csv
import io
import json
import os
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import pytest

from sweep.driver import ConflictError, Driver
from sweep.spec import load_spec, parse_spec
from sweep.tracking import TAG_ERROR, TAG_KEY, TAG_PARENT, Tracking

REPO = Path(__file__).resolve().parents[1]

SMALL = """\
name: {name}
seed: 7
env: {{id: MountainCar-v0, max_episode_steps: 2000}}
features: {{kind: tiles, tilings: 10, bins: 9}}
hashing: [standard, tug_of_war]
m: [50, 200]
alpha: 0.5
lambda: 0.9
episodes: 20
eval_episodes: 3
trials: {trials}
"""

# alpha = 0: nothing is learned, so every episode runs to the 5,000-step cap and each trial takes
# ~2 s, long enough to be killed part-way, with numbers that do not depend on the learner's tuning.
LONG = """\
name: {name}
seed: 11
env: {{id: MountainCar-v0, max_episode_steps: 5000}}
features: {{kind: tiles, tilings: 10, bins: 9}}
hashing: [standard, tug_of_war]
m: [50, 200]
alpha: 0.0
episodes: 400
eval_episodes: 2
trials: 1
max_retries: 2
"""

PARAMS = {
    "env_id", "hashing", "m", "alpha", "lambda", "gamma", "epsilon", "episodes", "eval_episodes", "seed",
    "hash_seed", "features", "tilings", "bins", "low", "high", "version",
}  # fmt: skip


def _run(spec, uri, **kw):
    return Driver(spec, uri, out=io.StringIO(), summary_out=io.StringIO(), **kw).run()


def _trial_runs(uri, name):
    tr = Tracking(uri)
    exp = tr.experiment_id(name, create=False)
    return [] if exp is None else tr.trial_runs(exp)


def _finished_per_key(uri, name) -> Counter:
    return Counter(r.data.tags[TAG_KEY] for r in _trial_runs(uri, name) if r.info.status == "FINISHED")


def _assert_exactly_once(uri, spec):
    per_key = _finished_per_key(uri, spec.name)
    assert per_key == Counter({t.key: 1 for t in spec.trials})
    assert not [r for r in _trial_runs(uri, spec.name) if r.info.status == "RUNNING"]


def _second_store(tmp_path, template) -> str:
    import shutil

    db = tmp_path / "second" / "mlflow.db"
    db.parent.mkdir()
    shutil.copy(template, db)
    return f"sqlite:///{db}"


def test_small_sweep_end_to_end_then_rerun_adds_nothing(ray_local, tracking_uri, tmp_path, _mlflow_template):
    spec = parse_spec(SMALL.format(name="e2e", trials=2))
    stats = _run(spec, tracking_uri)
    assert stats.exit_code == 0
    assert (stats.completed + stats.diverged, stats.failed, stats.already_done) == (8, 0, 0)

    tr = Tracking(tracking_uri)
    exp = tr.experiment_id("e2e", create=False)
    parent = tr.find_parent(exp)
    runs = tr.trial_runs(exp)
    assert len(runs) == 8 and all(r.info.status == "FINISHED" for r in runs)
    _assert_exactly_once(tracking_uri, spec)
    assert tr.client.get_run(parent).info.status == "FINISHED"
    assert {r.data.tags[TAG_PARENT] for r in runs} == {parent}
    assert {r.data.tags["sweep.name"] for r in runs} == {"e2e"}
    assert {r.data.tags["outcome"] for r in runs} <= {"completed", "diverged"}
    assert all(PARAMS <= set(r.data.params) for r in runs)
    assert len({r.data.params["hash_seed"] for r in runs}) == 8
    assert len({r.data.params["seed"] for r in runs}) == 8
    want = {t.key: str(t.config.hash_seed) for t in spec.trials}
    assert {r.data.tags[TAG_KEY]: r.data.params["hash_seed"] for r in runs} == want

    for r in runs:
        n = int(r.data.metrics["episodes_run"])
        history = tr.client.get_metric_history(r.info.run_id, "episode_return")
        lengths = tr.client.get_metric_history(r.info.run_id, "episode_length")
        assert sorted(m.step for m in history) == list(range(n))
        assert sorted(m.step for m in lengths) == list(range(n))
        local = tr.client.download_artifacts(r.info.run_id, "curve.csv", str(tmp_path / r.info.run_id))
        rows = list(csv.DictReader(open(local)))
        assert len(rows) == n
        by_step = {m.step: m.value for m in history}
        assert [float(row["return"]) for row in rows] == [by_step[i] for i in range(n)]
        if n:
            returns = [float(row["return"]) for row in rows][-500:]
            assert r.data.metrics["final_score"] == pytest.approx(sum(returns) / len(returns))
        cfg = json.loads(open(tr.client.download_artifacts(r.info.run_id, "config.json", str(tmp_path))).read())
        assert cfg["trial_key"] == r.data.tags[TAG_KEY]
        assert r.data.metrics["steps_per_second"] > 0
        if r.data.tags["outcome"] == "completed":
            assert {"eval_return_mean", "eval_length_mean"} <= set(r.data.metrics)

    # Rerunning the same file creates no run at all.
    again = _run(spec, tracking_uri)
    assert again.exit_code == 0 and again.already_done == 8 and again.completed + again.diverged == 0
    assert sorted(r.info.run_id for r in tr.trial_runs(exp)) == sorted(r.info.run_id for r in runs)

    # Other settings under the same keys are refused, and nothing is run.
    changed = parse_spec(SMALL.format(name="e2e", trials=2).replace("episodes: 20", "episodes: 30"))
    with pytest.raises(ConflictError, match="episodes was 20, the file now gives 30"):
        _run(changed, tracking_uri)
    assert len(tr.trial_runs(exp)) == 8

    # The same file gives the same numbers in another store.
    other = _second_store(tmp_path, _mlflow_template)
    assert _run(spec, other).exit_code == 0
    first = {r.data.tags[TAG_KEY]: (r.data.metrics.get("final_score"), r.data.metrics["steps"]) for r in runs}
    second = {r.data.tags[TAG_KEY]: (r.data.metrics.get("final_score"), r.data.metrics["steps"])
              for r in _trial_runs(other, "e2e")}  # fmt: skip
    assert first == second


def test_resume_runs_only_missing_failed_and_new_trials(ray_local, tracking_uri, write_sweep):
    path = write_sweep(SMALL.format(name="resume", trials=1))
    spec = load_spec(path)
    assert _run(spec, tracking_uri).exit_code == 0
    tr = Tracking(tracking_uri)
    runs = {r.data.tags[TAG_KEY]: r for r in _trial_runs(tracking_uri, "resume")}
    keys = [t.key for t in spec.trials]
    tr.client.set_terminated(runs[keys[0]].info.run_id, "FAILED")  # as if it had failed
    tr.client.delete_run(runs[keys[1]].info.run_id)  # as if it had never run

    grown = load_spec(write_sweep(SMALL.format(name="resume", trials=2)))
    stats = _run(grown, tracking_uri)
    assert stats.exit_code == 0
    assert stats.already_done == 2  # keys[2], keys[3]
    assert stats.completed + stats.diverged == 6  # keys[0], keys[1] and the four new trial=1 keys
    _assert_exactly_once(tracking_uri, grown)
    after = _trial_runs(tracking_uri, "resume")
    assert runs[keys[2]].info.run_id in {r.info.run_id for r in after}
    assert len(after) == 9  # the FAILED run stays, as the record of that attempt


def test_failed_and_diverged_trials(ray_local, tracking_uri, tmp_path):
    """A trial that raises gets a FAILED run with its traceback; a diverged one is a FINISHED result.

    m = 10^13 passes validation but its weight table cannot be allocated: a MemoryError at run time.
    """
    spec = parse_spec(
        """
        name: faults
        env: {id: MountainCar-v0, max_episode_steps: 1000}
        hashing: standard
        m: [50, 10000000000000]
        alpha: [0.5, 1000.0]
        episodes: 10
        eval_episodes: 2
        """
    )
    stats = _run(spec, tracking_uri)
    assert stats.exit_code == 1
    assert (stats.completed, stats.diverged, stats.failed) == (1, 1, 2)
    tr = Tracking(tracking_uri)
    runs = {r.data.tags[TAG_KEY]: r for r in _trial_runs(tracking_uri, "faults")}
    for key, r in runs.items():
        if "m=10000000000000" in key:
            assert r.info.status == "FAILED" and r.data.tags["outcome"] == "failed"
            assert "MemoryError" in r.data.tags[TAG_ERROR]
            tb = open(tr.client.download_artifacts(r.info.run_id, "traceback.txt", str(tmp_path))).read()
            assert "Traceback" in tb and "MemoryError" in tb
        else:
            assert r.info.status == "FINISHED"
    assert runs["env_id=MountainCar-v0,hashing=standard,m=50,alpha=1000.0,trial=0"].data.tags["outcome"] == "diverged"
    assert runs["env_id=MountainCar-v0,hashing=standard,m=50,alpha=0.5,trial=0"].data.tags["outcome"] == "completed"
    # Rerunning runs the failed trials again, and only those.
    again = _run(spec, tracking_uri)
    assert (again.already_done, again.failed) == (2, 2)
    assert len(_trial_runs(tracking_uri, "faults")) == 6


def test_worker_killed_mid_trial_costs_no_trial_and_duplicates_none(ray_local, tracking_uri):
    spec = parse_spec(LONG.format(name="kill-worker"))
    killed: list[str] = []

    def kill_one(driver):
        if killed:
            return
        for s in driver.slots:
            if s.info is not None and s.unit_ref is not None and s.status.get("episodes", 0) > 0:
                killed.append(s.status["key"])
                os.kill(s.info["pid"], signal.SIGKILL)
                return

    stats = _run(spec, tracking_uri, on_tick=kill_one)
    assert killed, "no trial was seen running"
    assert stats.exit_code == 0
    assert (stats.lost_workers, stats.retried) == (1, 1)
    _assert_exactly_once(tracking_uri, spec)
    attempts = [r for r in _trial_runs(tracking_uri, spec.name) if r.data.tags[TAG_KEY] == killed[0]]
    assert sorted(r.info.status for r in attempts) == ["FAILED", "FINISHED"]
    lost = next(r for r in attempts if r.info.status == "FAILED")
    assert "attempt lost" in lost.data.tags[TAG_ERROR]


def _start_driver(path: Path, uri: str, cwd: Path) -> subprocess.Popen:
    import ray

    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    address = ray.get_runtime_context().gcs_address
    cmd = [sys.executable, "-m", "sweep.cli", "run", str(path), "--address", address, "--tracking-uri", uri]
    return subprocess.Popen(cmd, cwd=cwd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _wait_for_finished(proc: subprocess.Popen, uri: str, name: str, n: int, timeout: float = 120) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        assert proc.poll() is None, proc.stdout.read()
        if sum(_finished_per_key(uri, name).values()) >= n:
            return
        time.sleep(0.3)
    raise AssertionError("the driver finished no trial in time")


def _wait_for_cpus(n: float, timeout: float = 30) -> None:
    """Wait until Ray has reclaimed the dead driver's actors."""
    import ray

    deadline = time.monotonic() + timeout
    while ray.available_resources().get("CPU", 0) < n and time.monotonic() < deadline:
        time.sleep(0.2)


def test_ctrl_c_stops_cleanly_and_leaves_resumable_state(ray_local, tracking_uri, write_sweep, tmp_path):
    path = write_sweep(LONG.format(name="interrupt"))
    spec = load_spec(path)
    proc = _start_driver(path, tracking_uri, tmp_path)
    _wait_for_finished(proc, tracking_uri, "interrupt", 1)
    proc.send_signal(signal.SIGINT)
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 130, out
    assert "resume" in out
    tr = Tracking(tracking_uri)
    exp = tr.experiment_id("interrupt", create=False)
    runs = tr.trial_runs(exp)
    assert not [r for r in runs if r.info.status == "RUNNING"]
    assert tr.client.get_run(tr.find_parent(exp)).info.status == "KILLED"
    done_before = sum(_finished_per_key(tracking_uri, "interrupt").values())
    assert 1 <= done_before < len(spec.trials)

    _wait_for_cpus(2)
    stats = _run(spec, tracking_uri)
    assert stats.exit_code == 0 and stats.already_done == done_before
    _assert_exactly_once(tracking_uri, spec)


def test_driver_killed_part_way_then_rerun_finishes_each_trial_once(ray_local, tracking_uri, write_sweep, tmp_path):
    path = write_sweep(LONG.format(name="crash"))
    spec = load_spec(path)
    proc = _start_driver(path, tracking_uri, tmp_path)
    _wait_for_finished(proc, tracking_uri, "crash", 1)
    proc.kill()  # SIGKILL: no clean-up at all
    proc.communicate(timeout=30)
    _wait_for_cpus(2)
    left_running = [r for r in _trial_runs(tracking_uri, "crash") if r.info.status == "RUNNING"]

    stats = _run(spec, tracking_uri)
    assert stats.exit_code == 0
    _assert_exactly_once(tracking_uri, spec)
    stale = {r.info.run_id for r in _trial_runs(tracking_uri, "crash") if r.info.status == "FAILED"}
    assert {r.info.run_id for r in left_running} <= stale


@pytest.mark.slow
def test_multi_node_cluster_survives_losing_a_node(tracking_uri):
    """A head with no CPUs and two 1-CPU nodes; the node running a trial is removed part-way."""
    import ray
    from ray.cluster_utils import Cluster

    if ray.is_initialized():
        ray.shutdown()
    cluster = Cluster(
        initialize_head=True,
        head_node_args={
            "num_cpus": 0,
            "include_dashboard": False,
            "_system_config": {"health_check_period_ms": 500, "health_check_failure_threshold": 3},
        },
    )
    nodes = [cluster.add_node(num_cpus=1) for _ in range(2)]
    try:
        ray.init(address=cluster.address, logging_level="WARNING", log_to_driver=False)
        cluster.wait_for_nodes()
        spec = parse_spec(LONG.format(name="multi-node").replace("m: [50, 200]", "m: [50, 200, 400]"))
        removed: list[str] = []

        def remove_busy_node(driver):
            if removed:
                return
            for s in driver.slots:
                if s.info is not None and s.unit_ref is not None and s.status.get("episodes", 0) > 0:
                    node = next(n for n in nodes if n.node_id == s.info["node"])
                    removed.append(s.status["key"])
                    cluster.remove_node(node, allow_graceful=False)
                    return

        stats = _run(spec, tracking_uri, on_tick=remove_busy_node)
        assert removed
        assert stats.exit_code == 0
        assert stats.lost_workers >= 1
        _assert_exactly_once(tracking_uri, spec)
    finally:
        ray.shutdown()
        cluster.shutdown()


def test_unreachable_address_fails_fast_and_writes_nothing(tmp_path):
    """A HOST:PORT nobody listens on: exit 1 naming it, instead of Ray's minutes of retries; no store."""
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # free once closed: nothing listens there
    sweep_file = tmp_path / "small.yaml"
    sweep_file.write_text(SMALL.format(name="unreachable", trials=1))
    db = tmp_path / "store.db"
    p = subprocess.run(
        [sys.executable, "-m", "sweep.cli", "run", str(sweep_file), "--address", f"127.0.0.1:{port}",
         "--tracking-uri", f"sqlite:///{db}"],
        capture_output=True, text=True, cwd=tmp_path, timeout=120,
    )
    assert p.returncode == 1
    assert f"nothing answers at 127.0.0.1:{port}" in p.stderr and "Traceback" not in p.stderr
    assert not db.exists()


def test_cluster_yaml_is_a_ray_cluster_config_with_placeholders_and_no_secrets():
    import yaml
    from ray.autoscaler._private.commands import _bootstrap_config

    text = (REPO / "cluster.yaml").read_text()
    config = yaml.safe_load(text)
    # What `ray up` does before it connects: fill in defaults, then validate against Ray's schema.
    prepared = _bootstrap_config(yaml.safe_load(text), no_config_cache=True)
    assert prepared["provider"]["type"] == "local"
    assert config["provider"]["head_ip"] == "HEAD_IP"
    assert all(ip.startswith("WORKER_IP") for ip in config["provider"]["worker_ips"])
    assert any("pip install" in c and "hashsarsa" in c for c in config["setup_commands"])
    head = " ".join(config["head_start_ray_commands"])
    assert "ray start --head" in head and "mlflow server" in head and "0.0.0.0" not in head
    assert "--dashboard-host=HEAD_IP" in head and "--host HEAD_IP" in head
    body = "\n".join(line.split("#")[0] for line in text.splitlines())
    assert not any(word in body.lower() for word in ("password", "secret", "token", "ssh_private_key"))
