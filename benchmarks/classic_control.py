"""Agent steps per second on Mountain Car, side by side in one run: compiled path, generic path, pure Python.

    python -m benchmarks.classic_control [--seconds S] [--rounds R]

Setting: m = 1,000, 10 tilings of 9 x 9, lambda = 0.9, alpha = 0.1, fixed start, for standard and
tug-of-war hashing.  Each configuration is measured ``--rounds`` times, interleaved, and the median is
reported.  Time is the process's CPU time, so that other work on a shared machine skews the ratios
less (all three paths are single-threaded).  Prints a table, then one JSON line with the ratios:
``compiled_over_python`` (target >= 100) and ``tug_of_war_cost_over_standard`` (target <= 1.5).
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

from agents.config import TrialConfig
from agents.trial import run_trial
from benchmarks.pure_python import PurePythonSarsa

METHODS = ("standard", "tug_of_war")
PATHS = ("compiled", "generic", "pure_python")


def _trial_rate(hashing: str, path: str, seconds: float) -> float:
    """Steps per CPU second of ``run_trial``, growing the episode count until a run lasts ``seconds``."""
    base = dict(env_id="MountainCar-v0", hashing=hashing, m=1000, alpha=0.1, lambda_=0.9, eval_episodes=0, path=path)
    episodes = 20
    while True:
        t0 = time.process_time()
        result = run_trial(TrialConfig(**base, episodes=episodes))
        cpu = time.process_time() - t0
        if cpu >= seconds:
            return result.steps / cpu
        episodes = int(episodes * min(10.0, 1.5 * seconds / max(cpu, 1e-3)))


def _python_rate(hashing: str, seconds: float) -> float:
    agent = PurePythonSarsa(hashing, 1000)
    steps = 0
    t0 = time.process_time()
    while time.process_time() - t0 < seconds:
        steps += agent.episode()
    return steps / (time.process_time() - t0)


def measure(method: str, path: str, seconds: float) -> float:
    return _python_rate(method, seconds) if path == "pure_python" else _trial_rate(method, path, seconds)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=2.0, help="CPU seconds per measurement (default: %(default)s)")
    parser.add_argument("--rounds", type=int, default=3, help="interleaved rounds (default: %(default)s)")
    args = parser.parse_args(argv)
    for method in METHODS:  # load the compiled code before anything is timed
        run_trial(TrialConfig(hashing=method, m=1000, episodes=3, eval_episodes=0))
    samples: dict[tuple[str, str], list[float]] = {(m, p): [] for m in METHODS for p in PATHS}
    for _ in range(args.rounds):
        for method in METHODS:
            for path in PATHS:
                samples[(method, path)].append(measure(method, path, args.seconds))
    rows = {m: {p: statistics.median(samples[(m, p)]) for p in PATHS} for m in METHODS}
    print("steps per CPU second")
    print(f"{'hashing':<12}{'compiled':>14}{'generic':>14}{'pure python':>14}{'compiled/python':>18}")
    for method, r in rows.items():
        ratio = r["compiled"] / r["pure_python"]
        print(f"{method:<12}{r['compiled']:>14,.0f}{r['generic']:>14,.0f}{r['pure_python']:>14,.0f}{ratio:>18.1f}")
    summary = {
        "steps_per_cpu_second": rows,
        "compiled_over_python": {m: rows[m]["compiled"] / rows[m]["pure_python"] for m in METHODS},
        "generic_over_python": {m: rows[m]["generic"] / rows[m]["pure_python"] for m in METHODS},
        "tug_of_war_cost_over_standard": rows["standard"]["compiled"] / rows["tug_of_war"]["compiled"],
        "rounds": args.rounds,
    }
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
