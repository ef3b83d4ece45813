"""MLflow as the system of record: the run schema, trial logging, and the look-ups resume relies on.

The schema is a contract (documented in docs/sweep.md); the analysis code and users' notebooks read it.

* One **experiment** per sweep, named by the sweep file's ``name``.
* One **parent run** per sweep (tag ``sweep.role=parent``), reused by every invocation of the file.
* One **child run** per trial attempt (tag ``sweep.role=trial``, ``mlflow.parentRunId``), with

  - tags ``sweep.name``, ``sweep.trial_key``, ``sweep.cell``, ``sweep.trial``, ``sweep.attempt``,
    ``sweep.worker``, and ``outcome`` = ``completed`` | ``diverged`` | ``failed``;
  - params ``env_id``, ``hashing``, ``m``, ``alpha``, ``lambda``, ``gamma``, ``epsilon``,
    ``episodes``, ``eval_episodes``, ``seed``, ``hash_seed``, the feature settings (``features``,
    ``tilings``, ``bins``, ``low``, ``high``), ``traces``, ``layout``, ``max_episode_steps``,
    ``max_steps``, ``path``, ``env_kwargs`` and ``version`` (the package version);
  - metrics ``episode_return`` / ``episode_length`` (step = episode index, from 0), and
    ``final_score``, ``eval_return_mean``, ``eval_length_mean``, ``steps_per_second``, ``steps``,
    ``seconds``;
  - artifacts ``curve.csv`` and ``config.json``, and ``traceback.txt`` for a failed trial.

Exactly-once: a trial's run is terminated FINISHED only after everything above is logged, so a
FINISHED run with a ``sweep.trial_key`` is a complete result and the only thing resume counts.  Runs
left RUNNING by a lost worker or driver are marked FAILED (tag ``sweep.error``) and not counted.

Nothing here imports Ray: the actors and the driver both call it.
"""

from __future__ import annotations

import contextlib
import csv
import functools
import io
import json
import logging
import math
import os
import random
import re
import socket
import sqlite3
import tempfile
import time
import traceback
import typing
import urllib.parse
import urllib.request
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

from mlflow import MlflowClient
from mlflow.entities import Metric, Param, Run, RunStatus, RunTag, ViewType
from mlflow.exceptions import MlflowException
from sqlalchemy import event
from sqlalchemy.pool import Pool

from sweep.spec import SweepSpec, Trial
from sweep.store_uri import DEFAULT_TRACKING_URI, TrackingError, resolve_tracking_uri, sqlite_path
from trials.config import SETTINGS, TrialConfig, TrialResult, setting

__all__ = [
    "DEFAULT_TRACKING_URI",
    "Tracking",
    "TrackingError",
    "StoreDamaged",
    "check_sqlite_store",
    "store_damage",
    "resolve_tracking_uri",
    "browse_hint",
    "experiment_url",
    "slug",
    "trial_params",
    "resume_conflicts",
    "LEGACY_PARAMS",
    "package_version",
    "retrying",
    "TAG_NAME",
    "TAG_ROLE",
    "TAG_KEY",
    "TAG_CELL",
    "TAG_TRIAL",
    "TAG_ATTEMPT",
    "TAG_WORKER",
    "TAG_ERROR",
    "TAG_OUTCOME",
    "TAG_PARENT",
    "TAG_CLAIM",
    "CLAIM_LOST",
    "TRIAL_ARTIFACTS",
]

TAG_NAME = "sweep.name"
TAG_ROLE = "sweep.role"
TAG_KEY = "sweep.trial_key"
TAG_CELL = "sweep.cell"
TAG_TRIAL = "sweep.trial"
TAG_ATTEMPT = "sweep.attempt"
TAG_WORKER = "sweep.worker"
TAG_ERROR = "sweep.error"
TAG_DUPLICATE = "sweep.duplicate_of"
TAG_CLAIM = "sweep.claim"  # on the parent run: a token of the driver invocation that holds the sweep
TAG_ONLY = "sweep.only"  # the part of the grid the last invocation ran (`sweep run --only`); "" for all of it
TAG_OUTCOME = "outcome"
TAG_PARENT = "mlflow.parentRunId"
TAG_RUN_NAME = "mlflow.runName"
TAG_NOTE = "mlflow.note.content"
# MLflow 3's UI opens an experiment on the page its kind names; without it, on the GenAI traces page
# ("Send your first trace"), with the runs a click away.  Trials are model training.
TAG_EXPERIMENT_KIND = "mlflow.experimentKind"
EXPERIMENT_KIND = "custom_model_development"


