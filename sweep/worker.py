"""The trial actor: one per CPU slot, running work units of trials and logging each to MLflow as it ends.

The driver (``sweep.driver``) makes it a Ray actor; it never imports the driver.
"""

from __future__ import annotations

import os
import socket
import threading
import time
from typing import Any

import ray

from sweep.processes import process_identity
from sweep.spec import Trial
from sweep.tracking import Tracking, TrialRecord, finished

__all__ = ["TrialWorker", "QUIET_URLS"]

QUIET_URLS = "MLFLOW_SUPPRESS_PRINTING_URL_TO_STDOUT"
"""Set to true in every sweep process: MLflow prints two "View run" lines per finished run against a server."""


class TrialWorker:
    """Runs work units of trials in one process and logs each trial to MLflow as it ends.

    Created with ``max_concurrency=2`` so that ``status`` answers while ``run_unit`` runs.
    """

    def __init__(
        self,
        tracking_uri: str,
        experiment_id: str,
        parent_id: str,
        name: str,
        feature_kind: str,
        every: int = 1,
        claim: str | None = None,
    ) -> None:
        # MLflow prints two "View run" lines per finished run against a server: noise in job logs.
        os.environ.setdefault(QUIET_URLS, "true")
        self.tracking = Tracking(tracking_uri, probe=False)  # the driver probed the store before it started
        self.claim = (parent_id, claim) if claim is not None else None
        self.every = every
        self.experiment_id = experiment_id
        self.parent_id = parent_id
        self.name = name
        self.feature_kind = feature_kind
        self._lock = threading.Lock()
        self._status: dict[str, Any] = {}

    def hello(self) -> dict[str, Any]:
        import trials.trial  # noqa: F401 - pay the import (and compiled-kernel load) before the first unit

        pid = os.getpid()
        # identity: the driver kills this process by pid only while the pid still names it (sweep.driver).
        return {
            "pid": pid, "host": socket.gethostname(), "node": ray.get_runtime_context().get_node_id(),
            "identity": process_identity(pid),
        }  # fmt: skip

    def status(self) -> dict[str, Any]:
        with self._lock:
            return dict(self._status, done=list(self._status.get("done", ())))

    def run_unit(self, unit: list[tuple[Trial, int, bool]]) -> list[TrialRecord]:
        """Run (trial, attempt, check) items in order; ``check`` first looks for a FINISHED run."""
        with self._lock:
            self._status = {
                "key": None, "episodes": 0, "total": 0, "steps": 0, "budget": -1, "unit_steps": 0, "done": [],
            }  # fmt: skip
        out = []
        for trial, attempt, check in unit:
            with self._lock:
                self._status.update(key=trial.key, episodes=0, total=trial.config.episodes, steps=0, budget=-1)
            t0 = time.perf_counter()
            record = self._run_one(trial, attempt, check)
            record.log_seconds = max(time.perf_counter() - t0 - record.seconds, 0.0)
            out.append(record)
            with self._lock:
                self._status["unit_steps"] += record.steps
                self._status["steps"] = 0
                self._status["done"].append(trial.key)
        return out

    def _progress(self, episodes: int, total: int, steps: int, budget: int) -> None:
        with self._lock:
            self._status.update(episodes=episodes, total=total, steps=steps, budget=budget)

    def _run_one(self, trial: Trial, attempt: int, check: bool) -> TrialRecord:
        from trials.trial import run_trial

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
            metrics = tr.finish_trial(
                run_id, self.name, trial, result, attempt, self.feature_kind, self.every, claim=self.claim
            )
        except Exception as err:
            try:
                tr.mark_lost([tr.client.get_run(run_id)], f"logging failed: {err}")
            except Exception:
                pass
            return TrialRecord(trial.key, "lost", run_id, result.steps, result.seconds, error=f"tracking store: {err}")
        return TrialRecord(trial.key, result.outcome, run_id, int(result.steps), float(result.seconds), metrics)
