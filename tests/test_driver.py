"""``sweep.driver`` end to end, on a real local Ray and a real SQLite MLflow store.

Nothing is mocked: trials run ``trials.trial.run_trial`` in Ray actors that log to MLflow; worker
processes and drivers are stopped with real signals.  A test that needs a Ray of its own (a head
started with ``ray start``, or the driver's embedded Ray) runs it in a session of its own and, at
the end, kills exactly the processes of that session, by PID.

Most tests share the session's 2-CPU Ray (``ray_local``) and keep the trials few and short.  The
expensive part of a driver run is starting its actors (about 2 s of CPU each, for MLflow and the
learner), so each test runs as few drivers as it can, and those of short trials use one actor.
"""

from __future__ import annotations

import contextlib
import csv
import http.server
import io
import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections import Counter
from collections.abc import Iterator
from pathlib import Path

import gymnasium
import pytest

from benchmarks.servers import free_port, kill_session, session_pids
from sweep.claims import ConflictError
from sweep.driver import Driver
from sweep.probes import TrackingUnreachable, embedded_ray_options, wait_for_tracking_server
from sweep.spec import load_spec, parse_spec
from sweep.tracking import TAG_ERROR, TAG_KEY, TAG_ONLY, TAG_PARENT, Tracking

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

# alpha = 0: nothing is learned, so every episode runs to the 5,000-step cap: 7.5M agent steps, about
# 1.5 s a trial at 5M steps/s, several of the driver's 0.5 s status polls, long enough to be stopped
# part-way, with numbers that do not depend on the learner's tuning.
LONG = """\
name: {name}
seed: 11
env: {{id: MountainCar-v0, max_episode_steps: 5000}}
features: {{kind: tiles, tilings: 10, bins: 9}}
hashing: [standard, tug_of_war]
m: [50, 200]
alpha: 0.0
episodes: 1500
eval_episodes: 2
trials: 1
max_retries: 2
"""

# One short trial: for the tests whose point is how the driver starts, not what it runs.
TINY = """\
name: {name}
env: {{id: MountainCar-v0, max_episode_steps: 200}}
hashing: standard
m: 50
alpha: 0.5
episodes: 3
eval_episodes: 1
"""

PARAMS = {
    "env_id", "hashing", "m", "alpha", "lambda", "gamma", "epsilon", "episodes", "eval_episodes", "seed",
    "hash_seed", "features", "tilings", "bins", "low", "high", "version",
}  # fmt: skip


# ----------------------------------------------------------------------------------- helpers


class _FaultyDriver(Driver):
    """A driver that calls ``fault(driver)`` at every step of its scheduling loop, after the step's
    work and before it draws the progress bar: the tests' way in, which leaves the driver itself plain."""

    def __init__(self, *args, fault, **kw):
        super().__init__(*args, **kw)
        self._fault = fault

    def _draw(self, final: bool = False) -> None:
        if not final:
            self._fault(self)
        super()._draw(final=final)


def _driver(spec, uri, on_tick=None, **kw):
    if on_tick is None:
        return Driver(spec, uri, **kw)
    return _FaultyDriver(spec, uri, fault=on_tick, **kw)


def _run(spec, uri, **kw):
    return _driver(spec, uri, out=io.StringIO(), summary_out=io.StringIO(), **kw).run()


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


def _parent_status(uri, name) -> str:
    tr = Tracking(uri)
    return tr.client.get_run(tr.find_parent(tr.experiment_id(name, create=False))).info.status


def _env(**extra: str) -> dict[str, str]:
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""), **extra)
    env.pop("RAY_ADDRESS", None)
    env["RAY_USAGE_STATS_ENABLED"] = "0"
    return env


def _sweep_cmd(path: Path, uri: str, *options: str) -> list[str]:
    return [sys.executable, "-m", "sweep.cli", "run", str(path), "--tracking-uri", uri, *options]


