"""What the sweep service costs: the same trials run directly and through ``sweep run``.

    python -m benchmarks.sweep_overhead [--episodes 1000] [--trials 3] [--workers N] [--episode-metrics-every K]

1. **direct**: one process per core (``multiprocessing``, spawn), each calling ``run_trial``;
   no Ray, no MLflow.
2. **sweep**: the same sweep file through the ``sweep run`` driver, with an embedded local Ray and
   a fresh SQLite MLflow store, every trial logged in full.

Both timings include starting the worker processes and importing the learner; the sweep's also
includes the actors' MLflow logging.  The headline ratio is aggregate agent steps/s of the sweep's
trial phase over the direct run's (target >= 0.9 on 2 cores); the end-to-end ratio also counts
Ray's start-up and the creation of the database, a fixed cost of several seconds per invocation.
The trials are deterministic, so both ways must take exactly the same number of agent steps.
"""

from __future__ import annotations

import argparse
import io
import multiprocessing as mp
import os
import sys
import tempfile
import time
from pathlib import Path

from trials.config import TrialConfig


def _sweep_text(episodes: int, trials: int, every: int | str = "auto") -> str:
    return f"""\
name: sweep-overhead
seed: 1
env: {{id: MountainCar-v0, max_episode_steps: 5000}}
features: {{kind: tiles, tilings: 10, bins: 9}}
hashing: [standard, tug_of_war]
m: [500, 2000]
alpha: [0.1, 0.5]
lambda: 0.9
gamma: 1.0
epsilon: 0.0
episodes: {episodes}
eval_episodes: 10
trials: {trials}
episode_metrics_every: {every}
"""


def _direct_one(config: TrialConfig) -> tuple[str, int]:
    from trials.trial import run_trial

    r = run_trial(config)
    return config.env_id, int(r.steps)


def direct(configs: list[TrialConfig], workers: int) -> tuple[int, float]:
    t0 = time.perf_counter()
    with mp.get_context("spawn").Pool(workers) as pool:
        steps = sum(s for _, s in pool.imap_unordered(_direct_one, configs, chunksize=1))
    return steps, time.perf_counter() - t0


def through_sweep(text: str, workers: int, root: Path) -> tuple[int, float, float]:
    import ray

    from sweep.driver import Driver
    from sweep.spec import parse_spec
    from sweep.tracking import resolve_tracking_uri

    t0 = time.perf_counter()
    spec = parse_spec(text)
    uri = resolve_tracking_uri(f"sqlite:///{root / 'mlflow.db'}")
    ray.init(num_cpus=workers, include_dashboard=False, logging_level="WARNING")
    try:
        stats = Driver(spec, uri, out=io.StringIO(), summary_out=io.StringIO()).run()
    finally:
        ray.shutdown()
    if stats.finished != stats.total:
        raise SystemExit(f"the sweep did not finish: {stats.failures}")
    share = stats.log_seconds / max(stats.log_seconds + stats.compute_seconds, 1e-9)
    print(f"sweep:  MLflow logging took {100 * share:.0f}% of the actors' time", file=sys.stderr)
    return stats.steps, stats.trial_seconds, time.perf_counter() - t0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.sweep_overhead", description=__doc__.split("\n\n")[0])
    ap.add_argument("--episodes", type=int, default=1000, help="training episodes per trial (default: %(default)s)")
    ap.add_argument("--trials", type=int, default=3, help="trials per grid cell, 8 cells (default: %(default)s)")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="processes / Ray CPUs (default: cores)")
    ap.add_argument(
        "--episode-metrics-every",
        default="auto",
        help="episode_metrics_every of the sweep file: auto (<= 250 points per metric) or k (default: %(default)s)",
    )
    args = ap.parse_args(argv)

    from sweep.spec import parse_spec

    text = _sweep_text(args.episodes, args.trials, args.episode_metrics_every)
    configs = [t.config for t in parse_spec(text).trials]
    print(f"{len(configs)} Mountain Car trials of {args.episodes} episodes, {args.workers} workers", file=sys.stderr)

    d_steps, d_seconds = direct(configs, args.workers)
    print(f"direct: {d_steps} steps in {d_seconds:.2f} s = {d_steps / d_seconds:,.0f} steps/s", file=sys.stderr)
    with tempfile.TemporaryDirectory(prefix="sweep-overhead-") as tmp:
        s_steps, s_seconds, s_wall = through_sweep(text, args.workers, Path(tmp))
    print(
        f"sweep:  {s_steps} steps in {s_seconds:.2f} s = {s_steps / s_seconds:,.0f} steps/s "
        f"(end to end {s_wall:.2f} s, with Ray start-up and a new database)",
        file=sys.stderr,
    )
    if s_steps != d_steps:
        print(f"warning: the two ways took different numbers of steps ({d_steps} vs {s_steps})", file=sys.stderr)
    ratio = (s_steps / s_seconds) / (d_steps / d_seconds)
    e2e = (s_steps / s_wall) / (d_steps / d_seconds)
    print(f"throughput ratio sweep/direct: {ratio:.3f} (target >= 0.9); end to end: {e2e:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
