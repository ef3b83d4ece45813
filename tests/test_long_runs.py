"""The long-run plan of ``sweeps/long_runs.sh`` and the refusals of ``sweeps/report_into_docs.sh``.

A part of the plan with a typo in its ``--only`` selection would fail only when the plan reaches it,
hours or sittings later, and a part left out would leave a run short of its 100 trials per cell with
nothing to say so.  These tests read the plan the script prints (``--list``, which starts no Python and
touches no store) and select each part's trials from its sweep file with the CLI's own selector.
"""

from __future__ import annotations

import os
import subprocess
from collections import Counter
from pathlib import Path

import pandas as pd
import pytest

from benchmarks.plan_remaining import part_trials, plan_parts, plan_spec
from sweep.spec import SweepSpec, select_trials
from tests.planted import figure2_result

REPO = Path(__file__).resolve().parent.parent
LONG_RUNS = REPO / "sweeps" / "long_runs.sh"
REPORT_INTO_DOCS = REPO / "sweeps" / "report_into_docs.sh"


def _plan() -> list[tuple[int, str, list[str]]]:
    """(part number, sweep file, its --only items) for each line of ``long_runs.sh --list``."""
    return [(n, f, list(only)) for n, f, only in plan_parts()]


@pytest.fixture(scope="module")
def plan_trials() -> list[tuple[int, str, tuple[str, ...]]]:
    """(part, sweep file, the trial keys it selects) for every part; a bad selection raises here."""
    return [(n, f, tuple(t.key for t in part_trials(f, tuple(only)))) for n, f, only in _plan()]


def _spec(sweep_file: str) -> SweepSpec:
    return plan_spec(sweep_file)


def test_the_plan_is_numbered_in_order_and_every_part_selects_trials(plan_trials):
    assert [n for n, _, _ in plan_trials] == list(range(len(plan_trials)))
    empty = [n for n, _, keys in plan_trials if not keys]
    assert not empty, f"parts selecting no trial: {empty}"


def test_no_trial_is_in_two_parts(plan_trials):
    # Resume would make a repeat a no-op, but a repeat means another trial the plan meant to run is missing.
    seen = Counter((f, k) for _, f, keys in plan_trials for k in keys)
    twice = [key for key, count in seen.items() if count > 1]
    assert not twice, f"{len(twice)} trials in more than one part, e.g. {twice[:3]}"


@pytest.mark.parametrize(
    ("sweep_file", "only"),
    [
        # Run (a) of issue 20: Mountain Car with replacing traces, every m, 100 trials per cell.
        ("sweeps/mountain_car_paper_replacing.yaml", []),
        # Run (b): the book's Acrobot at the three smallest m, 100 trials per cell.
        ("sweeps/acrobot_book_paper_replacing.yaml", ["m=100,153,235"]),
        # Run (c): the action-bias variant, 100 trials per cell.
        ("sweeps/mountain_car_paper_action_bias.yaml", []),
        # Issue 21's method comparison, every game and case.
        ("sweeps/atari_training_comparison.yaml", []),
    ],
)
def test_the_plan_runs_each_long_run_whole(plan_trials, sweep_file, only):
    wanted = {t.key for t in select_trials(_spec(sweep_file), only)}
    planned = {k for _, f, keys in plan_trials if f == sweep_file for k in keys}
    assert planned == wanted, (
        f"{sweep_file}: {len(wanted - planned)} trials not in the plan, {len(planned - wanted)} planned beyond it"
    )


def test_status_names_the_part_its_commit_and_the_last_progress_line(tmp_path):
    # A queue log and sweep output as queue.sh writes them, in a store folder of the test's own (STORES).
    # Values unlike any real log's, so that a script reading another store folder would fail here.
    part, _, only = _plan()[12]
    job = " ".join(["sweeps/atari_training_comparison.yaml", *(f"--only {o}" for o in only)])
    sha = "0123456789abcdef0123456789abcdef01234567"
    (tmp_path / "queue.log").write_text(
        "2001-01-01T00:00:00Z stopped after part 11 (stop-after-part); resume with FIRST=12\n"
        f"2001-01-01T00:01:00Z start {sha} {job} --trials-csv /x/trials.csv\n"
    )
    # Progress lines end in carriage returns, as the driver redraws one line.
    (tmp_path / "sweep.out").write_text("[--] 0/120 done\r[#-] 3/120 done | 2 running\r\n")
    env = {"PATH": "/usr/bin:/bin", "STORES": str(tmp_path)}
    out = subprocess.run(
        ["bash", str(LONG_RUNS), "0", "x", "--status"], capture_output=True, text=True, timeout=60, env=env
    )
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert lines[0] == f"part {part} (parts 0 to {len(_plan()) - 1}): {job}"
    assert lines[1] == f"started: 2001-01-01T00:01:00Z, on commit {sha}"
    assert lines[2] == "last event: 2001-01-01T00:00:00Z stopped after part 11 (stop-after-part); resume with FIRST=12"
    # No driver of this store is running (no sweep.pid), whatever else runs on the machine.
    assert lines[3] == "sweep run: not running; its last progress line:" and lines[-1] == "[#-] 3/120 done | 2 running"
    # A store folder the plan never ran in says so, and fails.
    empty = subprocess.run(
        ["bash", str(LONG_RUNS), "0", "x", "--status"],
        capture_output=True,
        text=True,
        timeout=60,
        env={**env, "STORES": str(tmp_path / "none")},
    )
    assert empty.returncode == 1 and "the plan has not run on this machine" in empty.stderr


def _report_into_docs(*args: str, store: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        ["bash", str(REPORT_INTO_DOCS), *args],
        capture_output=True,
        text=True,
        timeout=60,
        env={"PATH": "/usr/bin:/bin", "STORE": store},
    )


