"""The sweep driver: trial actors on Ray core, MLflow as the record that resume reads.

One ``TrialWorker`` actor per CPU slot runs work units (a few trials in a row, sized to take a
couple of seconds) and logs each trial straight to MLflow.  The driver keeps at most
``max_concurrent`` actors, hands out units with ``ray.wait``, polls the actors' progress for the
progress bar, and replaces an actor whose worker process or node died, running the trial it lost
again up to the sweep's ``max_retries``.

``Driver.run`` has three steps: *resume* (read the store, refuse a conflicting file or a second live
driver, claim the sweep), *execute* (Ray and the actors; Ctrl-C and SIGTERM stop it cleanly) and
*finish* (check that the results are really in the store, end the parent run, print the summary).
What a person sees is formatted by ``sweep.console``.

The concerns it draws on each have a module of their own: ``sweep.probes`` (the Ray address and the
tracking server, checked before anything is touched), ``sweep.processes`` (the stop signals, and whether
a driver process lives), ``sweep.claims`` (who runs a sweep: the parent run's claim and heartbeat),
``sweep.worker`` (the trial actor) and ``sweep.tracking`` (the store, and the commit rules).  The
constructor does no I/O; ``run`` starts with those checks.

Ray core rather than Ray Tune: the record of what has run is MLflow, which the driver reads to
resume and the actors write to directly; Tune keeps its own experiment state (which on a
multi-node cluster needs shared storage) and its trial model adds nothing to a fixed grid.

Exactly-once: before the sweep starts the driver reads which trial keys already have a FINISHED
run and runs only the others.  A trial's run becomes FINISHED only after all its data is logged.
A retried trial first looks for a FINISHED run of its key (its lost attempt may have finished
after all) and marks the lost attempt's RUNNING run FAILED.  At the end the driver checks that
no key has two FINISHED runs.  While it runs, the driver writes a heartbeat on the parent run, so
that a second driver started on the same sweep is refused instead of doubling the work: on the same
host while the first one's process exists (stopped or not), elsewhere while its heartbeat is recent.
A driver that finds its claim taken (it was paused past its heartbeat) stops, and its workers write
no FINISHED run (``Tracking.check_commit`` holds every rule of the commit point).
"""

from __future__ import annotations

import os
import shlex
import signal
import socket
import sys
import threading
import time
import uuid
from collections import deque
from collections.abc import Collection, Sequence
from dataclasses import dataclass, field
from typing import IO, Any

import ray
from mlflow.entities import RunTag
from ray.exceptions import RayError

from sweep.claims import (
    HEARTBEAT_SECONDS,
    TAG_DRIVER,
    TAG_DRIVER_PROCESS,
    TAG_HEARTBEAT,
    BusyError,
    ClaimLost,
    ConflictError,
    claim_lock,
    holder,
    store_identity,
)
from sweep.console import Console, Live, progress_line, summary_text
from sweep.probes import (
    SERVER_WAIT_SECONDS,
    any_free_agent_port,
    check_ray_address,
    embedded_ray_options,
    wait_for_tracking_server,
)
from sweep.processes import (
    DRAIN_SIGNAL,
    HELD_SIGNALS,
    drain_handler_installed,
    drain_requests,
    gone_here,
    hold_stop_requests,
    is_interrupt,
    kill_if_same,
    process_identity,
    stop_signal,
)
from sweep.spec import SweepSpec, Trial, select_trials
from sweep.tracking import (
    CLAIM_LOST,
    TAG_CLAIM,
    TAG_KEY,
    StoreDamaged,
    Tracking,
    TrackingError,
    TrialRecord,
    browse_hint,
    damage_message,
    finished,
    resume_conflicts,
    retrying,
    sqlite_path,
    store_damage,
)
from sweep.worker import QUIET_URLS, TrialWorker
from trials.episodes import training_share

__all__ = ["Driver", "SweepStats", "UNIT_SECONDS"]

_RESULTS = ("completed", "diverged", "skipped")  # a TrialRecord with a FINISHED run

UNIT_SECONDS = 2.0
"""Target duration of one work unit: long against Ray's per-call cost, short against the tail."""

_POLL_SECONDS = 0.5
_STOP_WAIT_SECONDS = 60.0  # how long a stop waits for killed workers to be gone
_EXIT_GRACE_SECONDS = 2.0  # how long after Ray reports a killed worker dead its process may take to exit
_KILL_AFTER_SECONDS = 2.0  # how long a stopping worker of this host may live on after ray.kill before SIGKILL
_STARTUP_FAILURES = 3  # per slot, before the driver gives up on starting workers


# -------------------------------------------------------------------------------- preflight


# ---------------------------------------------------------------------------------- the actor


# ---------------------------------------------------------------------------------- the driver


@dataclass
class _Slot:
    """One actor and what the driver knows about it."""

    handle: Any
    hello: Any  # ObjectRef of hello(), until it resolves
    info: dict[str, Any] | None = None
    unit: list[tuple[Trial, int, bool]] = field(default_factory=list)
    unit_ref: Any = None
    unit_started: float = 0.0
    status: dict[str, Any] = field(default_factory=dict)
    status_ref: Any = None
    status_sent: float = 0.0


