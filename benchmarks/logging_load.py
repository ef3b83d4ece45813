"""How many trials a second one ``mlflow server`` can record: N concurrent writers against a server on
SQLite and on PostgreSQL (``python -m benchmarks.logging_load``).

Each writer is a process that logs, trial after trial, exactly what a sweep's actor logs for one
trial of a paper preset, through the same code (``Tracking.start_trial`` and ``finish_trial``):
the run and its tags, the params, the summary metrics, the per-episode curves (10,000 episodes thinned
to 250 points per metric by ``episode_metrics_every: auto``), ``curve.csv`` (every episode) and
``config.json``, sent to the server, which stores the artifacts (served artifacts), then the
status check and FINISHED.  Only the learner is left out.  The servers run MLflow's basic-auth app,
as on the cluster, and every writer authenticates.

Reported per (backend, N): trials per second over the whole batch, the latency of one trial's
logging (p50/p95/p99), errors (a trial whose logging raised, after the client's own retries),
and, read back from the store at the end, trial keys with no FINISHED run (lost) or more than one
(doubled).
"""

from __future__ import annotations

import argparse
import csv
import multiprocessing as mp
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import sweep  # noqa: F401  (imported before MLflow: it turns MLflow's telemetry off, as in every process of the sweep)

__all__ = ["main", "run_load"]

SPEC = """\
name: load-{tag}
env: {{id: MountainCar-v0, max_episode_steps: 5000}}
features: {{kind: tiles, tilings: 10, bins: 9}}
hashing: standard
m: 100
alpha: 0.5
episodes: {episodes}
eval_episodes: 500
trials: {trials}
episode_metrics_every: {every}
"""


def _result(trial, rng: np.random.Generator):
    """A Mountain Car paper trial's result, as the learner returns it (the numbers are made up)."""
    from trials.config import TrialResult

    n = trial.config.episodes
    lengths = rng.integers(100, 5000, size=n).astype(np.int64)
    return TrialResult(
        config=trial.config,
        outcome="completed",
        episode_returns=-lengths.astype(np.float64),
        episode_lengths=lengths,
        eval_returns=-rng.integers(100, 300, size=500).astype(np.float64),
        eval_lengths=rng.integers(100, 300, size=500).astype(np.int64),
        steps=int(lengths.sum()),
        seconds=5.0,
        path="compiled",
        n_features=810,
    )


def _writer(uri: str, spec_text: str, exp: str, parent: str, indices: list[int], barrier, queue) -> None:
    from sweep.spec import parse_spec
    from sweep.tracking import Tracking

    spec = parse_spec(spec_text)
    every = spec.episode_metrics_every
    rng = np.random.default_rng(indices[0] if indices else 0)
    tracking = Tracking(uri)
    tracking.client.get_run(parent)  # the client's first request pays its lazy imports: not timed
    barrier.wait()
    for i in indices:
        trial = spec.trials[i]
        result = _result(trial, rng)
        t0 = time.perf_counter()
        try:
            run_id = tracking.start_trial(exp, parent, spec.name, trial, 1, spec.feature_kind)
            tracking.finish_trial(run_id, spec.name, trial, result, 1, spec.feature_kind, every)
            queue.put((i, time.perf_counter() - t0, None))
        except Exception as err:
            queue.put((i, time.perf_counter() - t0, f"{type(err).__name__}: {str(err)[:200]}"))


def _setup(uri: str, spec_text: str, queue) -> None:
    from sweep.spec import parse_spec
    from sweep.tracking import Tracking

    spec = parse_spec(spec_text)
    tr = Tracking(uri)
    tr.prepare()
    # One trial logged first, untimed, into an experiment of its own: the server's workers load the
    # handlers of each request on its first use.
    warm = parse_spec(spec_text.replace(f"name: {spec.name}", f"name: {spec.name}-warm-up"))
    warm_exp = tr.experiment_id(warm.name)
    run_id = tr.start_trial(warm_exp, tr.parent_run(warm_exp, warm), warm.name, warm.trials[0], 1, warm.feature_kind)
    tr.finish_trial(run_id, warm.name, warm.trials[0], _result(warm.trials[0], np.random.default_rng(0)), 1,
                    warm.feature_kind, warm.episode_metrics_every)  # fmt: skip
    exp = tr.experiment_id(spec.name)
    queue.put((exp, tr.parent_run(exp, spec)))