def experiment_tags(name: str) -> dict[str, str]:
    """The tags of a sweep's experiment: its name, and the kind that opens the UI on the runs table."""
    return {TAG_NAME: name, TAG_EXPERIMENT_KIND: EXPERIMENT_KIND}


_MAX_METRICS = 1000  # MLflow's per-request limit for log_batch
# A logged metric point costs ~60 us of CPU in MLflow's SQL store, about as much as 100 Mountain Car
# agent steps: a learned policy's whole episode.  "auto" thins the per-episode history to this many
# points per metric (every k-th episode, the last always), which draws a learning curve in the UI
# while curve.csv keeps every episode.
EPISODE_METRIC_POINTS = 250
_MAX_TAG = 5000
TRIAL_ARTIFACTS = ("curve.csv", "config.json")
"""The artifacts without which a FINISHED trial run is not a complete result."""
CLAIM_LOST = "another driver has taken over the sweep"

T = TypeVar("T")


class StoreDamaged(TrackingError):
    """The store cannot be used at all: its database is corrupt, or its disk is full."""


PROBE_SECONDS = 10.0
"""How long the integrity probe of an SQLite store may read before it gives up and trusts the file.
``PRAGMA quick_check`` reads every page: about a second for a few hundred MB."""

# What SQLite and the OS say when a store is past retrying, whoever meets it (driver or actor).
_CORRUPT = ("database disk image is malformed", "file is not a database", "file is encrypted or is not a database")
_FULL = ("database or disk is full", "no space left on device", "disk quota exceeded", "file too large")


def store_damage(text: str) -> str | None:
    """ "corrupt" or "full" if an error message says the store is unusable (a retry cannot help), else None."""
    low = text.lower()
    if any(s in low for s in _CORRUPT):
        return "corrupt"
    if any(s in low for s in _FULL) or "[errno 28]" in low or "[errno 122]" in low:
        return "full"
    return None


def damage_message(uri: str, kind: str, detail: str) -> str:
    """The one line a user reads when the store is unusable."""
    detail = " ".join(detail.split())[:200]
    if kind == "full":
        return (
            f"the store {uri} ran out of disk space ({detail}); free some space and run the same command again "
            "to resume (the trials that finished are kept)"
        )
    return (
        f"the store {uri} is damaged ({detail}); restore it from a copy, or check it with "
        "sqlite3 FILE 'PRAGMA integrity_check' (sqlite3's .recover can save what is readable)"
    )


def check_sqlite_store(path: Path, budget: float = PROBE_SECONDS) -> None:
    """Raise ``StoreDamaged`` if the SQLite file at ``path`` is not a sound database (``PRAGMA quick_check``).

    A missing or empty file is fine (MLflow creates the store).  The check reads at most ``budget``
    seconds; a file that takes longer is trusted.
    """
    try:
        if path.stat().st_size == 0:
            return
    except OSError:
        return
    uri = f"sqlite:///{path}"
    try:
        con = sqlite3.connect(f"file:{path}?mode=ro", uri=True, timeout=5)
    except sqlite3.Error as err:
        raise StoreDamaged(damage_message(uri, store_damage(str(err)) or "corrupt", str(err))) from None
    deadline = time.monotonic() + budget
    con.set_progress_handler(lambda: int(time.monotonic() > deadline), 10_000)
    try:
        rows = con.execute("PRAGMA quick_check(1)").fetchall()
    except sqlite3.OperationalError as err:
        if "interrupted" in str(err) or "locked" in str(err) or "busy" in str(err):
            return  # too big to check in the budget, or a writer holds it: MLflow will tell
        raise StoreDamaged(damage_message(uri, store_damage(str(err)) or "corrupt", str(err))) from None
    except sqlite3.DatabaseError as err:
        raise StoreDamaged(damage_message(uri, "corrupt", str(err))) from None
    except UnicodeDecodeError:  # SQLite's report quotes a damaged page's bytes
        raise StoreDamaged(damage_message(uri, "corrupt", "quick_check found damaged pages")) from None
    finally:
        con.close()
    if rows and rows[0][0] != "ok":
        raise StoreDamaged(damage_message(uri, "corrupt", f"quick_check: {rows[0][0]!r}"))


# ---------------------------------------------------------------------------------- store URIs


def slug(name: str) -> str:
    """A file-name-safe form of a sweep or environment name."""
    return re.sub(r"[^A-Za-z0-9_.-]+", "-", name).strip("-") or "sweep"


