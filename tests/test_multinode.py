"""A Ray cluster of several nodes on this machine, started as an operator starts one: ``ray start --head
--num-cpus 0`` and two ``ray start --address`` worker nodes, each with its own temp dir, on 127.0.0.1.
A sweep runs on it with ``sweep run --address``, and one worker node is lost mid-sweep: its raylet
and every worker process on it SIGKILLed at once, as when a machine loses power.

Opt-in (``python -m pytest -n 0 -m multinode``).  Each ``ray start`` runs in a session of its own, so a
node's processes are exactly that session's: the node is killed, and every process is stopped at
the end, by those PIDs, never by name.
"""

from __future__ import annotations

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

from benchmarks.servers import RayNode, free_port, kill_session, session_pids

pytestmark = pytest.mark.multinode

REPO = Path(__file__).resolve().parents[1]

# alpha = 0: every episode runs to the cap, so a trial takes seconds and is still running when its
# node is killed; the numbers do not depend on the learner's tuning.
SWEEP = """\
name: lose-a-node
seed: 5
env: {id: MountainCar-v0, max_episode_steps: 5000}
features: {kind: tiles, tilings: 10, bins: 9}
hashing: [standard, tug_of_war]
m: [50, 200, 400]
alpha: 0.0
episodes: 300
eval_episodes: 2
trials: 1
max_retries: 2
"""


def _env(**extra: str) -> dict[str, str]:
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""), **extra)
    env.pop("RAY_ADDRESS", None)
    env["RAY_USAGE_STATS_ENABLED"] = "0"
    # A dead node is declared dead after 3 missed health checks 0.5 s apart (the default is 5 of 3 s).
    env["RAY_health_check_period_ms"] = "500"
    env["RAY_health_check_failure_threshold"] = "3"
    return env


@pytest.fixture
def cluster() -> Iterator[tuple[str, list[RayNode], Path]]:
    root = Path(tempfile.mkdtemp(prefix="hs-mn-", dir="/tmp"))  # short: Ray's socket paths
    nodes: list[RayNode] = []
    try:
        port = free_port()
        common = ["--node-ip-address=127.0.0.1", "--disable-usage-stats", "--include-log-monitor=false"]
        head = ["--head", f"--port={port}", "--num-cpus=0", "--include-dashboard=false", f"--temp-dir={root / 'head'}"]
        nodes.append(RayNode([*head, *common], _env()))
        address = f"127.0.0.1:{port}"
        for i in (1, 2):
            args = [f"--address={address}", "--num-cpus=1", f"--temp-dir={root / f'node{i}'}", *common]
            nodes.append(RayNode(args, _env()))
        yield address, nodes, root
    finally:
        for node in reversed(nodes):
            node.kill()
        shutil.rmtree(root, ignore_errors=True)


def _store(uri: str):
    from sweep.tracking import Tracking

    tr = Tracking(uri)
    exp = tr.experiment_id("lose-a-node", create=False)
    return [] if exp is None else tr.trial_runs(exp)


def test_a_worker_node_lost_mid_sweep_costs_no_trial_and_duplicates_none(cluster, tmp_path):
    from sweep.spec import parse_spec
    from sweep.tracking import TAG_ERROR, TAG_KEY, TAG_WORKER

    address, nodes, _ = cluster
    head, workers = nodes[0], nodes[1:]
    spec = parse_spec(SWEEP)
    sweep_file = tmp_path / "lose-a-node.yaml"
    sweep_file.write_text(SWEEP)
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"  # every node is on this machine: one SQLite file serves them
    cmd = [sys.executable, "-m", "sweep.cli", "run", str(sweep_file), "--address", address, "--tracking-uri", uri]
    driver = subprocess.Popen(cmd, env=_env(), cwd=tmp_path, start_new_session=True, stdout=subprocess.PIPE,
                              stderr=subprocess.STDOUT, text=True)  # fmt: skip
    killed: set[int] = set()
    lost_keys: set[str] = set()
    try:
        deadline = time.monotonic() + 900
        # Wait until a trial has finished and another is running on a worker node, then kill that node.
        while not killed:
            assert driver.poll() is None, driver.stdout.read()
            assert time.monotonic() < deadline, "no trial was seen running on a worker node after one finished"
            runs = _store(uri)
            if any(r.info.status == "FINISHED" for r in runs):
                for r in runs:
                    if r.info.status != "RUNNING":
                        continue
                    pid = int(r.data.tags[TAG_WORKER].rpartition(":")[2])
                    node = next((n for n in workers if pid in n.pids()), None)
                    if node is not None:
                        lost_keys = {x.data.tags[TAG_KEY] for x in runs if x.info.status == "RUNNING"
                                     and int(x.data.tags[TAG_WORKER].rpartition(":")[2]) in node.pids()}  # fmt: skip
                        killed = node.kill()  # its raylet and its workers, at once
                        break
            time.sleep(0.5)
        out, _ = driver.communicate(timeout=1200)
    finally:
        kill_session(driver.pid)
    assert driver.returncode == 0, out
    assert not (set(session_pids(head.sid)) & killed)  # only the one node was touched

    runs = _store(uri)
    per_key = Counter(r.data.tags[TAG_KEY] for r in runs if r.info.status == "FINISHED")
    assert per_key == Counter({t.key: 1 for t in spec.trials})  # every key FINISHED exactly once
    assert not [r for r in runs if r.info.status == "RUNNING"]
    for key in lost_keys:  # the lost node's trials ran again, on the node that was left
        attempts = [r for r in runs if r.data.tags[TAG_KEY] == key]
        lost = [r for r in attempts if r.info.status == "FAILED"]
        done = [r for r in attempts if r.info.status == "FINISHED"]
        assert lost and all("attempt lost" in r.data.tags[TAG_ERROR] for r in lost), key
        assert int(done[0].data.tags[TAG_WORKER].rpartition(":")[2]) not in killed, key
