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
return after it, and over the ``--window`` episodes right after it: an exploratory read of how fast each
case learns once started, not a test the comparison was designed for), ``random_play.csv`` (the fresh
episodes) and ``first_point.png`` (the share of trials without a point against episodes, per method,
beside the prediction from fresh random play), and prints a
JSON summary as its last line.  With the game's mean ||phi~||^2 / k (``--norms``, from
``benchmarks.atari_norms``) it also reads the window's return against the effective step alpha ||phi~||^2 / k
that one update takes, and what the method adds given that step (exploratory, like the window).  Random play
is drawn once into the output folder and reused while the game, protocol, seed, count and ale-py match
(``sweep.report.random_play``).  A bad argument names the flag and exits with code 2.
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

from sweep.report.atari import game_name
from sweep.report.random_play import RANDOM_PLAY_FILE, random_play

PROTOCOL = "paper"  # the protocol of every Atari sweep file that reports learning curves
REPO = Path(__file__).resolve().parent.parent
NORMS = REPO / "docs" / "figures" / "atari_norms.csv"  # mean ||phi~||^2 / k per game, method and m


def effective_steps(table: pd.DataFrame, norms: pd.DataFrame, game: str) -> np.ndarray:
    """alpha ||phi~||^2 / k per trial: the step one update takes on Q(s, a), with the game's mean norm
    (``benchmarks.atari_norms``); NaN where the norms file has no such game, method or m."""
    row = norms.set_index("game").loc[game] if game in set(norms["game"]) else None
    out = []
    for method, m, alpha in zip(table["hashing"], table["m"], table["alpha"], strict=True):
        column = f"{method}_{m}_mean"
        out.append(alpha * float(row[column]) if row is not None and column in row else np.nan)
    return np.asarray(out, dtype=float)


def window_against_step(table: pd.DataFrame) -> dict:
    """How the return over the window after the first point goes with the effective step, and what the
    method adds given the step: Spearman over trials and over cases, and least squares of the return on
    log(step) and a tug-of-war indicator (coefficients, standard errors, two-sided p).  Exploratory."""
    d = table.dropna(subset=["return_window", "effective_step"])
    if len(d) < 5 or d["hashing"].nunique() < 2:
        return {}
    cases = d.groupby(["hashing", "m", "alpha"]).agg(step=("effective_step", "first"), w=("return_window", "mean"))
    x = np.column_stack([np.ones(len(d)), np.log(d["effective_step"]), (d["hashing"] == "tug_of_war").astype(float)])
    y = d["return_window"].to_numpy(dtype=float)
    coef, *_ = np.linalg.lstsq(x, y, rcond=None)
    resid = y - x @ coef
    dof = len(d) - x.shape[1]
    se = np.sqrt(np.diag(resid @ resid / dof * np.linalg.inv(x.T @ x)))
    p = 2 * stats.t.sf(np.abs(coef / se), dof)
    return {
        "trials": len(d),
        "spearman_trials": float(stats.spearmanr(d["effective_step"], d["return_window"]).statistic),
        "spearman_cases": float(stats.spearmanr(cases["step"], cases["w"]).statistic),
        "cases": len(cases),
        "per_log_step": [float(coef[1]), float(se[1]), float(p[1])],
        "tug_of_war_given_step": [float(coef[2]), float(se[2]), float(p[2])],
    }