@event.listens_for(Pool, "checkout")
def _wal_commits_without_fsync(dbapi_connection: Any, connection_record: Any, proxy: Any) -> None:
    """On an SQLite store in WAL mode (``Tracking.prepare`` sets it), commit with ``synchronous=NORMAL``.

    Why: with the default FULL, every commit waits for an fsync of the WAL; on this machine's disk
    that was 40-100 ms of each trial's logging, time in which the worker's core sat idle (measured:
    94-160 ms of wall time a trial against 57-64 ms). In WAL mode NORMAL cannot corrupt the database;
    a power loss or OS crash may lose the last commits, which resume then runs again (a trial counts
    only once its FINISHED commit is in the store). A crash of the program itself loses nothing.
    """
    # At checkout, not at connect: MLflow opens its pooled connections before ``prepare`` sets WAL.
    if not isinstance(dbapi_connection, sqlite3.Connection) or connection_record.info.get("wal_normal"):
        return
    cursor = dbapi_connection.cursor()
    try:
        # A connection opened before the switch to WAL reports its old mode until it next reads.
        cursor.execute("SELECT count(*) FROM sqlite_master").fetchone()
        if str(cursor.execute("PRAGMA journal_mode").fetchone()[0]).lower() == "wal":
            cursor.execute("PRAGMA synchronous=NORMAL")
            connection_record.info["wal_normal"] = True
    finally:
        cursor.close()


@contextlib.contextmanager
def store_lock(db: Path) -> Iterator[None]:
    """An exclusive advisory lock (``flock``) on ``<db>.lock``, for steps that must not interleave
    between processes on one SQLite store: its creation and migration, and a sweep's parent run.

    The lock file stays; it is empty, and holding no lock costs nothing.  ``flock`` is released when
    the process dies, so a killed driver never leaves the store locked.
    """
    import fcntl

    db.parent.mkdir(parents=True, exist_ok=True)
    with open(db.with_name(db.name + ".lock"), "a") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def experiment_url(server: str, experiment_id: str | None) -> str:
    """The MLflow UI page of an experiment, on its runs table.

    MLflow 3.18's UI picks an experiment's view from the URL's ``workflowType`` (or the browser's
    stored choice, GenAI by default), not from the ``mlflow.experimentKind`` tag (measured in headless
    Chromium, tests/test_browser.py), so the link names the training view.
    """
    base = server.rstrip("/")
    page = f"/#/experiments/{experiment_id}" if experiment_id else "/#/experiments"
    return f"{base}{page}?workflowType=machine_learning"


def browse_hint(uri: str, experiment_id: str | None = None) -> str:
    """How a user browses the store: the command for a database, the address for a server."""
    if uri.startswith(("http://", "https://")):
        return f"open {experiment_url(uri, experiment_id)}"
    return f"mlflow ui --backend-store-uri {uri}   (then open {experiment_url('http://127.0.0.1:5000', experiment_id)})"


# -------------------------------------------------------------------------------------- retries


def _transient(err: BaseException) -> bool:
    text = str(err).lower()
    if "database is locked" in text or "database is busy" in text:
        return True
    if isinstance(err, MlflowException):
        return err.error_code == "TEMPORARILY_UNAVAILABLE"
    return isinstance(err, ConnectionError | TimeoutError)


def retrying(fn: Callable[..., T], *args: Any, attempts: int = 8, **kwargs: Any) -> T:
    """Call ``fn``, retrying transient store errors (SQLite "database is locked", a busy server).

    SQLite serialises writers; MLflow already waits 20 s on a lock (``busy_timeout``), so a retry
    here is for the rare longer contention, with jittered exponential back-off.
    """
    for attempt in range(attempts):
        try:
            return fn(*args, **kwargs)
        except Exception as err:
            if attempt == attempts - 1 or not _transient(err):
                raise
            time.sleep(min(10.0, 0.2 * 2**attempt) * (0.5 + random.random()))
    raise AssertionError("unreachable")


# ----------------------------------------------------------------------------------- the schema


