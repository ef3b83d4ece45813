"""The sweep driver: trial actors on Ray core, MLflow as the record that resume reads.

One ``TrialWorker`` actor per CPU slot runs work units (a few trials in a row, sized to take a
couple of seconds) and logs each trial straight to MLflow.  The driver keeps at most
``max_concurrent`` actors, hands out units with ``ray.wait``, polls the actors' progress for the
progress bar, and replaces an actor whose worker process or node died, running the trial it lost
again up to the sweep's ``max_retries``.

Ray core rather than Ray Tune: the record of what has run is MLflow, which the driver reads to
resume and the actors write to directly; Tune keeps its own experiment state (which on a
multi-node cluster needs shared storage) and its trial model adds nothing to a fixed grid.

Exactly-once: before the sweep starts the driver reads which trial keys already have a FINISHED
run and runs only the others.  A trial's run becomes FINISHED only after all its data is logged.
A retried trial first looks for a FINISHED run of its key (its lost attempt may have finished
after all) and marks the lost attempt's RUNNING run FAILED.  At the end the driver checks that
no key has two FINISHED runs.
"""

from __future__ import annotations

import math
import os
import signal
import socket
import sys
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import IO, Any

import ray
from ray.exceptions import RayError

from sweep.spec import SweepSpec, Trial
from sweep.tracking import (
    TAG_KEY,
    Tracking,
    TrackingError,
    TrialRecord,
    browse_hint,
    finished,
    trial_params,
)

__all__ = ["Driver", "SweepStats", "ConflictError", "TrialWorker", "UNIT_SECONDS"]

UNIT_SECONDS = 2.0
"""Target duration of one work unit: long against Ray's per-call cost, short against the tail."""

_POLL_SECONDS = 0.5
_TTY_REFRESH = 0.5
_LOG_REFRESH = 10.0
_STARTUP_FAILURES = 3  # per slot, before the driver gives up on starting workers


class ConflictError(TrackingError):
    """The store already holds FINISHED trials under these keys, recorded with other settings."""


# ---------------------------------------------------------------------------------- the actor


class TrialWorker:
    """Runs work units of trials in one process and logs each trial to MLflow as it ends.

    Created with ``max_concurrency=2`` so that ``status`` answers while ``run_unit`` runs.
    """

    def __init__(
        self, tracking_uri: str, experiment_id: str, parent_id: str, name: str, feature_kind: str, every: int = 1
    ) -> None:
        self.tracking = Tracking(tracking_uri)
        self.every = every
        self.experiment_id = experiment_id
        self.parent_id = parent_id
        self.name = name
        self.feature_kind = feature_kind
        self._lock = threading.Lock()
        self._status: dict[str, Any] = {}

    def hello(self) -> dict[str, Any]:
        import agents.trial  # noqa: F401 - pay the import (and compiled-kernel load) before the first unit

        return {"pid": os.getpid(), "host": socket.gethostname(), "node": ray.get_runtime_context().get_node_id()}

    def status(self) -> dict[str, Any]:
        with self._lock:
            return dict(self._status, done=list(self._status.get("done", ())))

    def run_unit(self, unit: list[tuple[Trial, int, bool]]) -> list[TrialRecord]:
        """Run (trial, attempt, check) items in order; ``check`` first looks for a FINISHED run."""
        with self._lock:
            self._status = {"key": None, "episodes": 0, "total": 0, "steps": 0, "unit_steps": 0, "done": []}
        out = []
        for trial, attempt, check in unit:
            with self._lock:
                self._status.update(key=trial.key, episodes=0, total=trial.config.episodes, steps=0)
            t0 = time.perf_counter()
            record = self._run_one(trial, attempt, check)
            record.log_seconds = max(time.perf_counter() - t0 - record.seconds, 0.0)
            out.append(record)
            with self._lock:
                self._status["unit_steps"] += record.steps
                self._status["steps"] = 0
                self._status["done"].append(trial.key)
        return out

    def _progress(self, episodes: int, total: int, steps: int) -> None:
        with self._lock:
            self._status.update(episodes=episodes, total=total, steps=steps)

    def _run_one(self, trial: Trial, attempt: int, check: bool) -> TrialRecord:
        from agents.trial import run_trial

        tr = self.tracking
        if check:
            try:
                runs = tr.trial_runs(self.experiment_id, trial.key)
                done = finished(runs)
                if trial.key in done:
                    run = done[trial.key]
                    return TrialRecord(trial.key, "skipped", run.info.run_id, metrics=dict(run.data.metrics))
                tr.mark_lost(runs, "attempt lost: its worker, node or driver stopped before the trial finished")
            except Exception as err:
                return TrialRecord(trial.key, "lost", error=f"tracking store: {type(err).__name__}: {err}")
        try:
            run_id = tr.start_trial(self.experiment_id, self.parent_id, self.name, trial, attempt, self.feature_kind)
        except Exception as err:
            return TrialRecord(trial.key, "lost", error=f"tracking store: {type(err).__name__}: {err}")
        try:
            result = run_trial(trial.config, progress=self._progress)
        except Exception as err:
            try:
                message = tr.fail_trial(run_id, self.name, trial, err, attempt, self.feature_kind)
            except Exception as log_err:
                return TrialRecord(trial.key, "lost", run_id, error=f"tracking store: {log_err}")
            return TrialRecord(trial.key, "failed", run_id, error=message)
        try:
            metrics = tr.finish_trial(run_id, self.name, trial, result, attempt, self.feature_kind, self.every)
        except Exception as err:
            try:
                tr.mark_lost([tr.client.get_run(run_id)], f"logging failed: {err}")
            except Exception:
                pass
            return TrialRecord(trial.key, "lost", run_id, result.steps, result.seconds, error=f"tracking store: {err}")
        return TrialRecord(trial.key, result.outcome, run_id, int(result.steps), float(result.seconds), metrics)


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
    """What one invocation of a sweep did.  ``exit_code``: 0 all trials FINISHED, 1 some failed,
    130 interrupted."""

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
        return 0 if self.finished == self.total else 1