def first_points(curves: pd.DataFrame, trials: pd.DataFrame, env_id: str, window: int = 10) -> pd.DataFrame:
    """One row per trial of ``env_id``: its method, m, alpha, episodes, first scoring episode (NaN if none),
    the mean return per episode after it, and over the ``window`` episodes right after it (NaN if fewer
    remain), which compares trials that started at different episodes over the same span."""
    keys = trials[trials["env_id"] == env_id].set_index("key")
    rows = []
    for key, g in curves[curves["key"].isin(keys.index)].groupby("key"):
        r = g.sort_values("episode")["return"].to_numpy(dtype=float)
        hits = np.flatnonzero(r > 0)
        first = int(hits[0]) if len(hits) else None
        after = float(r[first + 1 :].mean()) if first is not None and first + 1 < len(r) else float("nan")
        span = (
            float(r[first + 1 : first + 1 + window].mean()) if first is not None and first + window < len(r) else np.nan
        )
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
                "return_window": span,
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
    per_method, per_case = {}, {}
    for (method, m), g in table.groupby(["hashing", "m"]):
        per_method[f"{method} m={m}"] = {
            "trials": len(g),
            "scored": int(g["first_point"].notna().sum()),
            "return_after_first_point": round(float(g["return_after"].mean()), 3),
        }
    for (method, m, alpha), g in table.groupby(["hashing", "m", "alpha"]):
        w = g["return_window"].dropna()
        per_case[f"{method} m={m} alpha={alpha:g}"] = {
            "trials": len(w),
            "effective_step": round(float(g["effective_step"].iloc[0]), 3) if "effective_step" in g else None,
            "return_window": round(float(w.mean()), 2),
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
        "per_case_window": per_case,
        "window_against_step": window_against_step(table) if "effective_step" in table else {},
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
    parser.add_argument("--window", type=int, default=10, help="episodes after the first point to average (10)")
    parser.add_argument("--norms", type=Path, default=NORMS, help="mean norms per game (default: the committed one)")
    parser.add_argument("--out", type=Path, default=None, help="where to write (default: out/first_point)")
    args = parser.parse_args(argv)
    curves_path, trials_path = args.report / "curves.csv.gz", args.report / "trials.csv"
    for path in (curves_path, trials_path):
        if not path.is_file():
            print(f"first_point: report: no file {path}", file=sys.stderr)
            return 2
    if args.window < 1:
        print(f"first_point: --window: must be 1 or more; got {args.window}", file=sys.stderr)
        return 2
    if not args.norms.is_file():
        print(f"first_point: --norms: no file {args.norms}", file=sys.stderr)
        return 2
    if args.random_episodes < 1:
        print(f"first_point: --random-episodes: must be 1 or more; got {args.random_episodes}", file=sys.stderr)
        return 2
    trials = pd.read_csv(trials_path)
    if args.game not in set(trials["env_id"]):
        print(f"first_point: --game: {args.game} is not in {trials_path}", file=sys.stderr)
        return 2
    table = first_points(pd.read_csv(curves_path), trials, args.game, args.window)
    if table.empty:
        print(f"first_point: --game: {curves_path} has no episodes of {args.game}", file=sys.stderr)
        return 2
    game = game_name(args.game)  # the norms file's and the figure's name of it, e.g. Freeway
    table["effective_step"] = effective_steps(table, pd.read_csv(args.norms), game)
    out = args.out or Path("out") / "first_point"
    out.mkdir(parents=True, exist_ok=True)

    print(f"first_point: {len(table)} trials; {args.random_episodes} random-play episodes of {args.game}")
    # Drawn once and kept in the output folder: the same game, protocol, seed, count and ale-py reuse them.
    scores, random, reused = random_play([args.game], args.random_episodes, PROTOCOL, out, args.seed)
    print(f"first_point: random play {'reused from' if reused else 'drawn into'} {out / RANDOM_PLAY_FILE}")
    summary = summarise(table, scores[args.game])
    table.to_csv(out / "first_point.csv", index=False)
    random.to_csv(out / RANDOM_PLAY_FILE, index=False)
    plot(table, summary, out / "first_point.png", game)
    for name, value in summary.items():
        if not name.startswith("per_"):
            print(f"  {name}: {value}")
    for cell, value in summary["per_method"].items():
        print(f"  {cell}: {value}")
    print(f"  the {args.window} episodes after the first point, mean return per case (exploratory):")
    for cell, value in summary["per_case_window"].items():
        print(f"    {cell}: {value}")
    if summary["window_against_step"]:
        print(f"  against the effective step alpha ||phi~||^2 / k: {summary['window_against_step']}")
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
