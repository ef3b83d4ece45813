"""When does an Atari agent score its first point, and is its play before that random play?

    python -m benchmarks.first_point REPORT_DIR --game ALE/Freeway-v5 [--random-episodes 600] [--seed 1]
                                     [--out DIR]

Why: on a game whose only reward is rare (Freeway: a point per crossing), SARSA from zero weights has
every Q(s, a) = 0 and every delta = r + gamma Q' - Q = 0 until the first non-zero reward, so its weights
do not move, and every greedy choice is a tie broken uniformly at random.  Until its first point the
agent *is* the uniformly random agent, under either hashing method.  Whether a trial learns at all is
then whether random play scores within the trial's budget, which the method cannot change.  This reads a
committed report's learning curves (``curves.csv.gz``, every training episode's return, and
``trials.csv`` for each key's method, m and alpha) and tests that reading three ways:

1. The episodes before each trial's first point, pooled over trials, give a per-episode rate of scoring
   (events over exposure: a trial contributes its episodes up to and including the first scoring one,
   or all of them if it never scored).  Fresh random play (``--random-episodes`` episodes of
   ``trials.baselines.random_agent_atari`` under the report's protocol, from ``--seed``, not the report's
   own random-play seed) should score at the same rate: an exact conditional binomial test of two
   Poisson rates.
2. A constant rate predicts that the share of trials with no point after n episodes is (1 - p)^n.
3. Under random play the rate does not change with the episode index: the first half of the budget
   against the second, the same exact test.

Writes ``first_point.csv`` (per trial: method, m, alpha, episodes, first scoring episode or empty, mean
return after it), ``random_play.csv`` (the fresh episodes) and ``first_point.png`` (the share of trials
without a point against episodes, per method, beside the prediction from fresh random play), and prints a
JSON summary as its last line.  A bad argument names the flag and exits with code 2.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd
from scipy import stats

PROTOCOL = "paper"  # the protocol of every Atari sweep file that reports learning curves


def first_points(curves: pd.DataFrame, trials: pd.DataFrame, env_id: str) -> pd.DataFrame:
    """One row per trial of ``env_id``: its method, m, alpha, episodes, first scoring episode (NaN if none)
    and mean return per episode after it."""
    keys = trials[trials["env_id"] == env_id].set_index("key")
    rows = []
    for key, g in curves[curves["key"].isin(keys.index)].groupby("key"):
        r = g.sort_values("episode")["return"].to_numpy(dtype=float)
        hits = np.flatnonzero(r > 0)
        first = int(hits[0]) if len(hits) else None
        after = float(r[first + 1 :].mean()) if first is not None and first + 1 < len(r) else float("nan")
        t = keys.loc[key]
        rows.append(
            {
                "key": key,
                "hashing": t["hashing"],
                "m": int(t["m"]),
                "alpha": float(t["alpha"]),
                "episodes": len(r),
                "first_point": np.nan if first is None else first,
                "return_after": after,
            }
        )
    return pd.DataFrame(rows)


def events_and_exposure(table: pd.DataFrame, start: int = 0, stop: int | None = None) -> tuple[int, int]:
    """First points in episodes [start, stop) and the episodes at risk there (a trial is at risk until and
    including its first scoring episode)."""
    events = exposure = 0
    for first, n in zip(table["first_point"], table["episodes"], strict=True):
        end = n if stop is None else min(n, stop)
        last = end if np.isnan(first) else min(end, int(first) + 1)  # episodes at risk end after the first point
        exposure += max(0, last - start)
        events += int(not np.isnan(first) and start <= first < end)
    return events, exposure


def rate_interval(events: int, exposure: int, level: float = 0.95) -> tuple[float, float]:
    """The exact (Garwood) interval of a Poisson rate per unit of exposure."""
    a = (1 - level) / 2
    lo = stats.chi2.ppf(a, 2 * events) / 2 / exposure if events else 0.0
    hi = stats.chi2.ppf(1 - a, 2 * events + 2) / 2 / exposure
    return float(lo), float(hi)


def rates_differ(k1: int, e1: int, k2: int, e2: int) -> float:
    """Two-sided p of the exact conditional test that two Poisson rates are equal: given k1 + k2 events,
    k1 is binomial with p = e1 / (e1 + e2)."""
    if k1 + k2 == 0:
        return 1.0
    return float(stats.binomtest(k1, k1 + k2, e1 / (e1 + e2)).pvalue)


def summarise(table: pd.DataFrame, random_scores: np.ndarray) -> dict:
    """The three checks of the module docstring, as numbers."""
    k, e = events_and_exposure(table)
    kr, er = int((random_scores > 0).sum()), len(random_scores)
    episodes = int(table["episodes"].max())
    half = episodes // 2
    k1, e1 = events_and_exposure(table, 0, half)
    k2, e2 = events_and_exposure(table, half, None)
    p = k / e
    never = int(table["first_point"].isna().sum())
    per_method = {}
    for (method, m), g in table.groupby(["hashing", "m"]):
        per_method[f"{method} m={m}"] = {
            "trials": len(g),
            "scored": int(g["first_point"].notna().sum()),
            "return_after_first_point": round(float(g["return_after"].mean()), 3),
        }
    return {
        "trials": len(table),
        "never_scored": never,
        "agents_rate_before_first_point": p,
        "agents_rate_interval": rate_interval(k, e),
        "agents_events_exposure": [k, e],
        "random_rate": kr / er,
        "random_rate_interval": rate_interval(kr, er),
        "random_events_exposure": [kr, er],
        "p_agents_vs_random": rates_differ(k, e, kr, er),
        "predicted_never_scored_share": (1 - p) ** episodes,
        "observed_never_scored_share": never / len(table),
        "first_half_rate": k1 / e1 if e1 else float("nan"),
        "second_half_rate": k2 / e2 if e2 else float("nan"),
        "p_first_vs_second_half": rates_differ(k1, e1, k2, e2),
        "per_method": per_method,
    }


def plot(table: pd.DataFrame, summary: dict, path: Path, game: str) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    episodes = int(table["episodes"].max())
    n = np.arange(episodes + 1)
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for method, g in table.groupby("hashing"):
        first = g["first_point"].to_numpy(dtype=float)
        share = [(np.isnan(first) | (first >= i)).mean() for i in n]
        ax.step(n, share, where="post", label=f"{method} ({len(g)} trials)")
    lo, hi = summary["random_rate_interval"]
    rate = summary["random_rate"]
    ax.plot(n, (1 - rate) ** n, "k--", lw=1, label=f"fresh random play, rate {rate:.4f}")
    ax.fill_between(n, (1 - hi) ** n, (1 - lo) ** n, color="k", alpha=0.12, lw=0, label="its exact 95% interval")
    ax.set_xlabel("training episode")
    ax.set_ylabel("share of trials with no point yet")
    ax.set_ylim(0, 1.02)
    ax.set_title(f"{game}: the first point", fontsize=10)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("report", type=Path, help="a report folder with curves.csv.gz and trials.csv")
    parser.add_argument("--game", required=True, help="the env_id, e.g. ALE/Freeway-v5")
    parser.add_argument("--random-episodes", type=int, default=600, help="fresh random-play episodes (default 600)")
    parser.add_argument("--seed", type=int, default=1, help="their seed (default 1; reports draw theirs from 0)")
    parser.add_argument("--out", type=Path, default=None, help="where to write (default: out/first_point)")
    args = parser.parse_args(argv)
    curves_path, trials_path = args.report / "curves.csv.gz", args.report / "trials.csv"
    for path in (curves_path, trials_path):
        if not path.is_file():
            print(f"first_point: report: no file {path}", file=sys.stderr)
            return 2
    if args.random_episodes < 1:
        print(f"first_point: --random-episodes: must be 1 or more; got {args.random_episodes}", file=sys.stderr)
        return 2
    trials = pd.read_csv(trials_path)
    if args.game not in set(trials["env_id"]):
        print(f"first_point: --game: {args.game} is not in {trials_path}", file=sys.stderr)
        return 2
    table = first_points(pd.read_csv(curves_path), trials, args.game)
    if table.empty:
        print(f"first_point: --game: {curves_path} has no episodes of {args.game}", file=sys.stderr)
        return 2
    out = args.out or Path("out") / "first_point"
    out.mkdir(parents=True, exist_ok=True)

    from trials.baselines import random_agent_atari  # ale-py only once the input is checked

    print(f"first_point: {len(table)} trials; drawing {args.random_episodes} random-play episodes of {args.game}")
    scores, lengths = random_agent_atari(args.game, args.random_episodes, PROTOCOL, args.seed)
    random = pd.DataFrame(
        {"env_id": args.game, "protocol": PROTOCOL, "seed": args.seed, "episode": np.arange(len(scores))}
    )
    random["score"], random["length"] = scores, lengths
    summary = summarise(table, scores)
    table.to_csv(out / "first_point.csv", index=False)
    random.to_csv(out / "random_play.csv", index=False)
    plot(table, summary, out / "first_point.png", args.game.removeprefix("ALE/").removesuffix("-v5"))
    for name, value in summary.items():
        if name != "per_method":
            print(f"  {name}: {value}")
    for cell, value in summary["per_method"].items():
        print(f"  {cell}: {value}")
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
