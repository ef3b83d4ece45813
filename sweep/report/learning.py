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


def learning_vs_random(
    curves: pd.DataFrame,
    random_scores: dict[str, np.ndarray],
    level: float = 0.95,
    trials: pd.DataFrame | None = None,
) -> pd.DataFrame:
    """Per configuration: the last ``LAST_EPISODES`` training episodes of each trial, pooled, against random play.

    Two-sided Welch test at ``level`` of the pooled episode returns against the random agent's episode
    returns on the same game (``random_scores[env_id]``).  It treats the episodes as independent draws,
    which the last episodes of a trial whose policy changes slowly are only roughly; the trials' own
    means are in ``trial_means`` for a reader who wants the test over trials.

    Beating random play is not yet learning: the agent learns from its first reward on, so its first
    episodes are not random play, and can score above or below it.  So the same test is also made
    against the agent's own first ``LAST_EPISODES`` episodes (``start_mean``, ``verdict_vs_start``); in a
    trial of fewer than twice that many episodes the two sets overlap.

    ``trials`` (the report's trials: ``key``, ``outcome`` and the configuration's columns) adds
    ``diverged``, how many of a configuration's trials diverged, and a "not tested" row for a
    configuration whose every trial diverged before its first episode ended, which has no episode.
    """
    rows = []
    ordered = curves.sort_values(["key", "episode"]).groupby("key")
    last, first = ordered.tail(LAST_EPISODES), ordered.head(LAST_EPISODES)
    diverged: dict[tuple, int] = {}
    if trials is not None and not trials.empty:
        diverged = (trials["outcome"] == "diverged").groupby([trials[c] for c in _CONFIG]).sum().astype(int).to_dict()
    untested = {"trials": 0, "episodes": 0, "verdict": "not tested", "verdict_vs_start": "not tested"}
    for cfg in sorted(set(diverged) - set(last.groupby(_CONFIG).groups)):
        rows.append(dict(zip(_CONFIG, cfg, strict=True)) | untested | {"diverged": diverged[cfg]})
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
        if diverged:
            row["diverged"] = diverged.get(cfg, 0)
        rows.append(row)
    return pd.DataFrame(rows).sort_values(_CONFIG, ignore_index=True) if rows else pd.DataFrame(rows)


def _verdict(t: float, p: float, level: float, than: str) -> str:
    if not np.isfinite(p):
        return "not tested"
    if p < 1.0 - level:
        return f"better than {than}" if t > 0 else f"worse than {than}"
    return "indistinguishable"


def plot_learning_curves(table: pd.DataFrame, random_scores: dict[str, np.ndarray], path: Path, name: str) -> Path:
    """A panel per game (row) and table size m (column): each method's curve per alpha, random play dashed.

    Colour and line style are the method's (``style``), and a larger alpha is a deeper shade of it, so that
    one panel holds a few curves that read apart.  One panel per game held every configuration (30 curves
    in the alpha sweep), told apart only by marker and line style.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import to_rgb
    from matplotlib.lines import Line2D

    games = sorted(table["env_id"].unique(), key=game_name)
    sizes = sorted(table["m"].unique())
    methods = style.method_order(table["hashing"].unique())
    alphas = {h: sorted(table.loc[table["hashing"] == h, "alpha"].unique()) for h in methods}

    def shade(h: str, a: float) -> tuple[float, float, float]:
        # From 35% of the method's colour (the rest white) at its smallest alpha to the full colour at its largest.
        k = alphas[h].index(a)
        t = 1.0 if len(alphas[h]) == 1 else 0.35 + 0.65 * k / (len(alphas[h]) - 1)
        return tuple(1 - t * (1 - c) for c in to_rgb(style.colour(h)))

    cols, rows = len(sizes), len(games)
    entries = [(h, a) for h in methods for a in alphas[h]]
    ncol = min(len(entries) + 1, 6)
    legend_height = 0.17 * -(-(len(entries) + 1) // ncol) + 0.15
    width = max(3.3 * cols, 1.9 * ncol)
    title = textwrap.fill(
        f"{name}: learning curves (each point: the episodes that ended in its frame bin; deeper shade: larger α)",
        int(width * 11),
    )
    title_height = 0.18 * (title.count("\n") + 1) + 0.06
    height = 2.6 * rows + legend_height + title_height + 0.05
    fig, axes = plt.subplots(rows, cols, figsize=(width, height), squeeze=False, sharex=True)
    for r, env_id in enumerate(games):
        rand = random_scores.get(env_id)
        for c, m in enumerate(sizes):
            ax = axes[r, c]
            g = table[(table["env_id"] == env_id) & (table["m"] == m)]
            for (h, a), curve in g.groupby(["hashing", "alpha"], sort=True):
                ax.plot(curve["frames"] / 1e6, curve["score_mean"], color=shade(h, a), lw=1.3,
                        linestyle=style.METHOD_LINESTYLES.get(h, "-"), marker=style.METHOD_MARKERS.get(h, "o"),
                        markersize=2.5, markevery=max(len(curve) // 6, 1))  # fmt: skip
            if rand is not None and len(rand):
                ax.axhline(float(np.mean(rand)), color="0.35", linestyle=(0, (4, 3)), lw=1.0)
            ax.set_title(f"{game_name(env_id)}, m = {m:,}", fontsize=9)
            ax.grid(alpha=0.3)
            ax.tick_params(labelsize=8)
            if c == 0:
                ax.set_ylabel("score (mean over trials)", fontsize=8)
            if r == rows - 1:
                ax.set_xlabel("emulator frames (millions)", fontsize=8)
    handles = [
        Line2D([], [], color=shade(h, a), lw=1.3, linestyle=style.METHOD_LINESTYLES.get(h, "-"),
               marker=style.METHOD_MARKERS.get(h, "o"), markersize=3)
        for h, a in entries
    ]  # fmt: skip
    labels = [f"{style.method_label(h)} α={a:g}" for h, a in entries]
    handles.append(Line2D([], [], color="0.35", linestyle=(0, (4, 3)), lw=1.0))
    labels.append("random play")
    fig.legend(handles, labels, loc="lower center", ncol=ncol, fontsize=7, frameon=False)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout(rect=(0, legend_height / height, 1, 1))  # tight_layout makes room for the suptitle itself
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
