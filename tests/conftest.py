"""Shared fixtures: one real local Ray per test session, and a real SQLite MLflow store per test."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def _as_at_a_terminal() -> None:
    """Give SIGINT and SIGHUP back their terminal dispositions, in every process of the suite.

    A suite started in the background (a script's ``&``, ``nohup``) inherits them ignored, and ``sweep run``
    keeps an inherited ignore, as a user's background job asks; the tests that send a driver Ctrl-C or
    SIGHUP, or that interrupt an in-process driver with SIGINT, then saw nothing happen.  The drivers these
    processes start inherit the defaults back.
    """
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    if signal.getsignal(signal.SIGHUP) is signal.SIG_IGN:
        signal.signal(signal.SIGHUP, signal.SIG_DFL)


def pytest_configure(config: pytest.Config) -> None:
    """Fill numba's cache once (``tests/warm_cache.py``), in two processes, before pytest-xdist starts its
    workers: on a clean checkout they and their Ray actors would otherwise compile the same kernels at once.

    Skipped in an xdist worker (its controller did it) and in a one-process run (``-n 0``), where each
    kernel is compiled once anyway.  A part that fails is reported and the tests compile as they go.
    Every process first gets the terminal's signal dispositions (``_as_at_a_terminal``).
    """
    _as_at_a_terminal()
    if hasattr(config, "workerinput") or not getattr(config.option, "numprocesses", None):
        return
    from tests.warm_cache import GROUPS

    started = time.monotonic()
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [str(REPO), os.environ.get("PYTHONPATH")])))
    script = str(REPO / "tests" / "warm_cache.py")
    quiet = dict(cwd=REPO, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    procs = [subprocess.Popen([sys.executable, script, *group], **quiet) for group in GROUPS]
    for group, proc in zip(GROUPS, procs, strict=True):
        _, err = proc.communicate()
        if proc.returncode != 0:
            tail = "\n".join(err.strip().splitlines()[-5:])
            part = " ".join(group)
            sys.stderr.write(f"warm_cache {part} exited {proc.returncode}; the tests compile as they go:\n{tail}\n")
    sys.stderr.write(f"numba's cache warmed in {time.monotonic() - started:.0f} s (tests/warm_cache.py)\n")


# Modules whose tests start processes (drivers, Ray workers, heads) and take most of the suite's time. They go
# first: pytest-xdist's worksteal scheduler gives each worker a contiguous share of the collection and lets an
# idle worker steal from the end of another's, so the long tests start early and the end of the run is short
# tests, which both workers share, instead of one worker still running a minute-long test while the other idles.
RUN_FIRST = ("tests/test_driver.py",)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Order only: every process collects the same items in the same order (xdist compares collections)."""
    items.sort(key=lambda item: item.nodeid.split("::")[0] not in RUN_FIRST)  # stable: file order otherwise


@pytest.fixture(scope="session")
def _mlflow_template(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """An empty, fully migrated MLflow database; copying it saves the ~3 s schema set-up per test."""
    from mlflow import MlflowClient

    path = tmp_path_factory.mktemp("mlflow-template") / "mlflow.db"
    MlflowClient(tracking_uri=f"sqlite:///{path}").search_experiments()
    return path


@pytest.fixture(scope="session")
def make_sweep_store(tmp_path_factory: pytest.TempPathFactory, _mlflow_template: Path) -> Callable:
    """``make(label, sweep_text)``: a new store holding the sweep's experiment and parent run.

    Returns ``(uri, tracking, spec, experiment_id, parent_run_id)``, for tests that plant trial runs.
    """
    from sweep.spec import parse_spec
    from sweep.tracking import Tracking

    def make(label: str, sweep_text: str):
        db = tmp_path_factory.mktemp(label) / "mlflow.db"
        shutil.copy(_mlflow_template, db)
        uri = f"sqlite:///{db}"
        spec = parse_spec(sweep_text)
        tracking = Tracking(uri)
        tracking.prepare()
        exp = tracking.experiment_id(spec.name)
        return uri, tracking, spec, exp, tracking.parent_run(exp, spec)

    return make


@pytest.fixture
def tracking_uri(tmp_path: Path, _mlflow_template: Path) -> str:
    """A fresh SQLite MLflow store in the test's temporary directory."""
    db = tmp_path / "store" / "mlflow.db"
    db.parent.mkdir()
    shutil.copy(_mlflow_template, db)
    return f"sqlite:///{db}"


@pytest.fixture
def ray_local() -> Iterator[None]:
    """A real local Ray with 2 CPUs, started once and shared by the session's tests.

    A test that needs another cluster (the multi-node test) shuts it down; the next test that
    asks for this fixture starts it again.
    """
    import ray

    if not ray.is_initialized():
        ray.init(num_cpus=2, include_dashboard=False, logging_level="WARNING", log_to_driver=False)
    yield


@pytest.fixture
def write_sweep(tmp_path: Path) -> Callable[..., Path]:
    """Write a sweep file (dedented YAML text) into the test's directory and return its path."""

    def write(text: str, name: str = "sweep.yaml") -> Path:
        path = tmp_path / name
        path.write_text(textwrap.dedent(text))
        return path

    return write


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    try:
        import ray

        if ray.is_initialized():
            ray.shutdown()
    except ImportError:  # pragma: no cover
        pass
