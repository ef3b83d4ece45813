"""Whether the Atari agents learn: learning curves against frames, and the last episodes against random play.

Files: ``learning_curves.csv`` / ``.png`` (score against emulator frames, per game and configuration, with
the random agent's mean score on the same axes) and ``learning_vs_random.csv`` (per game and
configuration, the last ``LAST_EPISODES`` training episodes of every trial against random play and
against the agent's own first episodes).

The curves are read from each FINISHED trial's ``curve.csv`` (every training episode's return and length
in agent steps); an episode's frames are its agent steps times the protocol's frame skip.
"""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np
import pandas as pd

from envs.ale_protocols import PROTOCOLS
from sweep.report import style
from sweep.report.atari import game_name
from sweep.stats import welch

__all__ = [
    "LAST_EPISODES",
    "RANDOM_EPISODES",
    "CURVE_BINS",
    "episode_frames",
    "learning_curves",
    "learning_vs_random",
    "plot_learning_curves",
]

LAST_EPISODES = 100
"""Training episodes per trial that ``learning_vs_random`` compares with random play (issue 21: the last 100)."""

RANDOM_EPISODES = 30
"""Episodes of random play per game, the default of ``sweep report --random-episodes``."""

CURVE_BINS = 20
"""Frame bins of a learning curve: each point is the mean return of the episodes that ended in its bin."""

_CONFIG = ["game", "env_id", "hashing", "m", "alpha"]


def episode_frames(curves: pd.DataFrame, protocol: str = "paper") -> pd.DataFrame:
    """``curves`` (one row per episode: ``key``, ``episode``, ``return``, ``length`` in agent steps) with
    ``frames``: the emulator frames from the trial's start to the end of the episode."""
    skip = PROTOCOLS[protocol]["frame_skip"]
    c = curves.sort_values(["key", "episode"])
    return c.assign(frames=c.groupby("key")["length"].cumsum() * skip)


def learning_curves(curves: pd.DataFrame, max_frames: float, bins: int = CURVE_BINS) -> pd.DataFrame:
    """Per configuration and frame bin: the mean over trials of each trial's mean return in the bin.

    ``curves`` holds ``episode_frames``' columns and the configuration (``game``, ``env_id``, ``hashing``,
    ``m``, ``alpha``).  Bin i covers frames (i * w, (i + 1) * w] with w = ``max_frames / bins``; a trial
    with no episode ending in a bin does not count there (``trials`` says how many did).
    """
    width = max_frames / bins
    b = np.clip(np.ceil(curves["frames"].to_numpy() / width).astype(int) - 1, 0, bins - 1)
    per_trial = curves.assign(bin=b).groupby([*_CONFIG, "key", "bin"], as_index=False)["return"].mean()
    out = per_trial.groupby([*_CONFIG, "bin"], as_index=False).agg(
        score_mean=("return", "mean"), trials=("return", "size")
    )
    out["frames"] = (out["bin"] + 1) * width
    return out.drop(columns="bin")[[*_CONFIG, "frames", "score_mean", "trials"]]


def learning_vs_random(curves: pd.DataFrame, random_scores: dict[str, np.ndarray], level: float = 0.95) -> pd.DataFrame:
    """Per configuration: the last ``LAST_EPISODES`` training episodes of each trial, pooled, against random play.

    Two-sided Welch test at ``level`` of the pooled episode returns against the random agent's episode
    returns on the same game (``random_scores[env_id]``).  It treats the episodes as independent draws,
    which the last episodes of a trial whose policy changes slowly are only roughly; the trials' own
    means are in ``trial_means`` for a reader who wants the test over trials.

    Beating random play is not yet learning: the agent's first, untrained policy (zero weights, ties
    broken by action order) is not uniformly random, and can score above or below it.  So the same test
    is also made against the agent's own first ``LAST_EPISODES`` episodes (``start_mean``,
    ``verdict_vs_start``); in a trial of fewer than twice that many episodes the two sets overlap.
    """
    rows = []
    ordered = curves.sort_values(["key", "episode"]).groupby("key")
    last, first = ordered.tail(LAST_EPISODES), ordered.head(LAST_EPISODES)
    for cfg, g in last.groupby(_CONFIG, sort=True):
        row = dict(zip(_CONFIG, cfg, strict=True))
        rand = np.asarray(random_scores.get(row["env_id"], np.zeros(0)), dtype=float)
        agent = g["return"].to_numpy(dtype=float)
        start = first[first["key"].isin(set(g["key"]))]["return"].to_numpy(dtype=float)
        t, p = welch(agent, rand)
        t_start, p_start = welch(agent, start)
        means = g.groupby("key")["return"].mean()
        row |= {
            "trials": int(means.size),
            "episodes": int(agent.size),
            "score_mean": float(agent.mean()),
            "trial_means": " ".join(f"{v:.6g}" for v in means.to_numpy()),
            "random_mean": float(rand.mean()) if rand.size else float("nan"),
            "random_episodes": int(rand.size),
            "verdict": _verdict(t, p, level, "random"),
            "p_value": p,
            "start_mean": float(start.mean()),
            "verdict_vs_start": _verdict(t_start, p_start, level, "start"),
            "p_value_vs_start": p_start,
        }
        rows.append(row)
    return pd.DataFrame(rows)