def _count(uri: str, spec_text: str, exp: str, queue) -> None:
    from sweep.spec import parse_spec
    from sweep.tracking import TAG_KEY, Tracking

    spec = parse_spec(spec_text)
    runs = Tracking(uri).trial_runs(exp)
    per_key: dict[str, int] = {}
    for r in runs:
        if r.info.status == "FINISHED":
            per_key[r.data.tags[TAG_KEY]] = per_key.get(r.data.tags[TAG_KEY], 0) + 1
    lost = sum(1 for t in spec.trials if per_key.get(t.key, 0) == 0)
    doubled = sum(1 for v in per_key.values() if v > 1)
    queue.put((lost, doubled, len(runs)))


def _make_user(server, queue) -> None:
    from benchmarks.servers import create_user

    queue.put(create_user(server, "sweep"))


def _in_child(ctx, target, *args):
    """Run ``target`` in a forked child and return what it put on its queue: the parent never opens a
    connection, so that the writers forked from it share no socket."""
    queue = ctx.Queue()
    p = ctx.Process(target=target, args=(*args, queue))
    p.start()
    out = queue.get(timeout=1800)
    p.join()
    return out


def session_cpu_seconds(sid: int) -> float:
    """User + system CPU time of the live processes of session ``sid`` (the server and its workers)."""
    from benchmarks.servers import session_pids

    tick = os.sysconf("SC_CLK_TCK")
    total = 0
    for pid in session_pids(sid):
        try:
            fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
            total += int(fields[11]) + int(fields[12])  # utime, stime
        except (OSError, IndexError, ValueError):
            pass
    return total / tick


def run_load(
    uri: str, writers: int, trials_per_writer: int, tag: str, episodes: int, every: str, server_sid: int | None = None
) -> dict:
    """One batch: ``writers`` processes, ``trials_per_writer`` trials each, all starting together.

    ``server_cpu_s_per_trial`` (with ``server_sid``) is the server's CPU time per trial: unlike the
    rate, it does not depend on what else the machine runs, and a dedicated head of c cores records
    at most c / that many trials a second."""
    ctx = mp.get_context("fork")  # mlflow and numpy imported once, shared by the writers
    total = writers * trials_per_writer
    spec_text = SPEC.format(tag=tag, episodes=episodes, trials=total, every=every)
    exp, parent = _in_child(ctx, _setup, uri, spec_text)
    queue = ctx.Queue()
    barrier = ctx.Barrier(writers + 1)
    procs = [
        ctx.Process(
            target=_writer,
            args=(uri, spec_text, exp, parent, list(range(w, total, writers)), barrier, queue),
            daemon=True,
        )
        for w in range(writers)
    ]
    for p in procs:
        p.start()
    barrier.wait(timeout=1800)  # every writer has its client: the clock starts with the first request
    cpu0 = session_cpu_seconds(server_sid) if server_sid else float("nan")
    t0 = time.perf_counter()
    results = [queue.get(timeout=3600) for _ in range(total)]
    wall = time.perf_counter() - t0
    cpu = (session_cpu_seconds(server_sid) - cpu0) if server_sid else float("nan")
    for p in procs:
        p.join()
    lost, doubled, runs = _in_child(ctx, _count, uri, spec_text, exp)
    latency = np.array([r[1] for r in results if r[2] is None]) if results else np.zeros(0)
    errors = [r[2] for r in results if r[2] is not None]
    pct = np.percentile(latency, [50, 95, 99]) if latency.size else [float("nan")] * 3
    return {
        "writers": writers,
        "trials": total,
        "seconds": round(wall, 1),
        "trials_per_second": round((total - len(errors)) / wall, 2),
        "p50_s": round(float(pct[0]), 2),
        "p95_s": round(float(pct[1]), 2),
        "p99_s": round(float(pct[2]), 2),
        "server_cpu_s_per_trial": round(cpu / max(total - len(errors), 1), 3),
        "errors": len(errors),
        "lost": lost,
        "doubled": doubled,
        "runs": runs,
        "first_error": errors[0] if errors else "",
    }


