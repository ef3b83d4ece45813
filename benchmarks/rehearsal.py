"""A cluster rehearsal on one machine: a sweep file on a head and two worker nodes, stopped and resumed.

    python -m benchmarks.rehearsal sweeps/atari_paper.yaml [--seconds 180] [--rounds 2]

Starts a Ray cluster as an operator starts one (``ray start --head --num-cpus 0`` and two one-CPU
``ray start --address`` worker nodes, each with its own temp dir, on 127.0.0.1; ``benchmarks.servers``),
then runs ``sweep run FILE --address`` against it ``--rounds`` times, each for ``--seconds`` and ended
by SIGTERM, as an operator stops a sweep.  Each round after the first is a resume.  It prints, per round,
the driver's exit code, and every trial run the store holds: its key, attempt, status and the node its
worker ran on (read off the node's processes while the run was RUNNING).  The store is SQLite in a temp
dir unless ``--tracking-uri`` is given.  Every process it started is stopped by PID at the end.
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import sweep  # noqa: F401  (before MLflow: telemetry off)
from benchmarks.servers import RayNode, free_port, kill_session

REPO = Path(__file__).resolve().parents[1]


def _env() -> dict[str, str]:
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    env.pop("RAY_ADDRESS", None)
    env["RAY_USAGE_STATS_ENABLED"] = "0"
    return env


def _runs(uri: str, name: str):
    from sweep.tracking import Tracking

    tracking = Tracking(uri)
    exp = tracking.experiment_id(name, create=False)
    return [] if exp is None else tracking.trial_runs(exp)


def _node_of(pid: int, workers: list[RayNode]) -> str | None:
    return next((f"node{i + 1}" for i, n in enumerate(workers) if pid in n.pids()), None)


def rehearse(sweep_file: Path, seconds: float, rounds: int, uri: str | None) -> int:
    from sweep.spec import load_spec
    from sweep.tracking import TAG_ATTEMPT, TAG_KEY, TAG_WORKER

    sweep_file = sweep_file.resolve()  # the driver runs in the temp dir
    name = load_spec(sweep_file).name
    root = Path(tempfile.mkdtemp(prefix="hs-rh-", dir="/tmp"))  # short: Ray's socket paths
    uri = uri or f"sqlite:///{root / 'mlflow.db'}"
    nodes: list[RayNode] = []
    node_of_run: dict[str, str] = {}
    try:
        port = free_port()
        common = ["--node-ip-address=127.0.0.1", "--disable-usage-stats", "--include-log-monitor=false"]
        head = ["--head", f"--port={port}", "--num-cpus=0", "--include-dashboard=false", f"--temp-dir={root / 'head'}"]
        nodes.append(RayNode([*head, *common], _env()))
        for i in (1, 2):
            args = [f"--address=127.0.0.1:{port}", "--num-cpus=1", f"--temp-dir={root / f'node{i}'}", *common]
            nodes.append(RayNode(args, _env()))
        workers = nodes[1:]
        print(f"cluster: head 127.0.0.1:{port} (0 CPUs), node1 and node2 (1 CPU each); store {uri}", flush=True)
        cmd = [sys.executable, "-m", "sweep.cli", "run", str(sweep_file), "--address", f"127.0.0.1:{port}",
               "--tracking-uri", uri]  # fmt: skip
        for round_ in range(1, rounds + 1):
            driver = subprocess.Popen(cmd, env=_env(), cwd=root, start_new_session=True, stdout=subprocess.PIPE,
                                      stderr=subprocess.STDOUT, text=True)  # fmt: skip
            try:
                deadline = time.monotonic() + seconds
                while time.monotonic() < deadline and driver.poll() is None:
                    for run in _runs(uri, name):
                        if run.info.status == "RUNNING" and run.info.run_id not in node_of_run:
                            pid = int(run.data.tags.get(TAG_WORKER, ":0").rpartition(":")[2])
                            node = _node_of(pid, workers)
                            if node is not None:
                                node_of_run[run.info.run_id] = node
                    time.sleep(2)
                stopped = driver.poll() is None
                if stopped:
                    driver.send_signal(signal.SIGTERM)
                out, _ = driver.communicate(timeout=300)
            finally:
                kill_session(driver.pid)
            how = f"after SIGTERM at {seconds:.0f} s" if stopped else "by itself"
            print(f"\n## round {round_}: the driver exited {how}, exit code {driver.returncode}", flush=True)
            print("\n".join(out.strip().splitlines()[-4:]))
            print("\n| trial key | attempt | status | node |\n| --- | --- | --- | --- |")
            for run in sorted(_runs(uri, name), key=lambda r: (r.data.tags[TAG_KEY], r.info.start_time)):
                node = node_of_run.get(run.info.run_id, "?")
                print(
                    f"| {run.data.tags[TAG_KEY]} | {run.data.tags.get(TAG_ATTEMPT, '?')} | {run.info.status} | {node} |"
                )
        return 0
    finally:
        for node in reversed(nodes):
            node.kill()
        shutil.rmtree(root, ignore_errors=True)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sweep_file", type=Path)
    ap.add_argument("--seconds", type=float, default=180.0, help="how long each round runs before its SIGTERM")
    ap.add_argument("--rounds", type=int, default=2, help="runs of the sweep; each after the first resumes")
    ap.add_argument("--tracking-uri", default=None, help="the store (default: SQLite in a temp dir)")
    args = ap.parse_args(argv)
    if not args.sweep_file.is_file():
        print(f"rehearsal: error: sweep_file: no such file: {args.sweep_file}", file=sys.stderr)
        return 2
    if args.seconds <= 0 or args.rounds < 1:
        print("rehearsal: error: --seconds must be > 0 and --rounds >= 1", file=sys.stderr)
        return 2
    return rehearse(args.sweep_file, args.seconds, args.rounds, args.tracking_uri)


if __name__ == "__main__":
    sys.exit(main())
