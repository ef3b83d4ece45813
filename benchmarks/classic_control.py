"""Agent steps per second on Mountain Car, side by side in one run: compiled path, generic path, pure Python.

    python -m benchmarks.classic_control [--seconds S]

Setting: m = 1,000, 10 tilings of 9 x 9, lambda = 0.9, alpha = 0.1, fixed start, for standard and
tug-of-war hashing.  Prints a table, then one JSON line with the ratios:
``compiled_over_python`` (target >= 100) and ``tug_of_war_cost_over_standard`` (target <= 1.5).
"""

from __future__ import annotations

import argparse
import json

from agents.config import TrialConfig
from agents.trial import run_trial
from benchmarks.pure_python import steps_per_second as pure_python_steps_per_second

METHODS = ("standard", "tug_of_war")


def _trial_rate(hashing: str, path: str, seconds: float) -> float:
    base = dict(env_id="MountainCar-v0", hashing=hashing, m=1000, alpha=0.1, lambda_=0.9, eval_episodes=0, path=path)
    run_trial(TrialConfig(**base, episodes=5))  # load the compiled code before timing
    episodes, rate = 20, 0.0
    while True:
        result = run_trial(TrialConfig(**base, episodes=episodes))
        rate = result.steps_per_second
        if result.seconds >= seconds:
            return rate
        episodes = int(episodes * min(10.0, 1.5 * seconds / max(result.seconds, 1e-3)))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=3.0, help="time per measurement (default: %(default)s)")
    args = parser.parse_args(argv)
    rows: dict[str, dict[str, float]] = {}
    for method in METHODS:
        rows[method] = {
            "compiled": _trial_rate(method, "compiled", args.seconds),
            "generic": _trial_rate(method, "generic", args.seconds),
            "pure_python": pure_python_steps_per_second(method, 1000, args.seconds)[0],
        }
    print(f"{'hashing':<12}{'compiled':>14}{'generic':>14}{'pure python':>14}{'compiled/python':>18}")
    for method, r in rows.items():
        ratio = r["compiled"] / r["pure_python"]
        print(f"{method:<12}{r['compiled']:>14,.0f}{r['generic']:>14,.0f}{r['pure_python']:>14,.0f}{ratio:>18.1f}")
    summary = {
        "steps_per_second": rows,
        "compiled_over_python": {m: rows[m]["compiled"] / rows[m]["pure_python"] for m in METHODS},
        "generic_over_python": {m: rows[m]["generic"] / rows[m]["pure_python"] for m in METHODS},
        "tug_of_war_cost_over_standard": rows["standard"]["compiled"] / rows["tug_of_war"]["compiled"],
    }
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