def _verdict(t: float, p: float, level: float, than: str) -> str:
    if not np.isfinite(p):
        return "not tested"
    if p < 1.0 - level:
        return f"better than {than}" if t > 0 else f"worse than {than}"
    return "indistinguishable"


def plot_learning_curves(table: pd.DataFrame, random_scores: dict[str, np.ndarray], path: Path, name: str) -> Path:
    """One panel per game: each configuration's curve (colour: method, line style: m, marker: alpha), random play
    dashed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    games = sorted(table["env_id"].unique(), key=game_name)
    cols = min(len(games), 3)
    rows = -(-len(games) // cols)
    n_labels = table.groupby(["hashing", "m", "alpha"]).ngroups + 1  # + random play
    ncol = min(n_labels, 4)
    # The legend sits under the panels and is sized in inches, so that one game's panel with 16 curves
    # (the alpha sweep's first trials) is as wide as its legend and its title, and the legend clears the axis
    # label: a label such as "tug-of-war m=20000 α=0.01" takes about 2.3 in at 7 pt.
    legend_height = 0.16 * -(-n_labels // ncol) + 0.15
    width = max(4.2 * cols, 2.3 * ncol)
    # The title wraps to the figure's width (about 11 characters an inch at 10 pt): one game's panel alone
    # is narrower than the title on one line, whose ends were cut off.
    title = textwrap.fill(
        f"{name}: learning curves (each point: the episodes that ended in its frame bin)", int(width * 11)
    )
    title_height = 0.2 * (title.count("\n") + 1) + 0.15
    height = 3.2 * rows + legend_height + title_height + 0.05
    fig, axes = plt.subplots(rows, cols, figsize=(width, height), squeeze=False)
    sizes = sorted(table["m"].unique())
    alphas = sorted(table["alpha"].unique())
    dashes = ["-", "--", ":", "-."]
    markers = ["o", "s", "^", "v", "D", "x", "+", "*"]  # alpha: curves of one method and m differ by it alone
    for ax, env_id in zip(axes.flat, games, strict=False):
        g = table[table["env_id"] == env_id]
        for (h, m, a), c in g.groupby(["hashing", "m", "alpha"], sort=True):
            ax.plot(c["frames"] / 1e6, c["score_mean"], color=style.colour(h),
                    linestyle=dashes[sizes.index(m) % len(dashes)], lw=1.2,
                    marker=markers[alphas.index(a) % len(markers)], markersize=3, markevery=max(len(c) // 8, 1),
                    label=f"{style.method_label(h)} m={m} α={a:g}")  # fmt: skip
        rand = random_scores.get(env_id)
        if rand is not None and len(rand):
            ax.axhline(float(np.mean(rand)), color="0.35", linestyle=(0, (4, 3)), lw=1.0, label="random play")
        ax.set_title(game_name(env_id), fontsize=10)
        ax.set_xlabel("emulator frames (millions)")
        ax.set_ylabel("score (mean over trials)")
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[len(games) :]:
        ax.set_visible(False)
    handles, labels = axes.flat[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=ncol, fontsize=7, frameon=False)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout(rect=(0, legend_height / height, 1, 1 - title_height / height))
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