def _load_average() -> str:
    try:
        return " ".join(Path("/proc/loadavg").read_text().split()[:3])
    except OSError:
        return "?"


def main(argv: list[str] | None = None) -> int:
    from benchmarks.servers import start_mlflow_server, start_postgres

    ap = argparse.ArgumentParser(prog="python -m benchmarks.logging_load", description=__doc__.split("\n\n")[0])
    ap.add_argument("--backends", default="sqlite,postgres", help="comma-separated: sqlite, postgres")
    ap.add_argument("--writers", default="4,16,64,128", help="comma-separated numbers of concurrent writers")
    ap.add_argument("--trials-per-writer", type=int, default=2)
    ap.add_argument("--min-trials", type=int, default=64, help="at least this many trials a batch (more per writer)")
    ap.add_argument("--episodes", type=int, default=10000, help="episodes per trial (10,000 in the paper presets)")
    ap.add_argument("--every", default="auto", help="episode_metrics_every of the logged trials")
    ap.add_argument("--server-workers", type=int, default=4, help="mlflow server --workers (MLflow's default: 4)")
    ap.add_argument("--auth-cache-seconds", type=int, default=0, help="basic-auth's auth_cache_ttl_seconds")
    ap.add_argument("--csv", default=None, help="append the rows to this CSV file")
    args = ap.parse_args(argv)
    os.environ.setdefault("MLFLOW_SUPPRESS_PRINTING_URL_TO_STDOUT", "true")  # as the sweep's actors
    # Imported here, once: the forked writers share them instead of each paying seconds of imports.
    import mlflow.server  # noqa: F401

    import sweep.spec  # noqa: F401
    import sweep.tracking  # noqa: F401
    import trials.config  # noqa: F401

    rows = []
    for backend in args.backends.split(","):
        with tempfile.TemporaryDirectory(prefix="hs-load-") as tmp:
            pg = start_postgres() if backend == "postgres" else None
            try:
                if pg is not None:
                    store, auth = pg.uri("mlflow"), pg.uri("mlflow_auth")
                else:
                    store, auth = f"sqlite:///{tmp}/mlflow.db", f"sqlite:///{tmp}/auth.db"
                t = time.perf_counter()
                server = start_mlflow_server(
                    store,
                    Path(tmp) / "server",
                    auth_db_uri=auth,
                    workers=args.server_workers,
                    auth_cache_seconds=args.auth_cache_seconds,
                )
                print(f"# {backend}: server up after {time.perf_counter() - t:.0f} s", file=sys.stderr, flush=True)
                try:
                    password = _in_child(mp.get_context("fork"), _make_user, server)
                    os.environ.update(MLFLOW_TRACKING_USERNAME="sweep", MLFLOW_TRACKING_PASSWORD=password)
                    for n in (int(x) for x in args.writers.split(",")):
                        per = max(args.trials_per_writer, -(-args.min_trials // n))
                        load_before = _load_average()
                        tag = f"{backend}-{n}-{args.every}-{args.auth_cache_seconds}"
                        row = run_load(server.uri, n, per, tag, args.episodes, args.every, server.proc.pid)
                        row = {
                            "backend": backend,
                            "server_workers": args.server_workers,
                            "every": args.every,
                            "auth_cache_s": args.auth_cache_seconds,
                            **row,
                            "load_before": load_before,
                            "load_after": _load_average(),
                        }
                        rows.append(row)
                        print(row, file=sys.stderr, flush=True)
                finally:
                    server.stop()
            finally:
                if pg is not None:
                    pg.stop()
    if args.csv and rows:
        new = not Path(args.csv).exists()
        with open(args.csv, "a", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(rows[0]))
            if new:
                w.writeheader()
            w.writerows(rows)
    cols = ["backend", "server_workers", "auth_cache_s", "every", "writers", "trials", "trials_per_second", "p50_s",
            "p95_s", "p99_s", "server_cpu_s_per_trial", "errors", "lost", "doubled"]  # fmt: skip
    print("| " + " | ".join(cols) + " |")
    print("|" + "---|" * len(cols))
    for r in rows:
        print("| " + " | ".join(str(r[c]) for c in cols) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