def test_report_into_docs_refuses_an_unknown_sweep_a_missing_store_and_a_bad_alpha_source(tmp_path):
    before = sorted(p.name for p in (REPO / "docs" / "figures").iterdir())
    store = tmp_path / "mlflow.db"
    store.write_bytes(b"")  # exists: only the sweep name is wrong
    unknown = _report_into_docs("no_such_sweep", store=str(store))
    assert unknown.returncode == 2, unknown.stderr
    assert "no sweep file" in unknown.stderr and "no_such_sweep.yaml" in unknown.stderr
    missing = _report_into_docs("atari_alpha_sweep", store=str(tmp_path / "absent.db"))
    assert missing.returncode == 2, missing.stderr
    assert "no store at" in missing.stderr and "STORE=PATH" in missing.stderr
    # --alpha-from takes 'paper' or a file that exists, and nothing else follows it.
    for args in (["--alpha-from"], ["--alpha-from", str(tmp_path / "absent.csv")], ["--alpha", "paper"]):
        bad = _report_into_docs("atari_training_comparison", *args, store=str(store))
        assert bad.returncode == 2, (args, bad.stderr)
        assert "--alpha-from" in bad.stderr
    assert sorted(p.name for p in (REPO / "docs" / "figures").iterdir()) == before


def test_report_into_docs_writes_a_partial_report_into_a_folder_given_by_into(make_sweep_store, tmp_path):
    # How long_runs.sh reports each part (INTO, outside the checkout): the report of the trials in the store,
    # finished or not, and nothing written into the checkout.  The sweep file is a real one of sweeps/.
    sweep_file = REPO / "sweeps" / "quickstart.yaml"
    uri, tr, spec, exp, parent = make_sweep_store("into-store", sweep_file.read_text())
    done = [t for t in spec.trials if t.index < 2]  # 2 of each cell's 3 trials
    for t in done:
        run_id = tr.start_trial(exp, parent, spec.name, t, 1, spec.feature_kind)
        tr.finish_trial(run_id, spec.name, t, figure2_result(t.config, 100.0 + 10 * t.index), 1, spec.feature_kind)
    assert not (REPO / "docs" / "figures" / spec.name).exists()  # nothing committed to carry in
    before = subprocess.run(["git", "-C", str(REPO), "status", "--short"], capture_output=True, text=True).stdout
    env = {**os.environ, "STORE": uri.removeprefix("sqlite:///"), "INTO": str(tmp_path / "reports")}
    out = subprocess.run(
        ["bash", str(REPORT_INTO_DOCS), spec.name], capture_output=True, text=True, timeout=240, env=env
    )
    assert out.returncode == 0, out.stdout + out.stderr
    summary = pd.read_csv(tmp_path / "reports" / spec.name / "summary.csv")
    assert len(summary) == 12 and set(summary["trials"]) == {2}  # every cell, with the 2 trials run
    trials = pd.read_csv(tmp_path / "reports" / spec.name / "trials.csv")
    assert sorted(trials["key"]) == sorted(t.key for t in done)
    # Outside the checkout there is nothing to commit, and the checkout is as it was.
    after = subprocess.run(["git", "-C", str(REPO), "status", "--short"], capture_output=True, text=True).stdout
    assert after == before


def _long_runs(*args: str, stores: Path) -> subprocess.CompletedProcess[str]:
    env = {"PATH": "/usr/bin:/bin", "STORES": str(stores)}
    return subprocess.run(["bash", str(LONG_RUNS), *args], capture_output=True, text=True, timeout=60, env=env)


# A stand-in for the plan's sweep driver: its command line names "sweep.cli run", as the real one's does.  With
# ``catch`` it handles SIGUSR1 as a driver that knows the drain does (writes a file, exits); without, it leaves
# SIGUSR1 at its default, as a driver of older code does.
_DRIVER = """
import pathlib, signal, sys, time
if sys.argv[1] == "catch":
    signal.signal(signal.SIGUSR1, lambda *_: (pathlib.Path(sys.argv[2]).write_text("drained"), sys.exit(0)))
pathlib.Path(sys.argv[2] + ".ready").write_text("")
time.sleep(60)
"""


@pytest.mark.parametrize("catch", [True, False])
def test_drain_signals_a_driver_that_handles_it_and_refuses_one_it_would_kill(tmp_path, catch):
    import sys
    import time

    done = tmp_path / "drained.txt"
    mode = "catch" if catch else "default"
    child = subprocess.Popen([sys.executable, "-c", _DRIVER, mode, str(done), "sweep.cli", "run"])
    try:
        deadline = time.monotonic() + 30
        while not (tmp_path / "drained.txt.ready").exists():  # its handler is in place once it has written this
            assert child.poll() is None and time.monotonic() < deadline
            time.sleep(0.05)
        (tmp_path / "sweep.pid").write_text(f"{child.pid}\n")
        out = _long_runs("0", "x", "--drain", stores=tmp_path)
        if catch:
            assert out.returncode == 0, out.stderr
            assert f"drain sent to the sweep driver (pid {child.pid})" in out.stdout
            assert child.wait(timeout=30) == 0 and done.read_text() == "drained"
        else:
            assert out.returncode == 1 and "older than the drain" in out.stderr
            assert child.poll() is None  # not signalled: SIGUSR1 would have ended it
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
    # No pid file, or one naming a process that is not a sweep driver (this test's own), is refused.
    (tmp_path / "sweep.pid").unlink()
    assert _long_runs("0", "x", "--drain", stores=tmp_path).returncode == 1
    (tmp_path / "sweep.pid").write_text(f"{os.getpid()}\n")
    refused = _long_runs("0", "x", "--drain", stores=tmp_path)
    assert refused.returncode == 1 and "no sweep run is running" in refused.stderr