def check_ray_address(address: str | None, timeout: float = 5.0) -> None:
    """Raise ConnectionError at once if nothing listens at a ``HOST:PORT`` Ray address.

    Ray itself retries an unreachable address for minutes before it gives up.  ``auto`` and other
    forms are left to Ray.
    """
    if not address:
        return
    host, sep, port = address.removeprefix("ray://").rpartition(":")
    if not sep or not host or not port.isdigit():
        return
    try:
        with socket.create_connection((host, int(port)), timeout=timeout):
            pass
    except OSError as err:
        reason = err.strerror or type(err).__name__
        raise ConnectionError(
            f"nothing answers at {host}:{port} ({reason}); is the head node up (ray start --head)?"
        ) from None


class Driver:
    """Runs one sweep: ``Driver(spec, uri).run()``.

    :param spec: a validated sweep.
    :param tracking_uri: a resolved MLflow tracking URI (``tracking.resolve_tracking_uri``).
    :param address: a Ray address (``auto``, ``HOST:PORT``); None starts an embedded local Ray,
        unless ``RAY_ADDRESS`` is set or this process is already connected.
    :param max_concurrent: most trial actors at once (default: the cluster's CPUs).
    :param out: where the progress bar goes (stderr); the summary goes to ``summary_out``.
    :param on_tick: called with the driver on every scheduling step (tests use it to kill things).
    """

    def __init__(
        self,
        spec: SweepSpec,
        tracking_uri: str,
        address: str | None = None,
        max_concurrent: int | None = None,
        out: IO[str] | None = None,
        summary_out: IO[str] | None = None,
        on_tick: Callable[[Driver], None] | None = None,
    ) -> None:
        if max_concurrent is not None and max_concurrent < 1:
            raise ValueError("max_concurrent must be >= 1")
        self.spec = spec
        self.uri = tracking_uri
        self.address = address
        self.max_concurrent = max_concurrent
        self.out = out if out is not None else sys.stderr
        self.summary_out = summary_out if summary_out is not None else sys.stdout
        self.on_tick = on_tick
        self._ray_address = address or os.environ.get("RAY_ADDRESS") or None
        if not ray.is_initialized():
            # Before the store is touched: a bad address leaves no runs behind.
            check_ray_address(self._ray_address)
        self.tracking = Tracking(tracking_uri)
        self.slots: list[_Slot] = []
        self.stats = SweepStats(spec.name, len(spec.trials))
        self._queue: deque[tuple[Trial, int, bool]] = deque()
        self._prior_runs: dict[str, int] = {}
        self._lost: dict[str, int] = {}
        self._unit_est: float | None = None
        self._steps_done = 0
        self._t0 = 0.0
        self._last_draw = 0.0
        self._tty = bool(getattr(self.out, "isatty", lambda: False)())
        self._startup_failures = 0
        self._owns_ray = False
        self._worker_cls: Any = None
        self._experiment_id = ""
        self._parent_id = ""
        self._previous: dict[str, dict[str, float]] = {}

    # -- the whole sweep --------------------------------------------------------------------

    def run(self) -> SweepStats:
        t_start = time.perf_counter()
        spec, tr, st = self.spec, self.tracking, self.stats
        tr.prepare()
        self._experiment_id = exp = tr.experiment_id(spec.name) or ""
        runs = tr.trial_runs(exp)
        done = finished(runs)
        self._check_conflicts(done)
        for run in runs:
            key = run.data.tags.get(TAG_KEY, "")
            self._prior_runs[key] = self._prior_runs.get(key, 0) + 1
        stale = tr.mark_lost(runs, "attempt lost: a previous sweep driver stopped before the trial finished")
        self._parent_id = tr.parent_run(exp, spec)
        st.parent_run_id, st.experiment_id = self._parent_id, exp

        todo = [t for t in spec.trials if t.key not in done]
        st.already_done = len(spec.trials) - len(todo)
        self._previous = {t.key: dict(done[t.key].data.metrics) for t in spec.trials if t.key in done}
        for t in spec.trials:
            if t.key in done:
                st.records[t.key] = TrialRecord(
                    t.key,
                    done[t.key].data.tags.get("outcome", "completed"),
                    done[t.key].info.run_id,
                    metrics=self._previous[t.key],
                )
        self._print(
            f"sweep {spec.name}: {len(spec.trials)} trials, {st.already_done} already FINISHED, {len(todo)} to run"
            + (f" ({stale} stale runs marked FAILED)" if stale else "")
        )
        status = "FINISHED"
        try:
            if todo:
                self._queue.extend((t, self._prior_runs.get(t.key, 0) + 1, False) for t in todo)
                self._connect()
                self._schedule()
        except KeyboardInterrupt:
            st.interrupted = True
            status = "KILLED"
            self._interrupt()
        except BaseException:
            # The driver itself failed (no workers could start, the cluster went away, ...):
            # leave nothing RUNNING, so that the next run resumes cleanly.
            self._stop_workers()
            try:
                running = [r for r in tr.trial_runs(exp) if r.info.status == "RUNNING"]
                tr.mark_lost(running, "attempt lost: the sweep driver failed")
                tr.end_parent(self._parent_id, "FAILED", {})
            except Exception:
                pass
            raise
        finally:
            self._stop_workers()
            if self._owns_ray:
                ray.shutdown()
        duplicates = tr.deduplicate(exp)
        if duplicates:
            self._print(f"warning: {duplicates} duplicate FINISHED runs were found and demoted to KILLED")
        if not st.interrupted and st.finished < st.total:
            status = "FAILED"
        st.wall_seconds = time.perf_counter() - t_start
        tr.end_parent(
            self._parent_id,
            status,
            {
                "trials_total": st.total,
                "trials_finished": st.finished,
                "trials_failed": st.total - st.finished,
                "trials_diverged": sum(1 for r in st.records.values() if r.status == "diverged"),
                "steps_per_second": st.steps_per_second,
                "wall_seconds": st.wall_seconds,
            },
        )
        self._summary()
        return st

    def _check_conflicts(self, done: dict[str, Any]) -> None:
        """Refuse to resume over FINISHED trials recorded with other settings under the same keys."""
        diffs = []
        for t in self.spec.trials:
            run = done.get(t.key)
            if run is None:
                continue
            want = trial_params(t.config, self.spec.feature_kind)
            for k, v in want.items():
                have = run.data.params.get(k)
                if k != "version" and have is not None and have != v:
                    diffs.append(f"{t.key}: {k} was {have}, the file now gives {v}")
                    break
        if diffs:
            more = f" (and {len(diffs) - 3} more)" if len(diffs) > 3 else ""
            raise ConflictError(
                f"sweep {self.spec.name!r} already has FINISHED trials under these keys with other settings: "
                + "; ".join(diffs[:3])
                + more
                + ". Give the sweep a new name to run the new settings."
            )

    def _connect(self) -> None:
        if not ray.is_initialized():
            if self._ray_address:
                ray.init(address=self._ray_address)
            else:
                # The embedded default: a private local Ray with no dashboard.
                ray.init(include_dashboard=False)
            self._owns_ray = True
        elif self.address:
            self._print("note: already connected to Ray; --address ignored")
        self._worker_cls = ray.remote(TrialWorker).options(num_cpus=1, max_concurrency=2, max_restarts=0)

    # -- scheduling -------------------------------------------------------------------------

    def _target(self) -> int:
        cpus = int(ray.cluster_resources().get("CPU", 0))
        want = self.max_concurrent if self.max_concurrent is not None else max(cpus, 1)
        busy = sum(1 for s in self.slots if s.unit_ref is not None)
        return max(0, min(want, len(self._queue) + busy))

    def _schedule(self) -> None:
        self._t0 = time.perf_counter()
        try:
            self._loop()
        finally:
            self.stats.trial_seconds = time.perf_counter() - self._t0
        self._draw(final=True)

    def _loop(self) -> None:
        while self._queue or any(s.unit_ref is not None for s in self.slots):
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
            if self.on_tick is not None:
                self.on_tick(self)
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
            )
            self.slots.append(_Slot(handle=h, hello=h.hello.remote()))

    def _unit_size(self, ready_slots: int) -> int:
        if self._unit_est is None:
            return 1
        # Trials of a second or more go one at a time, which keeps the tail short.
        n = max(1, int(UNIT_SECONDS / max(self._unit_est, 1e-3)))
        # Leave at least two units per actor, so that the sweep's tail stays balanced.
        return max(1, min(n, len(self._queue) // max(2 * ready_slots, 1)))

    def _dispatch(self) -> None:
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
            self._retry_or_give_up(trial, attempt, rec.error or "tracking store error")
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
        pending = [s.unit_ref for s in self.slots if s.unit_ref is not None]
        for s in list(self.slots):
            self._drop(s)
        if pending:
            try:
                ray.wait(pending, num_returns=len(pending), timeout=10)
            except Exception:
                pass

    def _interrupt(self) -> None:
        """Ctrl-C: stop the actors, then mark what they left RUNNING as KILLED (resumable)."""
        self._print("\ninterrupted: stopping the trial workers ...")
        self._stop_workers()
        running = [r for r in self.tracking.trial_runs(self._experiment_id) if r.info.status == "RUNNING"]
        n = self.tracking.mark_lost(running, "interrupted (Ctrl-C)", status="KILLED")
        self._print(f"stopped; {n} unfinished trial runs marked KILLED. Run the same command again to resume.")

    # -- output -------------------------------------------------------------------------------

    def _print(self, line: str) -> None:
        if self._tty:
            self.out.write("\r\x1b[2K")
        self.out.write(line + "\n")
        self.out.flush()
        self._last_draw = 0.0 if self._tty else self._last_draw

    def progress_line(self) -> str:
        st = self.stats
        elapsed = max(time.perf_counter() - self._t0, 1e-9)
        running = [s for s in self.slots if s.unit_ref is not None]
        live_steps = sum(int(s.status.get("unit_steps", 0)) + int(s.status.get("steps", 0)) for s in running)
        frac = sum(
            s.status.get("episodes", 0) / max(s.status.get("total", 1), 1) for s in running if s.status.get("key")
        )
        todo = st.total - st.already_done
        settled = st.completed + st.diverged + st.failed
        rate = (settled + frac) / elapsed
        remaining = max(todo - settled - frac, 0.0)
        eta = _clock(remaining / rate) if rate > 0 and settled + frac > 0 else "--:--"
        sps = (self._steps_done + live_steps) / elapsed
        width = 24
        filled = int(width * (st.already_done + settled) / max(st.total, 1))
        bar = "#" * filled + "-" * (width - filled)
        return (
            f"[{bar}] {st.already_done + settled}/{st.total} done | {len(running)} running | "
            f"{st.failed} failed | {_si(sps)} steps/s | ETA {eta}"
        )

    def _draw(self, final: bool = False) -> None:
        now = time.perf_counter()
        if not final and now - self._last_draw < (_TTY_REFRESH if self._tty else _LOG_REFRESH):
            return
        self._last_draw = now
        line = self.progress_line()
        if self._tty:
            self.out.write("\r\x1b[2K" + line + ("\n" if final else ""))
        else:
            self.out.write(line + "\n")
        self.out.flush()

    def _summary(self) -> None:
        from sweep.stats import mean_ci

        st, spec = self.stats, self.spec
        rows = []
        for cell in spec.cells:
            keys = [t.key for t in spec.trials if t.cell == cell]
            recs = [st.records.get(k) for k in keys]
            fin = [r for r in recs if r is not None and r.status in ("completed", "diverged", "skipped")]
            scores = [r.metrics["final_score"] for r in fin if r.metrics and "final_score" in r.metrics]
            evals = [r.metrics["eval_return_mean"] for r in fin if r.metrics and "eval_return_mean" in r.metrics]
            diverged = sum(1 for r in fin if r.status == "diverged")
            row = dict(kv.split("=", 1) for kv in cell.split(","))
            row.update(
                finished=f"{len(fin)}/{len(keys)}",
                diverged=str(diverged),
                failed=str(sum(1 for r in recs if r is not None and r.status == "failed")),
                final_score=_pm(*mean_ci(scores)[:2]),
                eval_return=_pm(*mean_ci(evals)[:2]),
            )
            rows.append(row)
        out = self.summary_out
        out.write(_table(rows) + "\n")
        verb = "interrupted" if st.interrupted else "done"
        out.write(
            f"{verb}: {st.finished}/{st.total} trials FINISHED ({st.already_done} before this run), "
            f"{st.total - st.finished} not finished, {st.retried} retried after {st.lost_workers} lost workers; "
            f"{_si(st.steps_per_second)} agent steps/s over {st.trial_seconds:.1f} s"
            + (
                f"; MLflow logging took {100 * st.log_seconds / (st.log_seconds + st.compute_seconds):.0f}% "
                "of worker time\n"
                if st.compute_seconds >= 1.0
                else "\n"
            )
        )
        for key, why in st.failures.items():
            out.write(f"  failed: {key}: {why}\n")
        out.write(f"browse:  {browse_hint(self.uri)}\n")
        src = spec.source or spec.name
        out.write(f"report:  sweep report {src} --tracking-uri {self.uri}\n")
        if st.interrupted or st.finished < st.total:
            out.write(f"resume:  sweep run {src} --tracking-uri {self.uri}\n")
        out.flush()


# ----------------------------------------------------------------------------------- helpers


def _short(err: BaseException) -> str:
    text = str(err).strip().splitlines()
    first = text[0] if text else type(err).__name__
    return f"{type(err).__name__}: {first[:200]}"


def _clock(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "--:--"
    s = int(round(seconds))
    h, rem = divmod(s, 3600)
    m, s = divmod(rem, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m:02d}:{s:02d}"


def _si(x: float) -> str:
    for unit, scale in (("G", 1e9), ("M", 1e6), ("k", 1e3)):
        if abs(x) >= scale:
            return f"{x / scale:.2f}{unit}"
    return f"{x:.0f}"


def _pm(mean: float, ci: float) -> str:
    if not math.isfinite(mean):
        return "-"
    if not math.isfinite(ci):
        return f"{mean:.1f}"
    return f"{mean:.1f} ± {ci:.1f}"


def _table(rows: list[dict[str, str]]) -> str:
    if not rows:
        return "(no trials)"
    cols = list(dict.fromkeys(k for r in rows for k in r))
    width = {c: max(len(c), *(len(r.get(c, "")) for r in rows)) for c in cols}
    lines = ["  ".join(c.ljust(width[c]) for c in cols), "  ".join("-" * width[c] for c in cols)]
    lines += ["  ".join(r.get(c, "").ljust(width[c]) for c in cols) for r in rows]
    return "\n".join(lines)


def install_sigterm_handler() -> None:
    """Make SIGTERM (``ray job stop``, a scheduler) stop the sweep as Ctrl-C does."""

    def handler(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, handler)