@functools.cache
def package_version() -> str:
    """The installed package's version, or pyproject.toml's when running from a source tree."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("hashsarsa")
    except PackageNotFoundError:
        import tomllib

        pyproject = Path(__file__).resolve().parents[1] / "pyproject.toml"
        try:
            return str(tomllib.loads(pyproject.read_text())["project"]["version"])
        except (OSError, KeyError, tomllib.TOMLDecodeError):
            return "unknown"


def _param(v: Any) -> str:
    if v is None:
        return "None"
    if isinstance(v, tuple | list | dict):
        return json.dumps(list(v) if isinstance(v, tuple) else v, sort_keys=True)
    if isinstance(v, float):
        return repr(v)
    return str(v)


def trial_params(config: TrialConfig, feature_kind: str = "tiles") -> dict[str, str]:
    """The MLflow params of a trial: one per ``trials.config.SETTINGS`` entry, under its param name
    (``lambda``, not ``lambda_``), plus ``features`` (the kind) and ``version``; values as strings.

    Real-valued settings are logged as floats (``alpha: 1`` is ``1.0``), so that the param does not
    depend on how the file spelled the number.
    """
    out = {}
    for s in SETTINGS:
        v = config.resolved_hash_seed if s.field == "hash_seed" else getattr(config, s.field)
        if s.type is float:
            v = float(v)
        elif typing.get_origin(s.type) is dict:
            v = dict(v)
        out[s.param] = _param(v)
    out["features"] = feature_kind
    out["version"] = package_version()
    return out


LEGACY_PARAMS = {s.param: s.legacy for s in SETTINGS if s.legacy is not None}
"""param -> the value a stored run that lacks the param ran with (it was recorded before the setting
existed): ``trace_threshold`` is ``0.01``, the cut-off of the learner before exact traces.  Reads of
trial runs (``Tracking.trial_runs``) fill these in, so that resume compares an old run's real setting
with the file's; the report should fill missing params from here before ``trial_params(TrialConfig())``."""


def result_metrics(result: TrialResult) -> dict[str, float]:
    """The summary metrics of a trial (NaN-free: a value that does not exist is left out)."""
    out = {
        "steps_per_second": float(result.steps_per_second),
        "steps": float(result.steps),
        "seconds": float(result.seconds),
        "episodes_run": float(result.episode_returns.size),
    }
    if result.episode_returns.size:
        out["final_score"] = result.final_score(500)
    if result.eval_returns.size:
        out["eval_return_mean"] = float(result.eval_returns.mean())
        out["eval_length_mean"] = float(result.eval_lengths.mean())
    if result.diverged_episode is not None:
        out["diverged_episode"] = float(result.diverged_episode)
    for k, v in result.extra.items():  # learner-specific numbers, e.g. Atari frames
        if k not in out and isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v):
            out[k] = float(v)
    return out


def curve_csv(result: TrialResult) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["episode", "return", "length"])
    for i, (r, n) in enumerate(zip(result.episode_returns.tolist(), result.episode_lengths.tolist(), strict=True)):
        w.writerow([i, repr(float(r)), int(n)])
    return buf.getvalue()


def config_document(spec_name: str, trial: Trial, feature_kind: str, attempt: int) -> dict[str, Any]:
    d = {setting(k).param: v for k, v in trial.config.to_dict().items()}
    return {
        "sweep": spec_name,
        "trial_key": trial.key,
        "cell": trial.cell,
        "trial": trial.index,
        "attempt": attempt,
        "features": feature_kind,
        "version": package_version(),
        "config": d,
    }


def _chunks(items: list[T], n: int) -> Iterator[list[T]]:
    for i in range(0, len(items), n):
        yield items[i : i + n]


def _now_ms() -> int:
    return int(time.time() * 1000)


# ------------------------------------------------------------------------------------ the store


@dataclass
class TrialRecord:
    """What one trial attempt produced, as the driver sees it (no arrays)."""

    key: str
    status: str  # "completed" | "diverged" | "failed" | "skipped" | "lost"
    run_id: str | None = None
    steps: int = 0
    seconds: float = 0.0
    metrics: dict[str, float] | None = None
    error: str | None = None
    log_seconds: float = 0.0  # worker time spent on MLflow for this trial