@dataclass
class SweepStats:
    """What one invocation of a sweep did.  ``exit_code``: 0 all trials FINISHED, 1 some failed or
    the results are not in the store (``store_error``), 3 drained (``DRAIN_SIGNAL``: the running trials
    finished, the rest were not started), 130 interrupted."""

    name: str
    total: int
    already_done: int = 0
    completed: int = 0
    diverged: int = 0
    failed: int = 0
    retried: int = 0
    lost_workers: int = 0
    steps: int = 0
    log_seconds: float = 0.0
    compute_seconds: float = 0.0
    trial_seconds: float = 0.0
    wall_seconds: float = 0.0
    interrupted: bool = False
    drained: int = 0  # trials a drain left unstarted
    store_error: str | None = None
    records: dict[str, TrialRecord] = field(default_factory=dict)
    failures: dict[str, str] = field(default_factory=dict)
    parent_run_id: str | None = None
    experiment_id: str | None = None

    @property
    def steps_per_second(self) -> float:
        return self.steps / self.trial_seconds if self.trial_seconds > 0 else 0.0

    @property
    def finished(self) -> int:
        return self.already_done + self.completed + self.diverged

    @property
    def exit_code(self) -> int:
        if self.interrupted:
            return 130
        if self.finished == self.total and self.store_error is None:
            return 0
        return 3 if self.drained and self.failed == 0 and self.store_error is None else 1


