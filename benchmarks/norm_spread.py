"""Does the spread of ||phi~||^2 explain why tug-of-war diverges at alpha >= 0.2 for small m? (issue 10, item 5)

Under tug-of-war hashing ||phi~||^2 = k + sum_{j != l} xi_j xi_l [h(j) = h(l)] is k only in expectation;
under standard hashing every collision adds (||phi~||^2 >= k, mean k (1 + (k - 1) / m)).  With alpha
divided by k, one SARSA(0) update moves Q(s, a) by alpha delta ||phi~||^2 / k, so a hash function whose
||phi~||^2 / k is large somewhere takes larger steps there.  Two measurements:

1. ``spread``: the range of ||phi~||^2 / k over random sets of k distinct keys and random hash functions
   (quantiles and extremes), for the issue's (k, m) pairs.
2. ``divergence``: Mountain Car trials of the quick protocol (lambda = 0.9, gamma = 1, epsilon = 0,
   accumulating, exact traces), per (method, m, alpha), N trials.  Each trial's hash function is
   summarised by the maximum (and the mean) of ||phi~(s, a)||^2 / k over the feature sets of a dense
   grid of states.  The diverged fraction is then compared between trials whose maximum is below and
   above the cell's median, and between the two methods on the *same* hash functions (the trials
   pair standard and tug-of-war on one h, agent seed and env seed).

    python -m benchmarks.norm_spread [--trials 20] [--episodes 500] [--m 20,35,61] [--alpha 0.2,0.5]
                                     [--layout per_action] [--out out/norm_spread]

Prints a JSON summary as its last line and writes ``trials.csv`` and ``spread.csv`` to ``--out``.
A bad argument names the flag and exits with code 2.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np

from features.hashing import Hasher
from trials.config import TrialConfig, derive_seed
from trials.plan import plan_trial
from trials.trial import make_hasher, make_tile_coder, run_trial

ROOT_SEED = 2012
GRID = 200  # states per dimension of the Mountain Car box whose feature sets are normed


def norms_over_k(hasher: Hasher, keys: np.ndarray) -> np.ndarray:
    """||phi~||^2 / k for each row of ``keys`` [R, k] (k distinct keys per row, each phi_j = 1)."""
    rows, k = keys.shape
    b = hasher.buckets(keys).reshape(keys.shape)
    s = hasher.signs(keys).reshape(keys.shape)
    # phi~ of row r is the per-bucket sum of its signs: one bincount over (row, bucket) cells
    phi = np.bincount((b + np.arange(rows)[:, None] * hasher.m).ravel(), weights=s.ravel(), minlength=rows * hasher.m)
    return (phi.reshape(rows, hasher.m) ** 2).sum(axis=1) / k


def spread(k: int, m: int, functions: int, sets: int, seed: int) -> dict:
    """Quantiles of ||phi~||^2 / k over ``sets`` random k-key sets under each of ``functions`` hash functions.

    Keys are uniform on [0, 2^40): a repeated key within a set has probability below k^2 / 2^41 (5e-5 at
    k = 10^4), which we neglect.
    """
    rng = np.random.default_rng(seed)
    out = {}
    for method in ("tug_of_war", "standard"):
        values = []
        for f in range(functions):
            keys = rng.integers(0, 1 << 40, size=(sets, k))
            values.append(norms_over_k(Hasher(method, m, derive_seed(seed, "spread", f)), keys))
        v = np.concatenate(values)
        out[method] = {
            "min": round(float(v.min()), 3),
            "q0.001": round(float(np.quantile(v, 0.001)), 3),
            "mean": round(float(v.mean()), 4),
            "q0.999": round(float(np.quantile(v, 0.999)), 3),
            "max": round(float(v.max()), 3),
            "n": int(v.size),
        }
    return out


def state_feature_sets(config: TrialConfig) -> tuple[np.ndarray, int]:
    """The distinct active-feature sets [R, k] of a GRID x GRID grid over the tiled box, and |A|."""
    plan = plan_trial(config)
    coder = make_tile_coder(plan)
    axes = [np.linspace(lo, hi, GRID) for lo, hi in zip(coder.low, coder.high, strict=True)]
    xs = np.stack(np.meshgrid(*axes), -1).reshape(-1, len(axes))
    return np.unique(coder.ids_batch(xs), axis=0), plan.n_actions


def trial_norms(config: TrialConfig, sets: np.ndarray, n_actions: int) -> tuple[float, float]:
    """(max, mean) of ||phi~(s, a)||^2 / k over the grid's feature sets and every action, for this trial's h."""
    hasher = make_hasher(plan_trial(config))
    if config.layout == "per_action":
        v = norms_over_k(hasher, sets)  # the key is the state feature; the action picks a table
    else:
        v = np.concatenate([norms_over_k(hasher, sets * n_actions + a) for a in range(n_actions)])
    return float(v.max()), float(v.mean())


def parse(argv: list[str]) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="python -m benchmarks.norm_spread", description=__doc__.splitlines()[0])
    p.add_argument("--trials", type=int, default=20)
    p.add_argument("--episodes", type=int, default=500)
    p.add_argument("--m", default="20,35,61")
    p.add_argument("--alpha", default="0.2,0.5")
    p.add_argument("--layout", default="per_action")
    p.add_argument("--out", default="out/norm_spread")
    args = p.parse_args(argv)
    try:
        args.m = [int(v) for v in args.m.split(",")]
        args.alpha = [float(v) for v in args.alpha.split(",")]
    except ValueError as err:
        p.error(f"--m/--alpha: comma-separated numbers expected ({err})")
    for flag, ok in (
        ("--trials", args.trials >= 1),
        ("--episodes", args.episodes >= 1),
        ("--m", min(args.m) >= 1),
        ("--alpha", min(args.alpha) > 0),
        ("--layout", args.layout in ("per_action", "shared")),
    ):
        if not ok:
            p.error(f"{flag}: invalid value")
    return args


def main(argv: list[str] | None = None) -> int:
    import pandas as pd

    args = parse(sys.argv[1:] if argv is None else argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    spreads = {
        f"k={k},m={m}": spread(k, m, functions=f, sets=n, seed=ROOT_SEED)
        for k, m, f, n in ((10, 20, 200, 500), (10_000, 1000, 50, 40))
    }
    pd.DataFrame([{"case": c, "method": meth, **v} for c, d in spreads.items() for meth, v in d.items()]).to_csv(
        out / "spread.csv", index=False
    )
    base = TrialConfig(
        env_id="MountainCar-v0",
        layout=args.layout,
        lambda_=0.9,
        gamma=1.0,
        epsilon=0.0,
        episodes=args.episodes,
        eval_episodes=0,
    )
    sets, n_actions = state_feature_sets(base)
    rows = []
    for m in args.m:
        for alpha in args.alpha:
            for i in range(args.trials):
                # one h, agent seed and env seed per (m, alpha, i), shared by both methods: a paired comparison
                seeds = dict(
                    seed=derive_seed(ROOT_SEED, "norm_spread", m, alpha, i),
                    hash_seed=derive_seed(ROOT_SEED, "norm_spread-hash", m, alpha, i),
                )
                for method in ("standard", "tug_of_war"):
                    config = dataclasses.replace(base, hashing=method, m=m, alpha=alpha, **seeds)
                    peak, mean = trial_norms(config, sets, n_actions)
                    result = run_trial(config)
                    rows.append(
                        {
                            "method": method,
                            "m": m,
                            "alpha": alpha,
                            "trial": i,
                            "max_norm_over_k": peak,
                            "mean_norm_over_k": mean,
                            "diverged": result.outcome == "diverged",
                            "episodes": len(result.episode_lengths),
                        }
                    )
            print(f"m = {m}, alpha = {alpha}: done ({time.perf_counter() - t0:.0f} s)", file=sys.stderr)
    frame = pd.DataFrame(rows)
    frame.to_csv(out / "trials.csv", index=False)
    cells = []
    for (method, m, alpha), sub in frame.groupby(["method", "m", "alpha"]):
        median = sub["max_norm_over_k"].median()
        low, high = sub[sub["max_norm_over_k"] <= median], sub[sub["max_norm_over_k"] > median]
        cells.append(
            {
                "method": method,
                "m": int(m),
                "alpha": float(alpha),
                "trials": len(sub),
                "diverged": round(float(sub["diverged"].mean()), 3),
                "max_norm_over_k_median": round(float(median), 3),
                "max_norm_over_k_range": [
                    round(float(sub["max_norm_over_k"].min()), 3),
                    round(float(sub["max_norm_over_k"].max()), 3),
                ],
                "diverged_below_median": round(float(low["diverged"].mean()), 3) if len(low) else None,
                "diverged_above_median": round(float(high["diverged"].mean()), 3) if len(high) else None,
            }
        )
    print(
        json.dumps(
            {
                "spread": spreads,
                "cells": cells,
                "layout": args.layout,
                "episodes": args.episodes,
                "seconds": round(time.perf_counter() - t0, 1),
            }
        )
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