class Tracking:
    """An MLflow store, with the sweep's reads and writes on it.  Every call retries transient errors."""

    def __init__(self, uri: str, probe: bool = True) -> None:
        self.uri = uri
        path = sqlite_path(uri)
        if probe and path is not None:
            check_sqlite_store(path)  # before MLflow, which retries a malformed database for minutes
        # MlflowClient opens the store at once, creating and migrating a new SQLite database: under
        # the store's lock, so that drivers and actors starting together do not migrate it twice.
        with store_lock(path) if path is not None else contextlib.nullcontext():
            self.client = MlflowClient(tracking_uri=uri)
        # MLflow logs every failed SQL statement with its traceback before it raises; the sweep names each
        # such error in one line where it catches it, so the tracebacks (thousands on a full disk) are noise.
        logging.getLogger("mlflow.store.db.utils").setLevel(logging.CRITICAL)

    def _call(self, name: str, *args: Any, **kwargs: Any) -> Any:
        return retrying(getattr(self.client, name), *args, **kwargs)

    # -- experiments and the parent run ------------------------------------------------------

    def prepare(self) -> None:
        """Open the store (creating an SQLite database) and set SQLite to WAL mode.

        WAL lets the UI and the driver read while an actor writes; the mode is kept in the file.
        Creating a database runs MLflow's schema migrations, which two processes must not run at
        once (they crash each other, and can leave the schema half-migrated): creation happens
        under an exclusive lock on ``<database>.lock`` beside it.
        """
        path = sqlite_path(self.uri)
        if path is None:
            retrying(self.client.search_experiments, max_results=1)
            return
        with store_lock(path):
            retrying(self.client.search_experiments, max_results=1)
            if path.exists():
                import sqlite3

                con = sqlite3.connect(path, timeout=30)
                try:
                    con.execute("PRAGMA journal_mode=WAL")
                finally:
                    con.close()

    def experiment_id(self, name: str, create: bool = True) -> str | None:
        exp = self._call("get_experiment_by_name", name)
        if exp is not None:
            if exp.lifecycle_stage == "deleted":
                raise TrackingError(
                    f"experiment {name!r} is deleted but still in the store; restore it "
                    f"(mlflow experiments restore --experiment-id {exp.experiment_id}), purge it "
                    f"(mlflow gc --backend-store-uri {self.uri}), or give the sweep a new name"
                )
            if create and exp.tags.get(TAG_EXPERIMENT_KIND) != EXPERIMENT_KIND:  # made by an older version
                self._call("set_experiment_tag", exp.experiment_id, TAG_EXPERIMENT_KIND, EXPERIMENT_KIND)
            return exp.experiment_id
        if not create:
            return None
        location = None
        path = sqlite_path(self.uri)
        if path is not None:
            # Artifacts beside the database rather than under the driver's working directory.
            location = (path.parent / "mlruns" / slug(name)).resolve().as_uri()
        try:
            return self._call("create_experiment", name, artifact_location=location, tags=experiment_tags(name))
        except MlflowException as err:  # another driver created it first
            exp = self._call("get_experiment_by_name", name)
            if exp is None:
                raise TrackingError(f"cannot create experiment {name!r}: {err}") from err
            return exp.experiment_id

    def parent_run(self, experiment_id: str, spec: SweepSpec, only: str = "") -> str:
        """The sweep's parent run (created on first use), set RUNNING for this invocation, which runs
        the part of the grid that ``only`` names (``sweep run --only``; "" for all of it)."""
        path = sqlite_path(self.uri)
        with store_lock(path) if path is not None else contextlib.nullcontext():
            # Under the lock, so that two drivers starting together find or make one parent run.
            return self._parent_run(experiment_id, spec, only)

    def _parent_run(self, experiment_id: str, spec: SweepSpec, only: str) -> str:
        run_id = self.find_parent(experiment_id)
        tags = {
            TAG_NAME: spec.name,
            TAG_ROLE: "parent",
            "sweep.trials": str(len(spec.trials)),
            "sweep.file": spec.source or "",
            TAG_ONLY: only,
        }
        if spec.description:
            tags[TAG_NOTE] = spec.description
        if run_id is not None:
            self._call("update_run", run_id, status="RUNNING")
            self._call("log_batch", run_id, tags=[RunTag(k, v) for k, v in tags.items()])
        else:
            run = self._call("create_run", experiment_id, tags=tags, run_name=spec.name)
            run_id = run.info.run_id
        self._call("log_text", run_id, spec.text, "sweep.yaml")
        return run_id

    def find_parent(self, experiment_id: str) -> str | None:
        runs = self.search(experiment_id, f"tags.`{TAG_ROLE}` = 'parent'", order_by=["attributes.start_time ASC"])
        return runs[0].info.run_id if runs else None

    def log_artifact(self, run_id: str, path: str, artifact_path: str | None = None) -> None:
        """Log the local file ``path`` on run ``run_id`` (under ``artifact_path``), with retries."""
        self._call("log_artifact", run_id, path, artifact_path)

    def end_parent(self, run_id: str, status: str, metrics: dict[str, float]) -> None:
        ts = _now_ms()
        self._call("log_batch", run_id, metrics=[Metric(k, float(v), ts, 0) for k, v in metrics.items()])
        self._call("set_terminated", run_id, status)

    # -- searching ------------------------------------------------------------------------------

    def search(self, experiment_id: str, filter_string: str = "", order_by: list[str] | None = None) -> list[Run]:
        """Every matching run, across pages."""
        out: list[Run] = []
        token = None
        while True:
            page = self._call(
                "search_runs",
                [experiment_id],
                filter_string=filter_string,
                run_view_type=ViewType.ACTIVE_ONLY,
                max_results=10_000,
                order_by=order_by,
                page_token=token,
            )
            out.extend(page)
            token = page.token
            if not token:
                return out

    def trial_runs(self, experiment_id: str, key: str | None = None) -> list[Run]:
        """Every trial run of the experiment (or of one trial key), oldest first.

        A param that a run lacks because it was recorded before the setting existed is filled in
        with the value it ran with (``LEGACY_PARAMS``), so that resume's comparison is honest.
        """
        f = f"tags.`{TAG_ROLE}` = 'trial'"
        if key is not None:
            f += f" and tags.`{TAG_KEY}` = '{_quote(key)}'"
        runs = self.search(experiment_id, f, order_by=["attributes.start_time ASC"])
        for run in runs:
            if run.data.params:  # a run recorded before a setting existed ran with its legacy value
                for k, v in LEGACY_PARAMS.items():
                    run.data.params.setdefault(k, v)
        return runs

    def mark_lost(self, runs: Iterable[Run], reason: str, status: str = "FAILED") -> int:
        """Terminate runs a lost attempt left RUNNING; they are never counted as results."""
        n = 0
        for run in runs:
            if run.info.status != "RUNNING":
                continue
            self._call(
                "log_batch",
                run.info.run_id,
                tags=[RunTag(TAG_OUTCOME, "failed"), RunTag(TAG_ERROR, reason[:_MAX_TAG])],
            )
            self._call("set_terminated", run.info.run_id, status)
            n += 1
        return n

    def deduplicate(self, experiment_id: str) -> int:
        """Keep the first FINISHED run of each trial key and demote any later one to KILLED.

        The driver never runs two attempts of a trial at once, so this finds nothing unless two
        drivers ran the same sweep together or a node was cut off but kept running.
        """
        first: dict[str, str] = {}
        n = 0
        for run in self.trial_runs(experiment_id):
            if run.info.status != "FINISHED":
                continue
            key = run.data.tags.get(TAG_KEY, "")
            if key not in first:
                first[key] = run.info.run_id
                continue
            self._call("log_batch", run.info.run_id, tags=[RunTag(TAG_DUPLICATE, first[key])])
            self._call("set_terminated", run.info.run_id, "KILLED")
            n += 1
        return n

    # -- one trial attempt (called in the actor) ---------------------------------------------

    def start_trial(
        self, experiment_id: str, parent_id: str, spec_name: str, trial: Trial, attempt: int, feature_kind: str
    ) -> str:
        tags = {
            TAG_PARENT: parent_id,
            TAG_NAME: spec_name,
            TAG_ROLE: "trial",
            TAG_KEY: trial.key,
            TAG_CELL: trial.cell,
            TAG_TRIAL: str(trial.index),
            TAG_ATTEMPT: str(attempt),
            TAG_WORKER: f"{socket.gethostname()}:{os.getpid()}",
        }
        run = self._call("create_run", experiment_id, tags=tags, run_name=trial.name or trial.key)
        run_id = run.info.run_id
        params = [Param(k, v) for k, v in trial_params(trial.config, feature_kind).items()]
        self._call("log_batch", run_id, params=params)
        return run_id

    def finish_trial(
        self,
        run_id: str,
        spec_name: str,
        trial: Trial,
        result: TrialResult,
        attempt: int,
        feature_kind: str,
        every: int = 0,
        claim: tuple[str, str] | None = None,
    ) -> dict[str, float]:
        """Log a trial's result and terminate its run FINISHED: the commit point of the trial.

        ``every`` > 1 logs the per-episode metrics of every ``every``-th episode and the last, 1 every episode;
        ``every`` = 0 (the default, as a sweep file's ``episode_metrics_every: auto``) chooses it so that at most
        ``EPISODE_METRIC_POINTS`` points are logged per metric.  The sweep's worker passes the file's setting; the
        default is what a trial planted by a test or a benchmark logs, the same as a sweep does by default (with
        1, a planted 600-episode trial took five times the CPU of one logged as sweeps log it).
        ``claim``: see ``check_commit``.
        """
        ts = _now_ms()
        summary = result_metrics(result)
        metrics = [Metric(k, v, ts, 0) for k, v in summary.items()]
        returns = result.episode_returns.tolist()
        lengths = result.episode_lengths.tolist()
        if every == 0:
            every = max(1, -(-len(returns) // EPISODE_METRIC_POINTS))
        steps = list(range(0, len(returns), every))
        if returns and steps[-1] != len(returns) - 1:
            steps.append(len(returns) - 1)
        metrics += [Metric("episode_return", float(returns[i]), ts, i) for i in steps]
        metrics += [Metric("episode_length", float(lengths[i]), ts, i) for i in steps]
        files = {
            "curve.csv": curve_csv(result),
            "config.json": json.dumps(config_document(spec_name, trial, feature_kind, attempt), indent=2),
        }
        chunks = list(_chunks(metrics, _MAX_METRICS))
        self.log_files(run_id, files)
        for i, chunk in enumerate(chunks):
            tags = [RunTag(TAG_OUTCOME, result.outcome)] if i == len(chunks) - 1 else []
            self._call("log_batch", run_id, metrics=chunk, tags=tags)
        self.check_commit(run_id, claim)
        self._call("set_terminated", run_id, "FINISHED")
        return summary

    def check_commit(self, run_id: str, claim: tuple[str, str] | None = None) -> None:
        """Raise TrackingError unless trial run ``run_id`` may now be terminated FINISHED.

        The exactly-once rules of a FINISHED run, in one place:

        * the run is still RUNNING: a driver that took its attempt for lost (and marked it FAILED) has
          run, or will run, the trial again, and finishing it would make a second FINISHED run;
        * its artifacts are in the artifact store (a FINISHED run is a complete result);
        * ``claim`` = (parent run id, token): the driver that started the attempt still holds the sweep.
          One that was paused past its heartbeat (a suspended laptop) may have been replaced by a
          driver on another host, which runs these trials itself (``CLAIM_LOST`` in the message).
        """
        run = self._call("get_run", run_id)
        if run.info.status != "RUNNING":
            raise TrackingError(f"run {run_id} was terminated by a driver while its trial ran")
        if self.artifacts_missing([run]):
            raise TrackingError(f"the artifacts of run {run_id} are not in {run.info.artifact_uri} after logging")
        if claim is not None:
            parent_id, token = claim
            holder = self._call("get_run", parent_id).data.tags.get(TAG_CLAIM, "")
            if holder != token:
                raise TrackingError(f"{CLAIM_LOST}: run {run_id} is left unfinished")

    def artifacts_missing(self, runs: Iterable[Run]) -> list[Run]:
        """The runs among ``runs`` whose ``TRIAL_ARTIFACTS`` are not all in the artifact store.

        Local artifact stores (``file:``, the SQLite default beside the database) are checked with a
        ``stat`` per file; others with one listing per run.
        """
        from concurrent.futures import ThreadPoolExecutor

        def complete(run: Run) -> bool:
            root = run.info.artifact_uri or ""
            # A server's served artifacts are "mlflow-artifacts:/..." (one slash): not a local path.
            if urllib.parse.urlparse(root).scheme in ("", "file"):
                base = Path(urllib.parse.unquote(urllib.parse.urlparse(root).path) if "://" in root else root)
                return all((base / name).is_file() for name in TRIAL_ARTIFACTS)
            return set(TRIAL_ARTIFACTS) <= {f.path for f in self._call("list_artifacts", run.info.run_id)}

        runs = list(runs)
        with ThreadPoolExecutor(8) as pool:  # a server answers one listing per request
            return [run for run, ok in zip(runs, pool.map(complete, runs), strict=True) if not ok]

    def demote_without_artifacts(self, runs: Iterable[Run]) -> int:
        """Mark FAILED every FINISHED trial run whose artifacts are gone (``mlruns/`` removed): it is no
        longer a complete result, so resume runs its trial again.  Returns how many."""
        done = [r for r in runs if r.info.status == "FINISHED"]
        n = 0
        for run in self.artifacts_missing(done):
            why = f"its artifacts ({', '.join(TRIAL_ARTIFACTS)}) are missing from {run.info.artifact_uri}"
            self._call("log_batch", run.info.run_id, tags=[RunTag(TAG_OUTCOME, "failed"), RunTag(TAG_ERROR, why)])
            self._call("set_terminated", run.info.run_id, "FAILED")
            n += 1
        return n

    def fail_trial(
        self, run_id: str, spec_name: str, trial: Trial, err: BaseException, attempt: int, feature_kind: str
    ) -> str:
        """Record a trial that raised: FAILED, with its traceback."""
        tb = "".join(traceback.format_exception(err))
        self.log_files(
            run_id,
            {
                "traceback.txt": tb,
                "config.json": json.dumps(config_document(spec_name, trial, feature_kind, attempt), indent=2),
            },
        )
        message = f"{type(err).__name__}: {err}"
        self._call("log_batch", run_id, tags=[RunTag(TAG_OUTCOME, "failed"), RunTag(TAG_ERROR, message[:_MAX_TAG])])
        self._call("set_terminated", run_id, "FAILED")
        return message

    def log_files(self, run_id: str, files: dict[str, str]) -> None:
        """Text artifacts at the run's root, in one request: each ``log_text`` looks the run up again."""
        with tempfile.TemporaryDirectory(prefix="sweep-artifacts-") as tmp:
            for name, text in files.items():
                Path(tmp, name).write_text(text, encoding="utf-8")
            self._call("log_artifacts", run_id, tmp)

    def read_curve(self, run_id: str, artifact_uri: str | None = None) -> dict[str, list]:
        """A FINISHED trial's ``curve.csv`` (``curve_csv``): ``episode``, ``return`` and ``length`` columns.

        ``artifact_uri``: the run's, as ``search_runs`` lists it.  Where that is a directory on this machine (a
        ``file:`` URI, the default beside an SQLite store), the file is read where it is: asking the store for it
        looks the run up and copies the file first, about 5 times the CPU, which a report of hundreds of Atari
        trials paid once per trial.  Any other URI (a tracking server's ``mlflow-artifacts:``) goes through the
        store, as before."""
        folder = local_artifact_dir(artifact_uri)
        if folder is not None:
            with open(folder / "curve.csv", newline="") as f:
                rows = list(csv.DictReader(f))
        else:
            with tempfile.TemporaryDirectory(prefix="sweep-curve-") as tmp:
                local = self._call("download_artifacts", run_id, "curve.csv", tmp)
                with open(local, newline="") as f:
                    rows = list(csv.DictReader(f))
        return {
            "episode": [int(r["episode"]) for r in rows],
            "return": [float(r["return"]) for r in rows],
            "length": [int(r["length"]) for r in rows],
        }

    def status(self, run_id: str) -> str:
        return self._call("get_run", run_id).info.status


def local_artifact_dir(artifact_uri: str | None) -> Path | None:
    """The directory on this machine that a run's artifact URI names (``file:`` or a plain absolute path), else
    None (no URI, or one of a server or a cloud store, which only MLflow can read)."""
    if not isinstance(artifact_uri, str) or not artifact_uri:
        return None
    parsed = urllib.parse.urlparse(artifact_uri)
    if parsed.scheme == "file" and parsed.netloc in ("", "localhost"):
        return Path(urllib.request.url2pathname(parsed.path))
    if parsed.scheme == "" and Path(artifact_uri).is_absolute():
        return Path(artifact_uri)
    return None


def _quote(value: str) -> str:
    if "'" in value:
        raise TrackingError(f"value {value!r} cannot be used in an MLflow filter (it holds a quote)")
    return value


def resume_conflicts(spec: SweepSpec, runs: Iterable[Run]) -> list[str]:
    """Why the file cannot resume over the trial runs already stored under its name ([] if it can).

    Two ways a sweep's FINISHED results would stop matching its file, each refused:

    * a trial key whose FINISHED run was recorded with other settings (``episodes`` changed);
    * a FINISHED run of a grid cell the file no longer has.  Editing a scalar (``alpha: 0.5`` ->
      ``0.2``) or dropping a value from an axis changes the cells, not the settings of a key, and
      would leave the experiment mixing the two.  Growing a sweep (more values, more trials) is fine.

    Params that a run lacks because they did not exist when it ran are compared at their
    ``LEGACY_PARAMS`` value (``Tracking.trial_runs`` fills them in).
    """
    done = finished(runs)
    by_key = {t.key: t for t in spec.trials}
    cells = set(spec.cells)
    out = []
    for key, run in done.items():
        t = by_key.get(key)
        if t is None:
            cell = run.data.tags.get(TAG_CELL, "")
            if cell and cell not in cells:
                out.append(f"{cell} has FINISHED trials, and the file no longer has that grid cell")
            continue
        for k, v in trial_params(t.config, spec.feature_kind).items():
            have = run.data.params.get(k, LEGACY_PARAMS.get(k))
            if k != "version" and have is not None and have != v:
                out.append(f"{key}: {k} was {have}, the file now gives {v}")
                break
    return out


def finished(runs: Iterable[Run]) -> dict[str, Run]:
    """The FINISHED run of each trial key (the first, should there ever be two)."""
    out: dict[str, Run] = {}
    for run in runs:
        if run.info.status == RunStatus.to_string(RunStatus.FINISHED):
            out.setdefault(run.data.tags.get(TAG_KEY, ""), run)
    return out