class Driver:
    """Runs one sweep: ``Driver(spec, uri).run()``.

    :param spec: a validated sweep.
    :param tracking_uri: a resolved MLflow tracking URI (``tracking.resolve_tracking_uri``).
    :param address: a Ray address (``auto``, ``HOST:PORT``); None starts a fresh private local Ray
        (``embedded_ray_options``), unless ``RAY_ADDRESS`` is set or this process is already connected.
    :param max_concurrent: most trial actors at once (default: the cluster's CPUs).
    :param out: where the progress bar goes (stderr); the summary goes to ``summary_out``.
    :param tracking_wait: how long to wait for a tracking server that is starting (seconds).
    :param only: run only part of the grid, ``["m=100,153", ...]`` (``spec.select_trials``; a bad
        one raises ``SpecError``); counts, the summary and the exit code are then over that part.
    :param carried: trial keys that are done elsewhere (``sweep run --trials-csv``: FINISHED on another
        machine, whose report's trials.csv was committed): not run, and not counted in this part.
    :param trials_csv: the files ``carried`` came from, for the resume command.

    The constructor checks the Ray address and waits for a tracking server before anything is
    written, so that an unreachable one fails in seconds with one line.
    """

    def __init__(
        self,
        spec: SweepSpec,
        tracking_uri: str,
        address: str | None = None,
        max_concurrent: int | None = None,
        out: IO[str] | None = None,
        summary_out: IO[str] | None = None,
        tracking_wait: float = SERVER_WAIT_SECONDS,
        only: Sequence[str] = (),
        carried: Collection[str] = (),
        trials_csv: Sequence[str] = (),
    ) -> None:
        if max_concurrent is not None and max_concurrent < 1:
            raise ValueError("max_concurrent must be >= 1")
        self.spec = spec
        self.only = tuple(only)
        self.trials_csv = tuple(trials_csv)
        # Before anything is touched: a bad --only starts nothing.
        selected = select_trials(spec, self.only)
        self.trials = tuple(t for t in selected if t.key not in carried)
        self.carried = len(selected) - len(self.trials)
        self.uri = tracking_uri
        self.address = address
        self.max_concurrent = max_concurrent
        self.out = out if out is not None else sys.stderr
        self.summary_out = summary_out if summary_out is not None else sys.stdout
        self.tracking_wait = tracking_wait
        self.console = Console(self.out)
        self._ray_address = address or os.environ.get("RAY_ADDRESS") or None
        self.tracking: Tracking | None = None  # opened by run(): the constructor does no I/O
        self.slots: list[_Slot] = []
        self.stats = SweepStats(spec.name, len(self.trials))
        self._queue: deque[tuple[Trial, int, bool]] = deque()
        self._prior_runs: dict[str, int] = {}
        self._lost: dict[str, int] = {}
        self._unit_est: float | None = None
        self._steps_done = 0
        self._t0 = 0.0
        self._beat = 0.0
        self._startup_failures = 0
        self._owns_ray = False
        self._worker_cls: Any = None
        self._experiment_id = ""
        self._parent_id = ""
        self._store_id: tuple[int, ...] | None = None
        self._shielded: dict[int, Any] | None = None
        self._holding = False  # stop requests held by sweep.processes.hold_stop_requests, not by a swap
        self._claim_token = uuid.uuid4().hex
        self._drain_mark = drain_requests()  # a drain request older than this driver is not for it
        self._draining = False

    # -- the whole sweep --------------------------------------------------------------------

    def run(self) -> SweepStats:
        t_start = time.perf_counter()
        self._preflight()
        try:
            todo = self._resume()
            status = self._execute(todo)
            self._finish(status, t_start)
        except TrackingError:
            raise
        except Exception as err:
            # MLflow's and SQLAlchemy's errors from the driver's own reads and writes: one line naming the
            # store, not a traceback through MLflow's internals.
            damage = store_damage(str(err))
            if damage is not None:
                raise StoreDamaged(damage_message(self.uri, damage, _short(err))) from None
            if _is_store_error(err):
                raise TrackingError(f"the store {self.uri} failed: {_short(err)}") from None
            raise
        finally:
            self._unshield()
        return self.stats

    def _preflight(self) -> None:
        """Before the store is touched: a bad Ray address or a server that never answers leaves no run behind."""
        if not ray.is_initialized():
            check_ray_address(self._ray_address)
        wait_for_tracking_server(self.uri, self._print, wait=self.tracking_wait)
        os.environ.setdefault(QUIET_URLS, "true")  # before ray.init: the embedded Ray's workers inherit it
        self.tracking = Tracking(self.uri)

    # -- step 1: resume ---------------------------------------------------------------------

    def _resume(self) -> list[Trial]:
        """Read what the store holds, refuse a conflict or a live driver, and claim the sweep."""
        spec, tr, st = self.spec, self.tracking, self.stats
        tr.prepare()
        self._store_id = store_identity(self.uri)
        self._experiment_id = exp = tr.experiment_id(spec.name) or ""
        self._check_conflicts(tr.trial_runs(exp))
        with claim_lock(self.uri):
            self._check_busy(exp)
            self._parent_id = tr.parent_run(exp, spec, " ".join(self.only))
            self._claim()
        st.parent_run_id, st.experiment_id = self._parent_id, exp
        runs = tr.trial_runs(exp)  # again: until the claim, another driver may have been finishing
        stale = tr.mark_lost(runs, "attempt lost: a previous sweep driver stopped before the trial finished")
        lost = tr.demote_without_artifacts(runs)
        if lost:
            runs = tr.trial_runs(exp)
        todo = self._take_stock(runs)
        self._print(
            f"sweep {spec.name}: {len(self.trials)} trials"
            + (f" (of {len(spec.trials)}; --only {' '.join(self.only)})" if self.only else "")
            + (f" besides {self.carried} done elsewhere (--trials-csv)" if self.carried else "")
            + f", {st.already_done} already FINISHED, {len(todo)} to run"
            + (f" ({stale} stale runs marked FAILED)" if stale else "")
            + (f" ({lost} FINISHED runs whose artifacts are gone marked FAILED, to run again)" if lost else "")
        )
        if todo and drain_handler_installed():
            self._print(
                f"to stop between trials: kill -USR1 {os.getpid()} (the running trials finish, no new one starts); "
                "Ctrl-C stops at once"
            )
        return todo

    def _take_stock(self, runs: list[Any]) -> list[Trial]:
        """Record the trials that have a FINISHED run (skipped this time); return the others."""
        st, done = self.stats, finished(runs)
        for run in runs:
            key = run.data.tags.get(TAG_KEY, "")
            self._prior_runs[key] = self._prior_runs.get(key, 0) + 1
        for t in self.trials:
            if t.key in done:
                run = done[t.key]
                outcome = run.data.tags.get("outcome", "completed")
                st.records[t.key] = TrialRecord(t.key, outcome, run.info.run_id, metrics=dict(run.data.metrics))
        todo = [t for t in self.trials if t.key not in done]
        st.already_done = len(self.trials) - len(todo)
        return todo

    def _check_busy(self, experiment_id: str) -> None:
        """Refuse to run a sweep that another driver holds (``sweep.claims.holder``)."""
        held = holder(self.tracking, experiment_id, self.spec.name)
        if held is not None:
            raise BusyError(held)

    def _claim(self) -> None:
        """Take the sweep: this driver's host:pid, process, claim token and a first heartbeat."""
        now = time.time()
        self._beat = now
        tags = {
            TAG_DRIVER: f"{socket.gethostname()}:{os.getpid()}",
            TAG_DRIVER_PROCESS: process_identity(os.getpid()),
            TAG_CLAIM: self._claim_token,
            TAG_HEARTBEAT: f"{now:.0f}",
        }
        retrying(self.tracking.client.log_batch, self._parent_id, tags=[RunTag(k, v) for k, v in tags.items()])

    def _heartbeat(self) -> None:
        """Every ``HEARTBEAT_SECONDS``: check that this driver still holds the sweep, then say it is alive."""
        now = time.time()
        if now - self._beat < HEARTBEAT_SECONDS:
            return
        self._beat = now
        try:
            tags = retrying(self.tracking.client.get_run, self._parent_id, attempts=2).data.tags
            if tags.get(TAG_CLAIM, self._claim_token) != self._claim_token:
                raise ClaimLost(
                    f"another driver ({tags.get(TAG_DRIVER, '?')}) took over sweep {self.spec.name!r} while this "
                    "one was stopped; this driver stopped without writing results (that driver runs the trials)"
                )
            retrying(
                self.tracking.client.log_batch, self._parent_id, tags=[RunTag(TAG_HEARTBEAT, f"{now:.0f}")], attempts=2
            )
        except ClaimLost:
            raise
        except Exception as err:  # a missed beat only weakens the guard against a second driver
            damage = store_damage(str(err))
            if damage:  # but a full disk or a damaged store stops the sweep, whichever write meets it first
                raise StoreDamaged(damage_message(self.uri, damage, _short(err))) from None
            self._print(f"note: could not record the driver's heartbeat: {_short(err)}")

    def _check_conflicts(self, runs: list[Any]) -> None:
        """Refuse to resume over FINISHED trials that the file no longer describes."""
        diffs = resume_conflicts(self.spec, runs)
        if diffs:
            more = f" (and {len(diffs) - 3} more)" if len(diffs) > 3 else ""
            raise ConflictError(
                f"sweep {self.spec.name!r} already has FINISHED trials that this file does not describe: "
                + "; ".join(diffs[:3])
                + more
                + ". Give the sweep a new name to run the new settings."
            )

    # -- step 2: execute --------------------------------------------------------------------

    def _execute(self, todo: list[Trial]) -> str:
        """Run the trials on Ray; returns the parent run's status (KILLED when interrupted)."""
        if not todo:
            return "FINISHED"
        # Trial 0 of every grid cell, then trial 1 of every cell, ...: a sweep stopped part-way (or
        # read while it runs) then holds every cell at about the same number of trials, a whole
        # figure at lower precision, instead of some cells complete and others empty.
        todo = sorted(todo, key=lambda t: t.index)  # stable: file order within each round
        self._queue.extend((t, self._prior_runs.get(t.key, 0) + 1, False) for t in todo)
        try:
            self._connect()
            self._schedule()
            if self._draining:
                self.stats.drained = len({t.key for t, _, _ in self._queue})
            # Every trial is done: a stop request during Ray's shutdown (seconds) left the parent RUNNING,
            # with no summary, on a sweep whose trials had all FINISHED.  Inside the try: one that comes
            # before the hold is an interrupt, and _finish sees that nothing was left to run.
            self._shield("finishing: the trials are done and the sweep's record is being closed; please wait")
        except BaseException as err:
            if isinstance(err, ClaimLost):
                raise  # the sweep's runs and parent are the other driver's now: touch nothing
            if not is_interrupt(err):
                self._abandon(store_usable=not isinstance(err, StoreDamaged))
                raise
            self.stats.interrupted = True
            self._interrupt()
            return "KILLED"
        finally:
            self._stop_workers()
            if self._owns_ray:
                ray.shutdown()
        return "FINISHED"

    def _connect(self) -> None:
        if ray.is_initialized():
            if self.address:
                self._print("note: already connected to Ray; --address ignored")
        else:
            self._owns_ray = True  # set first: a Ray half-started by an interrupted init is shut down too
            handlers = {sig: signal.getsignal(sig) for sig in (*HELD_SIGNALS, DRAIN_SIGNAL)}
            try:
                if self._ray_address:
                    ray.init(address=self._ray_address)
                else:
                    any_free_agent_port()
                    ray.init(**embedded_ray_options())
            finally:
                # ray.init installs its own SIGTERM handler (sys.exit(15)), and Ray's C++ core one that
                # dumps a stack: put the caller's back, so that SIGTERM stops the sweep as Ctrl-C does.
                if threading.current_thread() is threading.main_thread():
                    for sig, handler in handlers.items():
                        if handler is not None:
                            signal.signal(sig, handler)
        self._worker_cls = ray.remote(TrialWorker).options(num_cpus=1, max_concurrency=2, max_restarts=0)

    def _abandon(self, store_usable: bool = True) -> None:
        """The driver itself failed (no workers could start, the cluster went away, ...): leave
        nothing RUNNING, so that the next run resumes cleanly.

        With the store past use (``StoreDamaged``: corrupt, or its disk full) no write can succeed, and
        on a full disk each one waited out SQLite's lock timeout and the retries, over a minute in all;
        so only the workers are stopped, and the next run's start-up marks what this one left RUNNING.
        """
        self._stop_workers()
        if not store_usable:
            return
        tr = self.tracking
        try:
            running = [r for r in tr.trial_runs(self._experiment_id) if r.info.status == "RUNNING"]
            tr.mark_lost(running, "attempt lost: the sweep driver failed")
            tr.end_parent(self._parent_id, "FAILED", {})
        except Exception:
            pass

    # -- step 2: scheduling -------------------------------------------------------------------------

    def _target(self) -> int:
        cpus = int(ray.cluster_resources().get("CPU", 0))
        want = self.max_concurrent if self.max_concurrent is not None else max(cpus, 1)
        busy = sum(1 for s in self.slots if s.unit_ref is not None)
        return max(0, min(want, (0 if self._draining else len(self._queue)) + busy))

    def _schedule(self) -> None:
        self._t0 = time.perf_counter()
        try:
            self._loop()
        finally:
            self.stats.trial_seconds = time.perf_counter() - self._t0
        self._draw(final=True)

    def _loop(self) -> None:
        while (self._queue and not self._draining) or any(s.unit_ref is not None for s in self.slots):
            self._heartbeat()  # first: a driver that wakes from a pause checks its claim before it dispatches
            if not self._draining and drain_requests() > self._drain_mark:
                self._start_drain()
            self._grow()
            self._dispatch()
            self._poll_status()
            refs = [s.hello for s in self.slots if s.hello is not None]
            refs += [s.unit_ref for s in self.slots if s.unit_ref is not None]
            refs += [s.status_ref for s in self.slots if s.status_ref is not None]
            if refs:
                ready, _ = ray.wait(refs, num_returns=1, timeout=0.2)
                if ready:
                    more, _ = ray.wait(refs, num_returns=len(refs), timeout=0)
                    self._handle(set(ready) | set(more))
            else:
                time.sleep(0.2)
            self._draw()

    def _grow(self) -> None:
        target = self._target()
        # Idle actors beyond the remaining work give their CPUs back.
        for s in list(self.slots):
            if len(self.slots) <= target:
                break
            if s.unit_ref is None:
                self._drop(s)
        while len(self.slots) < target:
            if self._startup_failures > _STARTUP_FAILURES * max(target, 1):
                raise TrackingError("trial workers keep failing to start; see the errors above")
            h = self._worker_cls.remote(
                self.uri,
                self._experiment_id,
                self._parent_id,
                self.spec.name,
                self.spec.feature_kind,
                self.spec.episode_metrics_every,
                self._claim_token,
            )
            self.slots.append(_Slot(handle=h, hello=h.hello.remote()))

    def _unit_size(self, ready_slots: int) -> int:
        if self._unit_est is None:
            return 1
        # Trials of a second or more go one at a time, which keeps the tail short.
        n = max(1, int(UNIT_SECONDS / max(self._unit_est, 1e-3)))
        # Leave at least two units per actor, so that the sweep's tail stays balanced.
        return max(1, min(n, len(self._queue) // max(2 * ready_slots, 1)))

    def _start_drain(self) -> None:
        """``DRAIN_SIGNAL``: no trial starts from now on; the loop ends when the running ones have returned.  A
        trial whose worker is lost meanwhile is not retried: it stays for the resume, as the unstarted do."""
        self._draining = True
        busy = sum(len(s.unit) for s in self.slots if s.unit_ref is not None)
        self._print(
            f"draining: {busy} running trial(s) will finish, {len(self._queue)} will not start; "
            "Ctrl-C stops the running ones too"
        )

    def _dispatch(self) -> None:
        if self._draining:
            return
        idle = [s for s in self.slots if s.info is not None and s.unit_ref is None]
        for s in idle:
            if not self._queue:
                return
            n = self._unit_size(len([x for x in self.slots if x.info is not None]))
            unit = [self._queue.popleft() for _ in range(min(n, len(self._queue)))]
            s.unit, s.status = unit, {}
            s.unit_ref = s.handle.run_unit.remote(unit)
            s.unit_started = time.perf_counter()

    def _poll_status(self) -> None:
        now = time.perf_counter()
        for s in self.slots:
            if s.unit_ref is not None and s.status_ref is None and now - s.status_sent > _POLL_SECONDS:
                s.status_ref = s.handle.status.remote()
                s.status_sent = now

    def _handle(self, ready: set[Any]) -> None:
        for s in list(self.slots):
            if s.hello is not None and s.hello in ready:
                try:
                    s.info = ray.get(s.hello)
                except RayError as err:
                    self._startup_failures += 1
                    self._print(f"a trial worker failed to start: {_short(err)}")
                    self._drop(s)
                    continue
                finally:
                    s.hello = None
            if s.status_ref is not None and s.status_ref in ready:
                try:
                    s.status = ray.get(s.status_ref)
                except RayError:
                    pass  # the unit's own ref reports the death
                s.status_ref = None
            if s.unit_ref is not None and s.unit_ref in ready:
                ref, s.unit_ref = s.unit_ref, None
                try:
                    records = ray.get(ref)
                except RayError as err:
                    self._worker_lost(s, err)
                    continue
                elapsed = time.perf_counter() - s.unit_started
                per = elapsed / max(len(records), 1)
                self._unit_est = per if self._unit_est is None else 0.7 * self._unit_est + 0.3 * per
                for rec, item in zip(records, s.unit, strict=False):
                    self._record(rec, item)
                s.unit, s.status = [], {}

    def _record(self, rec: TrialRecord, item: tuple[Trial, int, bool]) -> None:
        st = self.stats
        trial, attempt, _ = item
        self._steps_done += rec.steps
        st.steps += rec.steps
        st.log_seconds += rec.log_seconds
        st.compute_seconds += rec.seconds
        if rec.status == "lost":
            why = rec.error or "tracking store error"
            if CLAIM_LOST in why:
                self._beat = 0.0
                self._heartbeat()  # says who took over
                raise ClaimLost(why)
            damage = store_damage(why)
            if damage is not None:  # every trial would fail the same way: stop at once, with one message
                raise StoreDamaged(damage_message(self.uri, damage, why.removeprefix("tracking store: ")))
            self._retry_or_give_up(trial, attempt, why)
            return
        st.records[rec.key] = rec
        if rec.status == "completed":
            st.completed += 1
        elif rec.status == "diverged":
            st.diverged += 1
        elif rec.status == "skipped":
            st.already_done += 1
        elif rec.status == "failed":
            st.failed += 1
            st.failures[rec.key] = rec.error or "failed"
            self._print(f"trial failed: {rec.key}: {rec.error}")

    def _worker_lost(self, s: _Slot, err: BaseException) -> None:
        self.stats.lost_workers += 1
        done = set(s.status.get("done", ()))
        current = s.status.get("key")
        where = f"pid {s.info['pid']} on {s.info['host']}" if s.info else "a worker"
        self._print(f"trial worker lost ({where}): {_short(err)}")
        self._drop(s)
        requeue = []
        for trial, attempt, _check in s.unit:
            if trial.key in done:
                # Finished before the loss, as far as the last status said: recheck, never rerun blindly.
                requeue.append((trial, attempt, True))
            elif current is None or trial.key == current:
                current = trial.key
                self._retry_or_give_up(trial, attempt, _short(err))
            else:
                requeue.append((trial, attempt, True))
        self._queue.extendleft(reversed(requeue))

    def _retry_or_give_up(self, trial: Trial, attempt: int, reason: str) -> None:
        st = self.stats
        n = self._lost.get(trial.key, 0) + 1
        self._lost[trial.key] = n
        if n > self.spec.max_retries:
            st.failed += 1
            st.failures[trial.key] = f"gave up after {n} lost attempts: {reason}"
            st.records[trial.key] = TrialRecord(trial.key, "failed", error=st.failures[trial.key])
            self._print(f"trial failed: {trial.key}: {st.failures[trial.key]}")
            try:
                self.tracking.mark_lost(self.tracking.trial_runs(self._experiment_id, trial.key), reason)
            except Exception as err:  # the next run's start-up marks it
                self._print(f"note: could not mark the lost run of {trial.key}: {err}")
            return
        st.retried += 1
        self._print(f"retrying {trial.key} (attempt {n + 1} of {self.spec.max_retries + 1})")
        self._queue.appendleft((trial, attempt + 1, True))

    def _drop(self, s: _Slot) -> None:
        if s in self.slots:
            self.slots.remove(s)
        try:
            ray.kill(s.handle, no_restart=True)
        except Exception:
            pass

    def _stop_workers(self) -> None:
        pending = {s.unit_ref: s.info for s in self.slots if s.unit_ref is not None}
        for s in list(self.slots):
            self._drop(s)
        if not pending:
            return
        # A unit's ref resolves once Ray has seen its actor die.  Until then the actor may still open a
        # trial run, which the caller's sweep for RUNNING runs would miss: on a loaded machine (load ~70)
        # 10 s was too short and a run was left RUNNING.  The next run's start-up marks any such run.
        # A worker whose process is gone from this host opens nothing more, so it is not waited for: on
        # a SIGTERM to the whole process group (Slurm, kill -- -PGID) Ray itself is going down and took
        # about 10 s to report actors that had died with it.
        # A ref also resolves a moment before its actor's process has exited: Ray marks the actor dead first.
        # In that moment the process can still open a trial run (seen with three test processes on two
        # cores: a RUNNING run with no params), so a worker on this host whose ref resolved is given up to
        # _EXIT_GRACE_SECONDS more for its process to go.  Not longer: on a SIGTERM to the whole process
        # group the workers hang on the dead GCS, and Ray ends this driver 60 s after its GCS went.
        # A worker of this host still alive _KILL_AFTER_SECONDS after ray.kill is sent SIGKILL by its pid,
        # which is what ray.kill does when Ray is up.  On a group SIGTERM it is not: the workers hung on the
        # dead GCS until they gave up, and the stop waited for them 37 s on a loaded machine.
        here = socket.gethostname()
        local = {r: (info["host"], info["pid"]) for r, info in pending.items() if info and info["host"] == here}
        resolved: dict[Any, float] = {}
        kill_at = time.monotonic() + _KILL_AFTER_SECONDS
        killed: set[Any] = set()

        def stopped(r: Any, now: float) -> bool:
            if r in local and gone_here(*local[r]):
                return True
            return r in resolved and (r not in local or now - resolved[r] > _EXIT_GRACE_SECONDS)

        late = list(pending)
        deadline = time.monotonic() + _STOP_WAIT_SECONDS
        try:
            while late and time.monotonic() < deadline:
                ready, _ = ray.wait(late, num_returns=len(late), timeout=0.25)
                now = time.monotonic()
                for r in ready:
                    resolved.setdefault(r, now)
                all_resolved = len(ready) == len(late)  # then ray.wait returned at once, and will again
                late = [r for r in late if not stopped(r, now)]
                if now >= kill_at:
                    for r in late:
                        if r in local and r not in killed:
                            killed.add(r)
                            kill_if_same(local[r][1], pending[r].get("identity", ""))
                if late and all_resolved:
                    time.sleep(0.05)
        except Exception:
            return
        if late:
            self._print(
                f"note: {len(late)} trial workers did not confirm their stop within {_STOP_WAIT_SECONDS:.0f} s; "
                "a run they open now is marked FAILED by the next run"
            )

    def _interrupt(self) -> None:
        """Ctrl-C or SIGTERM: stop the actors, then mark what they left RUNNING as KILLED (resumable)."""
        self._shield()
        self._print("\ninterrupted: stopping the trial workers ...")
        self._stop_workers()
        running = [r for r in self.tracking.trial_runs(self._experiment_id) if r.info.status == "RUNNING"]
        n = self.tracking.mark_lost(running, "interrupted (Ctrl-C, SIGTERM or SIGHUP)", status="KILLED")
        # No "run it again" here: whether anything is left to run is known in _finish (the summary's resume: line).
        self._print(f"stopped; {n} unfinished trial runs marked KILLED.")

    def _shield(self, note: str = "still stopping: the runs are being closed in the store; please wait") -> None:
        """From here on a second Ctrl-C or SIGTERM only says to wait (``note``): cut short, the clean-up
        would leave the parent run RUNNING and print no summary."""
        if self._shielded is not None or threading.current_thread() is not threading.main_thread():
            return
        if all(signal.getsignal(s) in (stop_signal, signal.SIG_IGN) for s in HELD_SIGNALS):  # sweep run's handler
            hold_stop_requests(lambda: self._print(note))
            self._holding, self._shielded = True, {}
            return

        # In-process use (a notebook, the tests' own Driver.run) keeps its handlers, swapped for now.  One at a
        # time, each recorded as it is swapped: a handler that raises as the next is swapped (signal.signal runs
        # pending ones first) leaves the ones already swapped on record, to be put back.
        def wait(signum: int, frame: Any) -> None:
            self._print(note)

        self._shielded = {}
        for s in HELD_SIGNALS:
            self._shielded[s] = signal.signal(s, wait)

    def _unshield(self) -> None:
        if self._holding:
            hold_stop_requests(None)
            self._holding = False
        for s, handler in (self._shielded or {}).items():
            signal.signal(s, handler if handler is not None else signal.SIG_DFL)
        self._shielded = None

    # -- step 3: finish ---------------------------------------------------------------------

    def _finish(self, status: str, t_start: float) -> None:
        """Demote duplicates, check the results are in the store, end the parent run, print the summary."""
        self._shield()
        st, tr = self.stats, self.tracking
        duplicates = tr.deduplicate(self._experiment_id)
        if duplicates:
            self._print(f"warning: {duplicates} duplicate FINISHED runs were found and demoted to KILLED")
        st.store_error = self._verify_store()
        if st.store_error:
            self._print(f"error: {st.store_error}")
        if st.interrupted and st.finished == st.total and not st.store_error:
            # The stop came after the last trial had finished: the sweep is complete, and says so.
            self._print("note: every trial had FINISHED before the stop request; the sweep is complete")
            st.interrupted, status = False, "FINISHED"
        if not st.interrupted and (st.finished < st.total or st.store_error):
            status = "KILLED" if st.exit_code == 3 else "FAILED"  # drained: resumable, as an interrupted sweep is
        st.wall_seconds = time.perf_counter() - t_start
        try:
            tr.end_parent(self._parent_id, status, self._parent_metrics())
        except Exception:
            if st.store_error is None:
                raise  # with the store gone the error above already says why
        self._summary()

    def _parent_metrics(self) -> dict[str, float]:
        st = self.stats
        return {
            "trials_total": st.total,
            "trials_finished": st.finished,
            "trials_failed": st.total - st.finished,
            "trials_diverged": sum(1 for r in st.records.values() if r.status == "diverged"),
            "steps_per_second": st.steps_per_second,
            "wall_seconds": st.wall_seconds,
        }

    def _verify_store(self) -> str | None:
        """Check that the store still holds the sweep's FINISHED runs, with their artifacts, and count
        from the store the trials whose result never reached the driver.

        An SQLite database deleted (or replaced) mid-sweep keeps answering from the connections that
        are open on it, so every write seems to succeed; only a look at the file itself tells.  A trial
        can be FINISHED in the store and unknown to the driver: its worker was stopped (Ctrl-C) after the
        commit and before it returned the unit; the summary counts what the store holds.
        """
        path = sqlite_path(self.uri)
        if self._store_id is not None and store_identity(self.uri) != self._store_id:
            return (
                f"the database {path} was deleted or replaced while the sweep ran, so the results of this run "
                "are not in it; run the same command again to run those trials again"
            )
        want = {k for k, r in self.stats.records.items() if r.status in _RESULTS}
        try:
            have = finished(self.tracking.trial_runs(self._experiment_id))
            self._count_from_store(have)
            ours = {t.key for t in self.trials}
            gone = self.tracking.artifacts_missing(r for k, r in have.items() if k in ours)
        except Exception as err:
            return f"cannot read the store {self.uri} to check the results: {_short(err)}"
        missing = want - set(have)
        if missing:
            return (
                f"{len(missing)} of the {len(want)} FINISHED trial runs of this sweep are not in the store "
                f"{self.uri} (e.g. {sorted(missing)[0]}); was it reset while the sweep ran?"
            )
        if gone:
            example = gone[0].data.tags.get(TAG_KEY, gone[0].info.run_id)
            return (
                f"{len(gone)} FINISHED trial runs have lost their artifacts (curve.csv, config.json; e.g. {example} "
                f"in {gone[0].info.artifact_uri}): was mlruns/ removed while the sweep ran? Run the same command "
                "again to run those trials again"
            )
        return None

    def _count_from_store(self, have: dict[str, Any]) -> None:
        """Record the trials of this sweep that are FINISHED in the store but not in the driver's counts."""
        st = self.stats
        for t in self.trials:
            run = have.get(t.key)
            rec = st.records.get(t.key)
            if run is None or (rec is not None and rec.status in _RESULTS):
                continue
            if rec is not None and rec.status == "failed":  # its lost attempt finished after all
                st.failed -= 1
                st.failures.pop(t.key, None)
            outcome = run.data.tags.get("outcome", "completed")
            outcome = outcome if outcome in ("completed", "diverged") else "completed"
            st.records[t.key] = TrialRecord(t.key, outcome, run.info.run_id, metrics=dict(run.data.metrics))
            # Its steps ran in this invocation: the summary said "0 agent steps/s" after a stop that had cut
            # short the unit of every trial that finished.
            st.steps += int(run.data.metrics.get("steps", 0))
            if outcome == "diverged":
                st.diverged += 1
            else:
                st.completed += 1

    # -- output -------------------------------------------------------------------------------

    def _print(self, line: str) -> None:
        self.console.print(line)

    def _live(self) -> Live:
        running = [s for s in self.slots if s.unit_ref is not None]
        steps = sum(int(s.status.get("unit_steps", 0)) + int(s.status.get("steps", 0)) for s in running)
        frac = sum(
            training_share(
                s.status.get("episodes", 0),
                s.status.get("total", 1),
                s.status.get("steps", 0),
                s.status.get("budget", -1),
            )  # fmt: skip
            for s in running
            if s.status.get("key")
        )
        return Live(len(running), steps, frac)

    def progress_line(self) -> str:
        return progress_line(self.stats, self._live(), self._steps_done, time.perf_counter() - self._t0)

    def _draw(self, final: bool = False) -> None:
        self.console.draw(self.progress_line, final)

    def resume_command(self, only: bool = True) -> str:
        """The command that resumes this sweep with the options it was given (all but ``--only``
        when ``only`` is false: the command that runs the whole grid)."""
        cmd = ["sweep", "run", self.spec.source or self.spec.name]
        if self.address:
            cmd += ["--address", self.address]
        cmd += ["--tracking-uri", self.uri]
        if self.max_concurrent is not None:
            cmd += ["--max-concurrent", str(self.max_concurrent)]
        if self.tracking_wait != SERVER_WAIT_SECONDS:
            cmd += ["--tracking-wait", f"{self.tracking_wait:g}"]
        for item in self.only if only else ():
            cmd += ["--only", item]
        for path in self.trials_csv:
            cmd += ["--trials-csv", path]
        return shlex.join(cmd)

    def _summary(self) -> None:
        st, spec = self.stats, self.spec
        cell_keys: dict[str, list[str]] = {}
        for t in self.trials:
            cell_keys.setdefault(t.cell, []).append(t.key)
        src = shlex.quote(spec.source or spec.name)
        hints = [
            f"browse:  {browse_hint(self.uri, st.experiment_id)}",
            f"report:  sweep report {src} --tracking-uri {shlex.quote(self.uri)}",
        ]
        if st.exit_code == 3:
            hints.append(f"drained: the running trials finished; {st.drained} trial(s) were not started")
        if st.interrupted or st.exit_code != 0:
            hints.append(f"resume:  {self.resume_command()}")
        if self.only and len(self.trials) < len(spec.trials):
            hints.append(f"all:     {self.resume_command(only=False)}   (the whole grid: runs only what is missing)")
        if st.store_error:
            hints.append(f"ERROR:   {st.store_error}")
        try:
            self.summary_out.write(summary_text(st, list(cell_keys), cell_keys, hints))
            self.summary_out.flush()
        except OSError:  # the terminal is gone (SIGHUP): the store holds the outcome
            pass


# ----------------------------------------------------------------------------------- helpers


def _is_store_error(err: BaseException) -> bool:
    from mlflow.exceptions import MlflowException

    return isinstance(err, MlflowException) or type(err).__module__.startswith(("sqlalchemy", "sqlite3"))


def _short(err: BaseException) -> str:
    text = str(err).strip().splitlines()
    first = text[0] if text else type(err).__name__
    return f"{type(err).__name__}: {first[:200]}"