def _start_driver(path: Path, uri: str, cwd: Path, *options: str) -> subprocess.Popen:
    """``sweep run`` in a subprocess, joined to this session's Ray."""
    import ray

    cmd = _sweep_cmd(path, uri, "--address", ray.get_runtime_context().gcs_address, *options)
    return subprocess.Popen(cmd, cwd=cwd, env=_env(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _wait_for_finished(proc: subprocess.Popen, uri: str, name: str, n: int, timeout: float = 180) -> None:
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


def _read_until(proc: subprocess.Popen, text: str, seen: list[str]) -> None:
    for line in proc.stdout:
        seen.append(line)
        if text in line:
            return
    raise AssertionError(f"{text!r} never appeared:\n{''.join(seen)}")


def _listening_addresses(pids: list[int]) -> set[str]:
    """The local addresses on which these processes listen for TCP, read from /proc as ss does."""
    inodes = set()
    for pid in pids:
        try:
            for fd in os.listdir(f"/proc/{pid}/fd"):
                target = os.readlink(f"/proc/{pid}/fd/{fd}")
                if target.startswith("socket:["):
                    inodes.add(target[len("socket:[") : -1])
        except OSError:  # gone meanwhile
            pass
    found = set()
    for table, family in (("/proc/net/tcp", socket.AF_INET), ("/proc/net/tcp6", socket.AF_INET6)):
        for line in Path(table).read_text().splitlines()[1:]:
            fields = line.split()
            if fields[3] == "0A" and fields[9] in inodes:  # 0A: LISTEN
                raw = bytes.fromhex(fields[1].split(":")[0])
                words = b"".join(raw[i : i + 4][::-1] for i in range(0, len(raw), 4))  # host-order words
                found.add(socket.inet_ntop(family, words))
    return found


@pytest.fixture
def ray_tmp() -> Iterator[Path]:
    """A short private Ray temp root (RAY_TMPDIR): Ray's socket paths must stay under 108 bytes."""
    path = Path(tempfile.mkdtemp(prefix="hs-", dir="/tmp"))
    yield path
    shutil.rmtree(path, ignore_errors=True)


# ----------------------------------------------------------------------- results and resume


def test_small_sweep_end_to_end_then_resume_runs_only_missing_failed_and_new_trials(
    ray_local, tracking_uri, write_sweep, tmp_path
):
    path = write_sweep(SMALL.format(name="e2e", trials=1))
    spec = load_spec(path)
    # Part of the grid first (--only), then the whole: the rest runs, and nothing twice.
    part = _run(spec, tracking_uri, max_concurrent=1, only=["m=50"])
    assert (part.exit_code, part.total, part.completed + part.diverged) == (0, 2, 2)
    tr = Tracking(tracking_uri)
    exp = tr.experiment_id("e2e", create=False)
    parent = tr.find_parent(exp)
    assert tr.client.get_run(parent).data.tags[TAG_ONLY] == "m=50"
    stats = _run(spec, tracking_uri, max_concurrent=1)
    assert stats.exit_code == 0
    assert (stats.completed + stats.diverged, stats.failed, stats.already_done) == (2, 0, 2)
    assert tr.client.get_run(parent).data.tags[TAG_ONLY] == ""

    runs = tr.trial_runs(exp)
    assert len(runs) == 4 and all(r.info.status == "FINISHED" for r in runs)
    assert tr.client.get_run(parent).info.status == "FINISHED"
    assert {r.data.tags[TAG_PARENT] for r in runs} == {parent}
    assert {r.data.tags["sweep.name"] for r in runs} == {"e2e"}
    assert {r.data.tags["outcome"] for r in runs} <= {"completed", "diverged"}
    assert all(PARAMS <= set(r.data.params) for r in runs)
    want = {t.key: str(t.config.hash_seed) for t in spec.trials}
    assert {r.data.tags[TAG_KEY]: r.data.params["hash_seed"] for r in runs} == want
    for r in runs:
        _check_logged_trial(tr, r, tmp_path)

    # Other settings under the same keys are refused, and nothing is run.
    changed = parse_spec(SMALL.format(name="e2e", trials=1).replace("episodes: 20", "episodes: 30"))
    with pytest.raises(ConflictError, match="episodes was 20, the file now gives 30"):
        _run(changed, tracking_uri)
    assert len(tr.trial_runs(exp)) == 4

    # Resume: one run FAILED, one never run, and trials=2 adds four keys.  Only those six run.
    keys = [t.key for t in spec.trials]
    by_key = {r.data.tags[TAG_KEY]: r for r in runs}
    tr.client.set_terminated(by_key[keys[0]].info.run_id, "FAILED")
    tr.client.delete_run(by_key[keys[1]].info.run_id)
    grown = load_spec(write_sweep(SMALL.format(name="e2e", trials=2)))
    again = _run(grown, tracking_uri, max_concurrent=1)
    assert again.exit_code == 0
    assert again.already_done == 2 and again.completed + again.diverged == 6
    _assert_exactly_once(tracking_uri, grown)
    after = _trial_runs(tracking_uri, "e2e")
    assert by_key[keys[2]].info.run_id in {r.info.run_id for r in after}
    assert len(after) == 9  # the FAILED run stays, as the record of that attempt
    # Round by round: trial 0 of every cell that lacks it, then trial 1 of every cell, in file order.
    first = {r.info.run_id for r in runs}
    ran = sorted((r for r in after if r.info.run_id not in first), key=lambda r: r.info.start_time)
    todo = [t for t in grown.trials if t.key in keys[:2] or t.index == 1]
    assert [r.data.tags[TAG_KEY] for r in ran] == [t.key for t in sorted(todo, key=lambda t: t.index)]
    assert [t.index for t in sorted(todo, key=lambda t: t.index)] == [0, 0, 1, 1, 1, 1]
    assert len({r.data.params["seed"] for r in after if r.info.status == "FINISHED"}) == 8

    # A complete sweep run again starts nothing and creates no run.
    done = _run(grown, tracking_uri)
    assert done.exit_code == 0 and done.already_done == 8 and done.completed + done.diverged == 0
    assert len(_trial_runs(tracking_uri, "e2e")) == 9

    # The trials run again give the same numbers as their first attempts: same file, same results.
    rerun = {r.data.tags[TAG_KEY]: r for r in after if r.info.status == "FINISHED" and r.data.tags[TAG_KEY] in keys[:2]}
    for key in keys[:2]:
        assert _numbers(rerun[key]) == _numbers(by_key[key])


def _numbers(run) -> tuple:
    return run.data.metrics.get("final_score"), run.data.metrics["steps"], run.data.params["hash_seed"]


def _check_logged_trial(tr: Tracking, r, tmp_path: Path) -> None:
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


# An environment registered in this (the driver's) process only, as a user's own env registered in
# their driver script would be: validation finds it, and the trial workers cannot make it, so its
# trial raises at run time.  Registered at import, before the first sweep file is validated.
gymnasium.register(
    id="DriverOnlyMountainCar-v0",
    entry_point="gymnasium.envs.classic_control.mountain_car:MountainCarEnv",
    max_episode_steps=200,
)


def test_failed_and_diverged_trials(ray_local, tracking_uri, tmp_path):
    """A trial that raises gets a FAILED run with its traceback; a diverged one is a FINISHED result."""
    spec = parse_spec(
        """
        name: faults
        env: {id: MountainCar-v0, max_episode_steps: 1000}
        hashing: standard
        m: 50
        episodes: 10
        eval_episodes: 2
        cases:
          - {alpha: 0.5}
          - {alpha: 1000.0}
          - {env: {id: DriverOnlyMountainCar-v0}, alpha: 0.5}
        """
    )
    stats = _run(spec, tracking_uri, max_concurrent=1)
    assert stats.exit_code == 1
    assert (stats.completed, stats.diverged, stats.failed) == (1, 1, 1)
    tr = Tracking(tracking_uri)
    runs = {r.data.tags[TAG_KEY]: r for r in _trial_runs(tracking_uri, "faults")}
    failed = runs.pop("env_id=DriverOnlyMountainCar-v0,hashing=standard,m=50,alpha=0.5,trial=0")
    assert failed.info.status == "FAILED" and failed.data.tags["outcome"] == "failed"
    assert "unknown gymnasium environment" in failed.data.tags[TAG_ERROR]
    tb = open(tr.client.download_artifacts(failed.info.run_id, "traceback.txt", str(tmp_path))).read()
    assert "Traceback" in tb and "ConfigError" in tb
    assert {k: (r.info.status, r.data.tags["outcome"]) for k, r in runs.items()} == {
        "env_id=MountainCar-v0,hashing=standard,m=50,alpha=1000.0,trial=0": ("FINISHED", "diverged"),
        "env_id=MountainCar-v0,hashing=standard,m=50,alpha=0.5,trial=0": ("FINISHED", "completed"),
    }
    # Rerunning runs the failed trial again, and only that one.
    again = _run(spec, tracking_uri, max_concurrent=1)
    assert (again.already_done, again.failed) == (2, 1)
    assert len(_trial_runs(tracking_uri, "faults")) == 4


def test_a_store_deleted_mid_sweep_fails_loudly(ray_local, tracking_uri, tmp_path):
    """The database's directory removed after the first result: the writes that follow still
    succeed on the open connections, so only the end-of-sweep check can tell (exit 1, not 0)."""
    spec = parse_spec(SMALL.format(name="deleted", trials=1))
    store = Path(tracking_uri.removeprefix("sqlite:///")).parent
    removed: list[bool] = []

    def delete_store(driver):
        if not removed and driver.stats.completed + driver.stats.diverged >= 1:
            shutil.rmtree(store)
            removed.append(True)

    out = io.StringIO()
    stats = _driver(spec, tracking_uri, out=out, summary_out=out, on_tick=delete_store, max_concurrent=1).run()
    assert removed
    assert stats.exit_code == 1
    assert "was deleted or replaced while the sweep ran" in (stats.store_error or "")
    assert "ERROR:" in out.getvalue() and "resume:" in out.getvalue()


# ------------------------------------------------------------------------------------ faults


def test_worker_killed_mid_trial_costs_no_trial_and_duplicates_none(ray_local, tracking_uri):
    spec = parse_spec(LONG.format(name="kill-worker").replace("m: [50, 200]", "m: 50"))  # two trials
    killed: list[str] = []

    def kill_one(driver):
        if killed:
            return
        for s in driver.slots:
            if s.info is not None and s.unit_ref is not None and s.status.get("episodes", 0) > 0:
                killed.append(s.status["key"])
                os.kill(s.info["pid"], signal.SIGKILL)
                return

    stats = _run(spec, tracking_uri, on_tick=kill_one, max_concurrent=1)  # the killed worker's replacement: 2
    assert killed, "no trial was seen running"
    assert stats.exit_code == 0
    assert (stats.lost_workers, stats.retried) == (1, 1)
    _assert_exactly_once(tracking_uri, spec)
    attempts = [r for r in _trial_runs(tracking_uri, spec.name) if r.data.tags[TAG_KEY] == killed[0]]
    assert sorted(r.info.status for r in attempts) == ["FAILED", "FINISHED"]
    lost = next(r for r in attempts if r.info.status == "FAILED")
    assert "attempt lost" in lost.data.tags[TAG_ERROR]


def test_a_second_driver_is_refused_sigterm_stops_cleanly_and_a_killed_driver_costs_nothing(
    ray_local, tracking_uri, write_sweep, tmp_path
):
    """One sweep, stopped three ways, so that its trials are run (and paid for) only once:

    1. Two drivers started together on one store: one runs the sweep, the other is told that a
       driver is running it (exit 2), before it changes anything.
    2. SIGTERM (``ray job stop``) gives exit 130 with the runs and the parent KILLED, even with a
       Ctrl-C during the clean-up, and a ``resume:`` line that keeps the options.
    3. The resumed driver is SIGKILLed (no clean-up at all).  The next run is not refused (the dead
       driver's pid is gone), marks the runs it left RUNNING as FAILED, and finishes each trial once.
    """
    path = write_sweep(LONG.format(name="stops"))
    spec = load_spec(path)
    procs = [_start_driver(path, tracking_uri, tmp_path, "--max-concurrent", "2") for _ in range(2)]
    deadline = time.monotonic() + 180
    while all(p.poll() is None for p in procs) and time.monotonic() < deadline:
        time.sleep(0.2)
    loser = next(p for p in procs if p.poll() is not None)
    proc = next(p for p in procs if p is not loser)
    told = loser.stdout.read()
    assert loser.returncode == 2, told
    assert f"name: another driver ({socket.gethostname()}:{proc.pid}) is running sweep 'stops'" in told

    _wait_for_finished(proc, tracking_uri, "stops", 1)
    proc.send_signal(signal.SIGTERM)
    seen: list[str] = []
    _read_until(proc, "interrupted: stopping", seen)
    proc.send_signal(signal.SIGINT)  # impatient: a second stop request during the clean-up
    out, _ = proc.communicate(timeout=60)
    out = "".join(seen) + out
    assert proc.returncode == 130, out
    assert "still stopping" in out and "interrupted:" in out
    assert "--max-concurrent 2" in next(line for line in out.splitlines() if line.startswith("resume:"))
    assert "SIGTERM received" not in out  # Ray's C++ handler did not take the signal
    runs = _trial_runs(tracking_uri, "stops")
    assert not [r for r in runs if r.info.status == "RUNNING"]
    assert all("interrupted" in r.data.tags[TAG_ERROR] for r in runs if r.info.status == "KILLED")
    assert _parent_status(tracking_uri, "stops") == "KILLED"
    done_before = sum(_finished_per_key(tracking_uri, "stops").values())
    assert 1 <= done_before < len(spec.trials)

    _wait_for_cpus(2)
    proc = _start_driver(path, tracking_uri, tmp_path, "--max-concurrent", "1")  # one worker is enough to kill
    _wait_for_finished(proc, tracking_uri, "stops", done_before + 1)
    proc.kill()
    proc.communicate(timeout=30)
    _wait_for_cpus(2)
    left_running = {r.info.run_id for r in _trial_runs(tracking_uri, "stops") if r.info.status == "RUNNING"}

    stats = _run(spec, tracking_uri, max_concurrent=1)  # each trial worker costs seconds of CPU to start
    assert stats.exit_code == 0
    _assert_exactly_once(tracking_uri, spec)
    assert _parent_status(tracking_uri, "stops") == "FINISHED"
    stale = {r.info.run_id for r in _trial_runs(tracking_uri, "stops") if r.info.status == "FAILED"}
    assert left_running <= stale


def test_a_worker_is_gone_here_once_its_process_ended_or_is_a_zombie_and_never_on_another_host():
    """What lets a stop skip waiting for Ray to report a dead worker (``Driver._stop_workers``)."""
    from sweep.processes import gone_here

    here = socket.gethostname()
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    deadline = time.monotonic() + 30
    while Path(f"/proc/{child.pid}/stat").read_text().split(") ")[1][0] != "Z" and time.monotonic() < deadline:
        time.sleep(0.05)  # exited, not yet reaped: a zombie
    assert gone_here(here, child.pid)
    child.wait()
    assert gone_here(here, child.pid)  # reaped: no such process
    assert not gone_here(here, os.getpid())
    assert not gone_here(here + "-elsewhere", child.pid)  # another host's pid says nothing here


_HOLD_SCRIPT = """
import os, signal
from sweep.processes import HELD_SIGNALS, hold_stop_requests, install_sigterm_handler
install_sigterm_handler()
notes = []
hold_stop_requests(lambda: notes.append(1))
for sig in HELD_SIGNALS:
    os.kill(os.getpid(), sig)  # delivered before os.kill returns to Python: the handler runs here
print("held", len(notes))
hold_stop_requests(None)
try:
    os.kill(os.getpid(), signal.SIGTERM)
    print("not stopped")
except KeyboardInterrupt:
    print("stopped")
"""


def test_a_held_stop_request_only_calls_the_note_and_the_next_one_stops():
    """The finishing clean-up holds Ctrl-C, SIGTERM and SIGHUP back by one assignment
    (``hold_stop_requests``), not by swapping handlers, which lost a SIGTERM already pending."""
    p = subprocess.run([sys.executable, "-c", _HOLD_SCRIPT], capture_output=True, text=True, timeout=60, env=_env())
    assert p.returncode == 0, p.stderr
    assert p.stdout.split() == ["held", "3", "stopped"], p.stdout
    # A background job of a script starts with SIGINT ignored, and nohup ignores SIGHUP: they stay ignored.
    ignored = (
        "import signal\nfor s in (signal.SIGINT, signal.SIGHUP): signal.signal(s, signal.SIG_IGN)\n"
        "from sweep.processes import install_sigterm_handler, stop_signal\ninstall_sigterm_handler()\n"
        "print(*(signal.getsignal(s) is signal.SIG_IGN for s in (signal.SIGINT, signal.SIGHUP)),"
        " signal.getsignal(signal.SIGTERM) is stop_signal)"
    )
    p = subprocess.run([sys.executable, "-c", ignored], capture_output=True, text=True, timeout=60, env=_env())
    assert p.stdout.split() == ["True", "True", "True"], p.stdout + p.stderr


def test_a_stopping_worker_is_killed_by_pid_only_while_the_pid_is_still_that_process():
    """What bounds a stop when Ray cannot kill its workers (a group SIGTERM took the GCS): the driver sends
    SIGKILL itself, by pid, and only to the process the worker's hello named (its start time), never to a
    process that reused the pid."""
    from sweep.processes import kill_if_same, process_identity

    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(600)"])
    try:
        identity = process_identity(child.pid)
        assert identity
        boot, _, start = identity.rpartition(":")
        assert not kill_if_same(child.pid, f"{boot}:{int(start) + 1}")  # a pid reused by a later process
        assert not kill_if_same(child.pid, "")  # a worker that could not read its own identity
        assert child.poll() is None
        assert kill_if_same(child.pid, identity)
        assert child.wait(timeout=30) == -signal.SIGKILL
        assert not kill_if_same(child.pid, identity)  # gone
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()


# ------------------------------------------------------------------------- the embedded Ray


def _start_head(ray_tmp: Path, env: dict[str, str]) -> int:
    """``ray start --head`` in a session of its own, with no CPUs: a sweep that joined it could
    never run a trial.  Returns the session id, by which the test stops it."""
    # Its agent on any free port: 52365 is the session Ray's, and asking for it cost 3.4 s of retries.
    cmd = ["ray", "start", "--head", f"--port={free_port()}", "--num-cpus=0", "--node-ip-address=127.0.0.1",
           f"--temp-dir={ray_tmp / 'ray'}", "--include-dashboard=false", "--disable-usage-stats",
           "--dashboard-agent-listen-port=0"]  # fmt: skip
    p = subprocess.Popen(cmd, env=env, start_new_session=True, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    out, _ = p.communicate(timeout=120)
    assert p.returncode == 0, out
    return p.pid


@contextlib.contextmanager
def _agent_port_taken() -> Iterator[None]:
    """Port 52365, which every Ray's dashboard agent asks for, held on the loopback for the block (where the
    embedded Ray's agent binds): by this test if it is free, else by whoever holds it already (another Ray)."""
    holder = socket.socket()
    try:
        holder.bind(("127.0.0.1", 52365))
        holder.listen()
    except OSError:
        pass  # taken already
    try:
        yield
    finally:
        holder.close()


def test_the_embedded_ray_is_private_listens_on_loopback_and_stops_on_a_group_sigterm(
    ray_tmp, tmp_path, _mlflow_template
):
    """One test, to start as few Rays as possible (each costs seconds).  Two sweeps, each with its own Ray
    temp root: the second runs while the first, SIGTERMed, waits for its Ray to go down.

    1. With a head gone and its address file left behind (an address nothing answers at), ``sweep run``
       does not hang; before, it retried the dead address for minutes.
    2. Its Ray (GCS, raylet, agents, metrics servers, workers) listens on the loopback only.
    3. SIGTERM to the whole process group (Slurm, ``kill -- -PGID``) gives exit 130 with the runs and
       the parent closed; before, the driver aborted (134) and left them RUNNING.
    4. Beside a live head that ``ray start`` left on the machine, ``sweep run`` starts a Ray of its
       own; before, it joined the head.  Its dashboard agent takes a free port at once, though port 52365,
       which every Ray asks for, is taken; before, the agent retried it for 3.4 s, and ray.init waited.
    5. A SIGTERM once every trial is done is not an interruption (exit 0, parent FINISHED).
    """
    assert embedded_ray_options()["address"] == "local"
    shutil.copy(_mlflow_template, tmp_path / "mlflow.db")
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"

    # 1-3: a root whose address file names a head that is gone (short: Ray's socket paths).
    dead_root = ray_tmp / "d"
    stale = dead_root / "ray" / "ray_current_cluster"
    stale.parent.mkdir(parents=True)
    stale.write_text(f"127.0.0.1:{free_port()}")
    sweep = tmp_path / "group.yaml"
    sweep.write_text(LONG.format(name="group"))
    cmd = _sweep_cmd(sweep, uri, "--max-concurrent", "1")
    proc = subprocess.Popen(cmd, env=_env(RAY_TMPDIR=str(dead_root)), cwd=tmp_path, start_new_session=True,
                            text=True, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)  # fmt: skip
    try:
        _wait_for_finished(proc, uri, "group", 1, timeout=240)
        listening = _listening_addresses(session_pids(proc.pid))
        os.killpg(proc.pid, signal.SIGTERM)

        # 4, while that driver stops: beside a live head.
        env = _env(RAY_TMPDIR=str(ray_tmp))
        head = _start_head(ray_tmp, env)
        try:
            logs = Path(os.path.realpath(ray_tmp / "ray" / "session_latest")) / "logs"
            live = tmp_path / "live.yaml"
            live.write_text(TINY.format(name="beside-a-live-head"))
            with _agent_port_taken():
                p = subprocess.Popen(_sweep_cmd(live, uri), env=env, cwd=tmp_path, text=True,
                                     stdout=subprocess.PIPE, stderr=subprocess.STDOUT)  # fmt: skip
                seen: list[str] = []
                _read_until(p, "1/1 done", seen)
                # 5. A stop request once every trial is done (here, while Ray shuts down or the parent is
                # closed): the sweep is complete and says so; before, it left the parent RUNNING, or KILLED.
                p.send_signal(signal.SIGTERM)
                told = "".join(seen) + p.communicate(timeout=240)[0]
            assert p.returncode == 0, told
            assert "sweep run: interrupted" not in told
            assert _parent_status(uri, "beside-a-live-head") == "FINISHED"
            assert not [f for f in os.listdir(logs) if f.startswith("python-core-driver")], "the sweep joined the head"
            agents = [a for a in (ray_tmp / "ray").glob("session_2*/logs/dashboard_agent.log") if a.parent != logs]
            assert len(agents) == 1 and "Dashboard agent http address" in agents[0].read_text(), agents
            assert "Failed to bind" not in agents[0].read_text()
        finally:
            kill_session(head)
        out, _ = proc.communicate(timeout=120)
    finally:
        kill_session(proc.pid)  # whatever the driver's Ray left behind
    assert stale.read_text().startswith("127.0.0.1:")  # the dead head's address was there all along
    assert listening and listening <= {"127.0.0.1", "::ffff:127.0.0.1", "::1"}, listening
    assert proc.returncode == 130, out
    assert not [r for r in _trial_runs(uri, "group") if r.info.status == "RUNNING"]
    assert _parent_status(uri, "group") == "KILLED"


# ------------------------------------------------------------------------ preflight checks


def test_unreachable_address_fails_fast_and_writes_nothing(tmp_path):
    """A HOST:PORT nobody listens on: exit 1 naming it, instead of Ray's minutes of retries; no store."""
    port = free_port()
    sweep_file = tmp_path / "small.yaml"
    sweep_file.write_text(TINY.format(name="unreachable"))
    db = tmp_path / "store.db"
    cmd = _sweep_cmd(sweep_file, f"sqlite:///{db}", "--address", f"127.0.0.1:{port}")
    p = subprocess.run(cmd, capture_output=True, text=True, cwd=tmp_path, timeout=120, env=_env())
    assert p.returncode == 1
    assert f"nothing answers at 127.0.0.1:{port}" in p.stderr and "Traceback" not in p.stderr
    assert not db.exists()


@pytest.mark.parametrize(
    ("given", "source"),
    [({"RAY_ADDRESS": "junk"}, "RAY_ADDRESS"), ({"--address": "http://head:8265"}, "--address")],
)  # fmt: skip
def test_an_address_that_is_not_a_ray_address_is_refused_before_the_store(tmp_path, given, source):
    """Issue 23: ``RAY_ADDRESS=junk`` gave a 29-line traceback after the store was made, and a FAILED
    parent run.  It is honoured (``ray job submit`` sets it), so it is checked as ``--address`` is:
    exit 2, one line naming it, and no store."""
    sweep_file = tmp_path / "small.yaml"
    sweep_file.write_text(TINY.format(name="junk-address"))
    db = tmp_path / "store.db"
    env = {**_env(), **{k: v for k, v in given.items() if not k.startswith("--")}}
    options = [x for k, v in given.items() if k.startswith("--") for x in (k, v)]
    p = subprocess.run(_sweep_cmd(sweep_file, f"sqlite:///{db}", *options), capture_output=True, text=True,
                       cwd=tmp_path, timeout=120, env=env)  # fmt: skip
    assert p.returncode == 2, p.stderr
    (line,) = p.stderr.strip().splitlines()
    assert line.startswith(f"sweep run: {source}: ") and "is not a Ray address" in line, line
    assert sorted(x.name for x in tmp_path.iterdir()) == ["small.yaml"]


def test_unreachable_tracking_server_fails_with_one_line_before_ray_starts(tmp_path):
    """(By default a port where nothing listens is given 30 s, in case a server is starting there.)"""
    port = free_port()
    sweep_file = tmp_path / "small.yaml"
    sweep_file.write_text(TINY.format(name="no-server"))
    cmd = _sweep_cmd(sweep_file, f"http://127.0.0.1:{port}", "--tracking-wait", "0")
    p = subprocess.run(cmd, capture_output=True, text=True, cwd=tmp_path, timeout=120, env=_env())
    assert p.returncode == 1
    assert p.stderr.strip().splitlines() == [
        f"sweep run: --tracking-uri: the tracking server at http://127.0.0.1:{port} does not answer: "
        "connection refused: nothing listens there"
    ]


class _Health(http.server.BaseHTTPRequestHandler):
    """/health of a server that, like ``mlflow server`` starting, holds its first requests unanswered."""

    def do_GET(self):  # noqa: N802 - the http.server API
        server = self.server
        server.requests += 1
        if server.requests <= server.hold:
            self.rfile.read()  # no answer, until the client gives up and closes
            return
        self.send_response(200)
        self.end_headers()
        self.wfile.write(b"OK")

    def log_message(self, *args):
        pass


@pytest.fixture
def health_server() -> Iterator[http.server.ThreadingHTTPServer]:
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), _Health)
    server.requests, server.hold = 0, 0
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    yield server
    server.shutdown()
    server.server_close()


def test_a_tracking_server_still_starting_is_waited_for_with_a_message(health_server):
    health_server.hold = 2
    said: list[str] = []
    uri = f"http://127.0.0.1:{health_server.server_address[1]}"
    wait_for_tracking_server(uri, said.append, probe=0.5)
    assert health_server.requests == 3
    want = f"waiting up to 120 s for the tracking server at {uri} (no answer within 0.5 s); it may be starting"
    assert said == [want]


def test_a_port_where_nothing_listens_is_given_a_while_then_fails():
    said: list[str] = []
    uri = f"http://127.0.0.1:{free_port()}"
    with pytest.raises(TrackingUnreachable, match="connection refused: nothing listens there"):
        wait_for_tracking_server(uri, said.append, wait=4.0)  # a quarter of it: 1 s
    assert said == [f"waiting up to 1 s for the tracking server at {uri} (connection refused: nothing listens "
                    "there); it may be starting"]  # fmt: skip


def test_https_to_an_http_server_and_a_server_that_never_answers_fail(health_server):
    port = health_server.server_address[1]
    with pytest.raises(TrackingUnreachable, match="TLS failed"):
        wait_for_tracking_server(f"https://127.0.0.1:{port}", print)
    health_server.hold = 10**6
    with pytest.raises(TrackingUnreachable, match="no answer within"):
        wait_for_tracking_server(f"http://127.0.0.1:{port}", lambda line: None, wait=1.0, probe=0.3)


@pytest.mark.slow
def test_a_sweep_started_with_its_mlflow_server_waits_for_it_and_logs_no_run_urls(ray_tmp, tmp_path):
    """A real ``mlflow server`` started at the same moment as the sweep, as on a fresh cluster head
    (it answers 25-45 s after it starts).  The sweep waits, then logs every trial to it, and the job
    log holds none of MLflow's per-run "View run" lines."""
    port = free_port()
    # The interpreter's own mlflow, not whatever `mlflow` PATH finds: under a venv that is not
    # activated there is none.  The server's PATH holds no Python at all, to keep it that way.
    # uvicorn restarts a worker that does not answer its health check within 5 s, and on a loaded
    # machine a worker still importing MLflow does not: it restarted them for minutes.
    server_cmd = [sys.executable, "-m", "mlflow", "server", "--host", "127.0.0.1", "--port", str(port),
                  "--workers", "2", "--backend-store-uri", f"sqlite:///{tmp_path / 'server.db'}",
                  "--artifacts-destination", str(tmp_path / "artifacts"),
                  "--uvicorn-opts", "--timeout-worker-healthcheck 120"]  # fmt: skip
    server_env = dict(_env(), PATH=os.defpath)
    log = tmp_path / "server.log"
    with open(log, "wb") as server_out:
        server = subprocess.Popen(server_cmd, env=server_env, start_new_session=True, stdout=server_out,
                                  stderr=subprocess.STDOUT)  # fmt: skip
    try:
        sweep = tmp_path / "served.yaml"
        sweep.write_text(SMALL.format(name="served", trials=1))
        uri = f"http://127.0.0.1:{port}"
        env = _env(RAY_TMPDIR=str(ray_tmp))
        # 600 s, of which a quarter while the port is still closed: under load, mlflow server takes
        # longer than the default 30 s to import and set up its database before it opens the port
        # (more than 75 s with a load average of 11 on the 2-core machine).
        cmd = _sweep_cmd(sweep, uri, "--tracking-wait", "600")
        p = subprocess.run(cmd, env=env, cwd=tmp_path, capture_output=True, text=True, timeout=900)
        assert p.returncode == 0, p.stderr + "\nthe server's log ends:\n" + log.read_text(errors="replace")[-2000:]
        assert "waiting up to" in p.stderr
        assert "View run" not in p.stdout + p.stderr and "View experiment" not in p.stdout + p.stderr
        assert sum(_finished_per_key(uri, "served").values()) == 4
    finally:
        kill_session(server.pid)


# ------------------------------------------------------------------------------ the cluster


@pytest.mark.multinode
def test_multi_node_cluster_with_token_auth_survives_losing_a_node(tracking_uri, tmp_path):
    """A head with no CPUs and two 1-CPU nodes, token authentication on (Ray's test clusters enable
    it); the node running a trial is removed part-way.  A client without the token is refused."""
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
        _assert_a_client_without_the_token_is_refused(cluster.address, tmp_path)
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


def _assert_a_client_without_the_token_is_refused(address: str, tmp_path: Path) -> None:
    home = tmp_path / "clean-home"  # no ~/.ray/auth_token, as on a laptop that did not run `ray up`
    home.mkdir()
    env = _env(HOME=str(home), RAY_AUTH_MODE="token")
    env.pop("RAY_AUTH_TOKEN", None)
    env.pop("RAY_AUTH_TOKEN_PATH", None)
    code = f"import ray; ray.init(address={address!r}); print('joined')"
    p = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert p.returncode != 0 and "joined" not in p.stdout
    assert "token" in (p.stdout + p.stderr).lower()


def test_cluster_yaml_is_a_valid_ray_cluster_config_with_placeholders_and_no_secrets():
    import importlib.resources

    import jsonschema
    import yaml

    text = (REPO / "cluster.yaml").read_text()
    config = yaml.safe_load(text)
    # The schema `ray up` validates a config against, shipped as a data file of the ray package.
    schema = json.loads((importlib.resources.files("ray.autoscaler") / "ray-schema.json").read_text())
    jsonschema.validate(config, schema)
    assert config["provider"]["type"] == "local"
    assert config["provider"]["head_ip"] == "HEAD_IP"
    assert all(ip.startswith("WORKER_IP") for ip in config["provider"]["worker_ips"])
    assert config["auth_mode"] == "token"  # `ray up` ships this machine's ~/.ray/auth_token to the nodes
    assert any("pip install" in c and "hashsarsa" in c for c in config["setup_commands"])
    head = " ".join(config["head_start_ray_commands"])
    assert "ray start --head" in head and "mlflow server" in head and "0.0.0.0" not in head
    # The job API through `ray dashboard`'s tunnel; the tracking server where the workers reach it.
    assert "--dashboard-host=127.0.0.1" in head and "--host HEAD_IP" in head
    assert "RAY_JOB_STOP_WAIT_TIME_S=" in head  # time for the driver's clean-up after `ray job stop`
    # Issue 23: PostgreSQL (installed, run by its own system user), basic-auth, served artifacts.
    setup = " ".join(config["head_setup_commands"])
    assert "apt-get install" in setup and "sudo -u postgres createdb" in setup and "[postgres]" in setup
    assert "--app-name basic-auth" in head and "--backend-store-uri postgresql" in head and "--serve-artifacts" in head
    # Credentials come from owner-only files outside the repository, which every node's `ray start` reads.
    assert all(not src.startswith(".") for dst, src in config["file_mounts"].items() if "secrets" in dst)
    assert all(". ~/.hashsarsa-secrets/sweep.env" in c for c in (head, " ".join(config["worker_start_ray_commands"])))
    body = "\n".join(line.split("#")[0] for line in text.splitlines())
    # A secret is only ever read from a file or the environment ($(cat ...), . file), never written here.
    assert not re.search(r"(PASSWORD|TOKEN|SECRET_KEY)\s*=\s*(?!\$\()", body), body
    assert not any(word in body.lower() for word in ("admin_password", "ssh_private_key", "password ="))
    assert "RAY_AUTH_TOKEN" not in body  # the token itself never goes in the file
    assert "> ~/.ray/auth_token && chmod" not in text  # the copy is owner-only from the start (umask 077)
    assert "umask 077 && mkdir -p ~/.ray" in text


def test_ray_addresses_are_auto_local_host_port_or_ray_client_urls():
    from sweep.run_cmd import ray_address_error

    for ok in ("auto", "local", "127.0.0.1:6379", "head-0.cluster:6379", "ray://head:10001", "[::1]:6379"):
        assert ray_address_error(ok) is None, ok
    for bad in ("junk", "head:6379:1", "junk:99999", "http://head:8265", "head:", ":6379", "head 1:6379"):
        assert "is not a Ray address" in (ray_address_error(bad) or ""), bad


# ------------------------------------------------------------- issue 23: the second adversarial round


# Short trials (alpha = 0.5 reaches the goal in a few hundred steps) among long ones (alpha = 0: every
# episode runs to the 2,000-step cap, 5M agent steps, about 1 s).  In any run of consecutive trials a
# long one follows each short one, so a unit of several trials is still running for a long trial's
# length after its first trial is FINISHED, however loaded the machine: the driver and the worker share
# the CPU alike.
MIXED = """\
name: {name}
seed: 7
env: {{id: MountainCar-v0, max_episode_steps: 2000}}
features: {{kind: tiles, tilings: 10, bins: 9}}
hashing: [standard, tug_of_war]
m: 200
alpha: [0.5, 0.0]
lambda: 0.9
episodes: 2500
eval_episodes: 3
trials: 3
"""


def test_an_interrupt_counts_what_the_store_holds(ray_local, tracking_uri, monkeypatch):
    """Ctrl-C while a unit of several trials runs: its first trials are FINISHED in the store, but their
    unit never returns.  The summary said 3 FINISHED where the store held 4; it counts the store."""
    spec = parse_spec(MIXED.format(name="count"))  # 12 trials, half of them long
    # Units of several trials whatever the machine's speed: on a loaded machine the first trial took
    # over UNIT_SECONDS, every unit stayed at one trial, and the interrupt never came.
    monkeypatch.setattr("sweep.driver.UNIT_SECONDS", 1e6)

    def interrupt(driver):
        # The store, not the worker's status reply, says a trial of the unit is FINISHED: under load
        # (~70) the status reply came later than the unit's last trial, and the interrupt never came.
        # Either says so: the worker's status reply, or the store (once, under a load of 2 test processes beside
        # a sweep, a whole sweep ran out before the store check saw a trial of a unit of several).
        slots = [s for s in driver.slots if s.unit_ref is not None and len(s.unit) >= 2]
        units = [{t.key for t, _, _ in s.unit} for s in slots]
        done = {k for s in slots for k in s.status.get("done", ())}
        if units and (done | set(_finished_per_key(tracking_uri, "count"))) & set.union(*units):
            os.kill(os.getpid(), signal.SIGINT)

    out = io.StringIO()
    stats = _driver(spec, tracking_uri, out=out, summary_out=out, on_tick=interrupt, max_concurrent=1).run()
    assert stats.interrupted and stats.exit_code == 130, out.getvalue()
    held = sum(_finished_per_key(tracking_uri, "count").values())
    assert 1 <= held < len(spec.trials)
    assert stats.finished == held
    assert f"interrupted: {held}/{len(spec.trials)} trials FINISHED" in out.getvalue()
    # Their steps count in the summary's rate, whether or not their unit returned.
    done = [r for r in _trial_runs(tracking_uri, "count") if r.info.status == "FINISHED"]
    assert stats.steps == sum(int(r.data.metrics["steps"]) for r in done) > 0


def test_artifacts_removed_mid_sweep_fail_the_sweep_and_the_rerun_runs_those_trials_again(ray_local, tracking_uri):
    """``mlruns/`` removed after the first result: before, exit 0 with every trial FINISHED, and the runs
    without curve.csv never ran again.  Now the sweep says so and exits 1, and the rerun runs them."""
    spec = parse_spec(SMALL.format(name="no-artifacts", trials=1))
    mlruns = Path(tracking_uri.removeprefix("sqlite:///")).parent / "mlruns"
    removed: list[int] = []

    def remove(driver):
        if not removed and driver.stats.completed + driver.stats.diverged >= 1:
            removed.append(driver.stats.completed + driver.stats.diverged)
            shutil.rmtree(mlruns)

    out = io.StringIO()
    stats = _driver(spec, tracking_uri, out=out, summary_out=out, on_tick=remove, max_concurrent=1).run()
    assert removed
    assert stats.exit_code == 1, out.getvalue()
    assert "lost their artifacts" in (stats.store_error or "") and "ERROR:" in out.getvalue()
    again = _run(spec, tracking_uri, max_concurrent=1)
    assert again.exit_code == 0 and again.completed + again.diverged >= removed[0]
    _assert_exactly_once(tracking_uri, spec)
    tr = Tracking(tracking_uri)
    done = [r for r in _trial_runs(tracking_uri, spec.name) if r.info.status == "FINISHED"]
    assert tr.artifacts_missing(done) == []
    demoted = [r for r in _trial_runs(tracking_uri, spec.name) if "artifacts" in r.data.tags.get(TAG_ERROR, "")]
    assert len(demoted) >= removed[0]


def test_a_paused_driver_keeps_its_sweep_here_and_writes_nothing_once_another_host_took_it(
    ray_local, tracking_uri, write_sweep, tmp_path
):
    """Driver A stopped with SIGSTOP past its heartbeat (a suspended laptop).

    1. Before: a second driver on this host was let in, and both ran the remaining trials.  Now it is
       refused while A's process exists, however old A's heartbeat.
    2. Across hosts a driver is taken for dead by its heartbeat: a driver elsewhere claims the sweep
       (written here as that driver writes it).  Before, A's workers kept writing FINISHED runs and A
       went on; now they write none, and A, woken, stops with one line (exit 1).
    """
    from mlflow.entities import RunTag

    from sweep.claims import TAG_DRIVER, TAG_DRIVER_PROCESS, TAG_HEARTBEAT, BusyError
    from sweep.tracking import TAG_CLAIM

    path = write_sweep(LONG.format(name="paused"))
    spec = load_spec(path)
    a = _start_driver(path, tracking_uri, tmp_path, "--max-concurrent", "1")
    try:
        _wait_for_finished(a, tracking_uri, "paused", 1)
        os.kill(a.pid, signal.SIGSTOP)
        tr = Tracking(tracking_uri)
        parent = tr.find_parent(tr.experiment_id("paused", create=False))
        tr.client.set_tag(parent, TAG_HEARTBEAT, f"{time.time() - 74:.0f}")  # 74 s of silence, without the wait
        with pytest.raises(BusyError, match=f"{socket.gethostname()}:{a.pid}.*silent for"):
            _run(spec, tracking_uri)

        tags = {TAG_DRIVER: "elsewhere:4242", TAG_DRIVER_PROCESS: "", TAG_CLAIM: "another-driver"}
        tags[TAG_HEARTBEAT] = f"{time.time():.0f}"
        tr.client.log_batch(parent, tags=[RunTag(k, v) for k, v in tags.items()])
        held = _finished_per_key(tracking_uri, "paused")
        time.sleep(4)  # A's worker, which was not stopped, ends its trial meanwhile
        os.kill(a.pid, signal.SIGCONT)
        out, _ = a.communicate(timeout=120)
    finally:
        if a.poll() is None:
            os.kill(a.pid, signal.SIGCONT)
            a.kill()
            a.communicate(timeout=30)
    assert a.returncode == 1, out
    assert "another driver (elsewhere:4242) took over sweep 'paused'" in out
    assert _finished_per_key(tracking_uri, "paused") == held
    assert tr.client.get_run(parent).data.tags[TAG_CLAIM] == "another-driver"  # A wrote no claim back
    _wait_for_cpus(2)


def test_a_closed_terminal_stops_the_sweep_as_sigterm_does(ray_local, tracking_uri, write_sweep, tmp_path):
    """The driver's terminal (a pty here) closes mid-sweep: the kernel sends SIGHUP, and writes to the
    terminal fail from then on.  Before, the driver died at once, leaving its runs RUNNING; now it stops
    as for SIGTERM: exit 130, the runs and the parent KILLED."""
    import fcntl
    import select
    import termios

    import ray

    path = write_sweep(LONG.format(name="hangup"))
    master, slave = os.openpty()
    cmd = _sweep_cmd(path, tracking_uri, "--address", ray.get_runtime_context().gcs_address, "--max-concurrent", "1")

    def on_the_terminal():
        os.setsid()
        fcntl.ioctl(0, termios.TIOCSCTTY, 0)  # the pty becomes the driver's controlling terminal

    proc = subprocess.Popen(cmd, stdin=slave, stdout=slave, stderr=slave, cwd=tmp_path, env=_env(),
                            preexec_fn=on_the_terminal)  # fmt: skip
    os.close(slave)
    seen: list[bytes] = []
    stop = threading.Event()

    def drain():  # a terminal reads what the driver writes, so that its writes never block
        while not stop.is_set():
            if select.select([master], [], [], 0.2)[0]:
                try:
                    seen.append(os.read(master, 65536))
                except OSError:
                    return

    reader = threading.Thread(target=drain, daemon=True)
    reader.start()
    try:
        _wait_for_finished(proc, tracking_uri, "hangup", 1)
    finally:
        stop.set()
        reader.join()
        os.close(master)  # the terminal window closes
    assert proc.wait(timeout=120) == 130, b"".join(seen).decode(errors="replace")
    runs = _trial_runs(tracking_uri, "hangup")
    assert not [r for r in runs if r.info.status == "RUNNING"]  # before: the running trial's run stayed RUNNING
    assert _parent_status(tracking_uri, "hangup") == "KILLED"
    _wait_for_cpus(2)


def test_sigusr1_drains_the_running_trial_finishes_no_trial_starts_and_the_rerun_resumes(
    ray_local, tracking_uri, write_sweep, tmp_path
):
    """``kill -USR1`` to the driver: the trial running then finishes, no other starts, the driver exits 3 with the
    parent KILLED (resumable) and no run cut short, and the store says so to the next run (its dry run; that a rerun
    then runs each missing trial once is the resume tests' matter)."""
    import ray

    text = LONG.format(name="drain").replace("episodes: 1500", "episodes: 300").replace("trials: 1", "trials: 2")
    path = write_sweep(text)
    cmd = _sweep_cmd(path, tracking_uri, "--address", ray.get_runtime_context().gcs_address, "--max-concurrent", "1")
    proc = subprocess.Popen(cmd, cwd=tmp_path, env=_env(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    seen: list[str] = []
    reader = threading.Thread(target=lambda: seen.extend(proc.stdout), daemon=True)  # a full pipe would block it
    reader.start()
    try:
        deadline = time.monotonic() + 180
        while not any(f"kill -USR1 {proc.pid}" in line for line in seen) or not _finished_per_key(
            tracking_uri, "drain"
        ):
            assert proc.poll() is None and time.monotonic() < deadline, "".join(seen)
            time.sleep(0.2)
        os.kill(proc.pid, signal.SIGUSR1)
        rc = proc.wait(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
        reader.join(timeout=10)
    out = "".join(seen)
    assert rc == 3, out
    # Short trials go to a worker a few at a time: the running ones are those of the unit in flight, maybe none.
    assert re.search(r"draining: \d+ running trial\(s\) will finish", out), out
    assert "drained: the running trials finished;" in out
    statuses = Counter(r.info.status for r in _trial_runs(tracking_uri, "drain"))
    assert set(statuses) == {"FINISHED"}, statuses  # nothing KILLED or left RUNNING: no trial was cut short
    assert 1 <= statuses["FINISHED"] < 8
    assert f"{8 - statuses['FINISHED']} trial(s) were not started" in out
    assert _parent_status(tracking_uri, "drain") == "KILLED"
    dry = subprocess.run([*cmd, "--dry-run"], cwd=tmp_path, env=_env(), capture_output=True, text=True, timeout=120)
    assert dry.returncode == 0, dry.stdout + dry.stderr
    n = statuses["FINISHED"]
    assert f": {n} of them FINISHED; sweep run would run {8 - n}" in dry.stdout, dry.stdout


@pytest.fixture
def small_disk(tmp_path: Path, _mlflow_template: Path) -> Iterator[Path]:
    """A 32 MB tmpfs (mounted for the test; root only) holding a fresh store: a disk that can fill up."""
    mount = tmp_path / "disk"
    mount.mkdir()
    if os.geteuid() != 0:
        pytest.skip("mounting a small tmpfs needs root")
    p = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=32m", "tmpfs", str(mount)], capture_output=True)
    if p.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {p.stderr.decode().strip()}")
    try:
        shutil.copy(_mlflow_template, mount / "mlflow.db")
        yield mount
    finally:
        subprocess.run(["umount", "-l", str(mount)], check=False)


def test_a_full_disk_stops_the_sweep_with_one_message_and_the_rerun_resumes(ray_local, small_disk):
    """Before: 3,130 lines of tracebacks and a run left RUNNING.  Now the first write that finds the disk
    full stops the sweep with one message naming the store; with space freed, the rerun finishes each
    trial once."""
    from sweep.tracking import StoreDamaged

    uri = f"sqlite:///{small_disk / 'mlflow.db'}"
    spec = parse_spec(SMALL.format(name="full", trials=2))
    filler = small_disk / "filler"

    def fill(driver):
        if not filler.exists() and driver.stats.completed + driver.stats.diverged >= 1:
            with open(filler, "wb") as f:
                try:
                    while True:
                        f.write(b"\0" * (1 << 20))
                        f.flush()
                except OSError:  # ENOSPC: the disk is full
                    pass

    out = io.StringIO()
    with pytest.raises(StoreDamaged) as info:
        _driver(spec, uri, out=out, summary_out=out, on_tick=fill, max_concurrent=1).run()
    message = str(info.value)
    assert message.startswith(f"the store {uri} ran out of disk space (") and "run the same command again" in message
    assert "Traceback" not in out.getvalue() and len(out.getvalue().splitlines()) < 10, out.getvalue()
    filler.unlink()
    stats = _run(spec, uri, max_concurrent=1)
    assert stats.exit_code == 0
    _assert_exactly_once(uri, spec)
