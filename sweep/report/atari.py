"""Figure 3 and the Welch counts (Sec. 4.2.2), for ``ALE/...`` runs: inter-algorithm normalised
scores, score distributions, the game-independent alpha of an alpha sweep, and per m the games where
one method is significantly better / worse / not different than another at 99%.

Files: ``normalized_scores.csv``, ``score_distribution.png`` / ``.csv``, ``welch.csv`` and
``welch_games.csv``, ``alpha_selection.csv`` / ``.png`` after an alpha sweep, and ``alpha_pairing.csv``
under ``sweep report --alpha-from``.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pandas as pd

from envs.ale_protocols import is_atari
from sweep.report import style
from sweep.report.summary import PAIRS
from sweep.stats import welch

__all__ = [
    "PAPER_ALPHAS",
    "PAPER_WELCH",
    "PAPER_GAMES",
    "TIE_RTOL",
    "game_name",
    "normalized_scores",
    "atari_alpha_selection",
    "alpha_pairing",
    "alpha_from_label",
    "score_distribution",
    "welch_counts",
    "plot_score_distribution",
    "plot_alpha_selection",
]

PAPER_ALPHAS: dict[tuple[str, int], float] = {
    ("standard", 1000): 0.01,
    ("standard", 5000): 0.05,
    ("standard", 20000): 0.2,
    ("tug_of_war", 1000): 0.5,
    ("tug_of_war", 5000): 0.5,
    ("tug_of_war", 20000): 0.5,
}
"""The alpha the paper chose per (hashing, m) with its own alpha sweep (Sec. 4.2.2), beside the selection."""

PAPER_WELCH: dict[int, tuple[int, int]] = {1000: (38, 5), 5000: (41, 7), 20000: (35, 5)}
"""Per m, the games where the paper found tug-of-war significantly better and worse than standard hashing
(Sec. 4.2.2, two-tailed Welch at 99%), of ``PAPER_GAMES``; ``welch.csv`` puts them beside its own counts."""

PAPER_GAMES = 55

TIE_RTOL = 1e-12
"""Scores of a game closer than this (relative) count as equal for the all-equal rule."""


def game_name(env_id: str) -> str:
    """The game of an ``ALE/...`` id: its CamelCase ROM name, e.g. ``ALE/SpaceInvaders-v5`` -> ``SpaceInvaders``."""
    m = re.fullmatch(r"ALE/(.+?)(?:-v\d+)?", env_id)
    return m.group(1) if m else env_id


def normalized_scores(trials: pd.DataFrame) -> pd.DataFrame:
    """Per game and configuration: the score and the inter-algorithm normalised score (Sec. 4.2.2).

    A configuration is (hashing, m, alpha); in the paper's sweep each (hashing, m) has one alpha.
    The score s is the mean over the FINISHED trials (diverged ones included) of ``final_score``,
    the mean training return over the last 500 episodes.  ``z = (s - r_min) / (r_max - r_min)``,
    with r_min and r_max the lowest and highest scores among that game's configurations.

    **All-equal rule**: in a game where every configuration has the same score (to a relative
    ``TIE_RTOL``), every configuration gets ``z = 1``.  Each is then tied for the highest score, and
    a configuration tied for the highest score gets z = 1 in any other game too; the rule moves
    every configuration's distribution by the same amount, so it changes no comparison.
    A configuration without a score in a game (no trial recorded a whole episode) has ``z`` NaN.

    :returns: columns ``game``, ``hashing``, ``m``, ``score_mean``, ``score_std`` (sample standard
        deviation over trials, NaN below 2), ``n``, ``z``, then ``alpha``, ``diverged`` (trials) and ``env_id``.
    """
    cols = ["game", "hashing", "m", "score_mean", "score_std", "n", "z", "alpha", "diverged", "env_id"]
    t = trials[trials["env_id"].map(is_atari)]
    rows = []
    for (env_id, hashing, m, alpha), g in t.groupby(["env_id", "hashing", "m", "alpha"], sort=True):
        x = g["final_score"].dropna().to_numpy(dtype=np.float64)
        rows.append(
            dict(
                game=game_name(env_id),
                hashing=hashing,
                m=int(m),
                alpha=float(alpha),
                env_id=env_id,
                n=int(x.size),
                score_mean=float(x.mean()) if x.size else math.nan,
                score_std=float(x.std(ddof=1)) if x.size > 1 else math.nan,
                diverged=int((g["outcome"] == "diverged").sum()),
            )
        )
    out = pd.DataFrame(rows, columns=cols)
    if out.empty:
        return out
    z = np.full(len(out), math.nan)
    for _, idx in out.groupby("game", sort=False).groups.items():
        s = out.loc[idx, "score_mean"].to_numpy(dtype=np.float64)
        ok = np.isfinite(s)
        if not ok.any():
            continue
        lo, hi = s[ok].min(), s[ok].max()
        pos = out.index.get_indexer(idx)
        if hi - lo <= TIE_RTOL * max(abs(hi), abs(lo)):
            z[pos[ok]] = 1.0
        else:
            z[pos[ok]] = (s[ok] - lo) / (hi - lo)
    out["z"] = z
    return out.sort_values(["game", "hashing", "m", "alpha"]).reset_index(drop=True)


def alpha_from_label(source: str | Path) -> str:
    """The name of an ``--alpha-from`` analysis: ``alpha-from-paper``, or ``alpha-from-file`` for an
    alpha_selection.csv.  Its report folder's suffix and its MLflow artifact folder; the one place it is spelt
    (``sweeps/report_into_docs.sh`` asks for it too)."""
    return "alpha-from-paper" if str(source) == "paper" else "alpha-from-file"


def alpha_pairing(source: str | Path) -> dict[tuple[str, int], float]:
    """``sweep report --alpha-from``: the alpha per (hashing, m) that the cross-game analysis uses, given
    rather than selected on the report's own trials.

    ``paper``: ``PAPER_ALPHAS``.  Otherwise an ``alpha_selection.csv`` that an alpha sweep's report wrote:
    its ``selected`` rows.  So that a comparison is judged on trials its alpha was not chosen on, as the
    paper chose its alpha on the training games' sweep and compared the methods on new trials.

    :raises ValueError: naming what is wrong with ``source``.
    """
    if str(source) == "paper":
        return dict(PAPER_ALPHAS)
    path = Path(source)
    if not path.is_file():
        raise ValueError(f"{source}: no such file; give 'paper' or an alpha_selection.csv")
    try:
        table = pd.read_csv(path)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as err:
        raise ValueError(f"{source}: not a CSV ({str(err).strip()[:120]})") from None
    missing = {"hashing", "m", "alpha", "selected"} - set(table.columns)
    if missing:
        raise ValueError(
            f"{source}: no column {', '.join(sorted(missing))}; an alpha_selection.csv has hashing, m, alpha, selected"
        )
    chosen = table[table["selected"].astype(str).str.lower() == "true"]
    if chosen.empty:
        raise ValueError(f"{source}: no row is selected")
    twice = chosen[chosen.duplicated(["hashing", "m"], keep=False)]
    if not twice.empty:
        h, m = twice.iloc[0][["hashing", "m"]]
        raise ValueError(f"{source}: more than one alpha is selected for {h}, m={m}")
    try:
        rows = zip(chosen["hashing"], chosen["m"], chosen["alpha"], strict=True)
        return {(str(h), int(m)): float(a) for h, m, a in rows}
    except ValueError as err:
        raise ValueError(f"{source}: a selected row's m or alpha is not a number ({err})") from None


def atari_alpha_selection(scores: pd.DataFrame) -> pd.DataFrame:
    """The paper's game-independent alpha per (hashing, m), from an alpha sweep (Sec. 4.2.2).

    "We chose the step-size alpha using a parameter sweep over the training games: we selected the
    best-performing alpha which never resulted in divergence in the value function."  Here: among
    the alphas of a (hashing, m) with no diverged trial on any game, the one with the highest mean
    over the games of ``z`` (``normalized_scores`` over all the sweep's configurations), ties going
    to the smaller alpha.  A (hashing, m) whose every alpha diverged somewhere has no selection.  An alpha
    scored on fewer games than the sweep has (a part still running: ``--include-incomplete``) is not
    selected, because its mean is over other games than the rest's.

    :returns: one row per (hashing, m, alpha): ``games`` (with a score), ``diverged_games``,
        ``mean_z``, ``selected`` (bool), ``alpha_edge`` (on the selected row, ``lowest`` or ``highest``
        when it is an end of the alphas run for its (hashing, m), where the best alpha may lie beyond
        the grid; else empty: the same column as Figure 2's) and ``paper_alpha`` (``PAPER_ALPHAS``'
        value for the (hashing, m), NaN where the paper ran no such configuration).
    """
    cols = ["hashing", "m", "alpha", "games", "diverged_games", "mean_z", "selected", "alpha_edge", "paper_alpha"]
    if scores.empty:
        return pd.DataFrame(columns=cols)
    g = scores.groupby(["hashing", "m", "alpha"], sort=True)
    out = pd.DataFrame(
        {
            "games": g["z"].count(),
            "diverged_games": g["diverged"].apply(lambda d: int((d > 0).sum())),
            "mean_z": g["z"].mean(),
        }
    ).reset_index()
    out["selected"] = False
    out["alpha_edge"] = ""
    n_games = scores["game"].nunique()
    for _, idx in out.groupby(["hashing", "m"]).groups.items():
        run = out.loc[idx]
        ok = run[(run["diverged_games"] == 0) & (run["games"] == n_games)]
        if not ok.empty:
            best = ok.sort_values(["mean_z", "alpha"], ascending=[False, True]).index[0]
            out.loc[best, "selected"] = True
            alpha, alphas = out.loc[best, "alpha"], run["alpha"]
            if alphas.nunique() > 1 and alpha in (alphas.min(), alphas.max()):
                out.loc[best, "alpha_edge"] = "lowest" if alpha == alphas.min() else "highest"
    out["paper_alpha"] = [PAPER_ALPHAS.get((h, int(m)), np.nan) for h, m in zip(out["hashing"], out["m"], strict=True)]
    return out[cols]


def score_distribution(scores: pd.DataFrame, xs: np.ndarray | None = None) -> pd.DataFrame:
    """Inter-algorithm score distributions (Figure 3): per configuration, the fraction of games with z >= x.

    The denominator is every game of the analysis, so a configuration missing a score in a game
    counts that game as below every x.

    :param xs: the x values (default 0, 0.01, ..., 1).
    :returns: columns ``hashing``, ``m``, ``alpha``, ``x``, ``fraction``.
    """
    xs = np.linspace(0.0, 1.0, 101) if xs is None else np.asarray(xs, dtype=np.float64)
    games = scores["game"].nunique()
    parts = []
    for (hashing, m, alpha), g in scores.groupby(["hashing", "m", "alpha"], sort=True):
        z = g["z"].to_numpy(dtype=np.float64)
        z = z[np.isfinite(z)]
        fraction = (z[None, :] >= xs[:, None]).sum(axis=1) / games
        parts.append(
            pd.DataFrame({"hashing": hashing, "m": int(m), "alpha": float(alpha), "x": xs, "fraction": fraction})
        )
    if not parts:
        return pd.DataFrame(columns=["hashing", "m", "alpha", "x", "fraction"])
    return pd.concat(parts, ignore_index=True)


def welch_counts(trials: pd.DataFrame, level: float = 0.99) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Per pair of methods and m, the games where the method is significantly better / worse / not
    different than its baseline (Sec. 4.2.2).

    The pairs are ``PAIRS`` whose two methods both ran (the paper's is tug-of-war against standard
    hashing).  For each m and each game, a two-tailed Welch t-test (``sweep.stats.welch``, i.e.
    ``scipy.stats.ttest_ind`` with ``equal_var=False``) of the method's per-trial ``final_score``
    against the baseline's, at ``level`` (99% as in the paper: significant when p < 0.01); "better"
    means a higher mean score.  Every game of the analysis is counted once per pair and m, so the
    three counts add up to the number of games:

    * a game with fewer than 2 scored trials on either side (or a side missing) is *not testable*
      and counts as ``no_difference``;
    * zero variance on both sides: equal constants count as ``no_difference``, different constants
      as ``better`` or ``worse`` (the difference is exact); zero variance on one side only is an
      ordinary Welch test.

    The trials must have one alpha per (game, hashing, m), as the paper's ``cases`` give (a
    ``ValueError`` otherwise: select the alphas first, ``atari_alpha_selection``).

    :returns: ``(counts, per_game)``: counts with columns ``method``, ``baseline``, ``m``,
        ``better``, ``worse``, ``no_difference``, ``games`` (their sum), and, for tug-of-war against standard
        hashing at the paper's m, the paper's counts over its 55 games (``paper_better``, ``paper_worse``,
        ``paper_no_difference``, ``paper_games``; blank elsewhere); per game ``method``, ``baseline``, ``m``, ``game``,
        ``method_mean``, ``baseline_mean``, ``method_n``, ``baseline_n``, ``t``, ``p_value``,
        ``testable``, ``verdict`` (one of the three count names), ``method_alpha``, ``baseline_alpha``.
    """
    atari = trials[trials["env_id"].map(is_atari)]
    _check_one_alpha(atari)
    games = sorted({game_name(e) for e in atari["env_id"]})
    atari = atari.assign(game=atari["env_id"].map(game_name))
    present = set(atari["hashing"])
    rows = []
    for method, baseline in PAIRS:
        if not {method, baseline} <= present:
            continue
        t = atari[atari["hashing"].isin((method, baseline))]
        for m in sorted(t["m"].unique()):
            for game in games:
                cell = t[(t["m"] == m) & (t["game"] == game)]
                rows.append(_welch_game(cell, method, baseline, m, game, level))
    cols = ["method", "baseline", "m", "game", "method_mean", "baseline_mean", "method_n", "baseline_n"]
    cols += ["t", "p_value", "testable", "verdict", "method_alpha", "baseline_alpha"]
    per_game = pd.DataFrame(rows, columns=cols)
    return _count_verdicts(per_game), per_game


def _check_one_alpha(atari: pd.DataFrame) -> None:
    """A ``ValueError`` naming the first (env_id, hashing, m) that ran several alphas."""
    several = atari.groupby(["env_id", "hashing", "m"])["alpha"].nunique()
    if (several > 1).any():
        env_id, hashing, m = several[several > 1].index[0]
        raise ValueError(f"{env_id}, {hashing}, m={m} has several alphas; Welch tests compare one per (hashing, m)")


def _welch_game(cell: pd.DataFrame, method: str, baseline: str, m: int, game: str, level: float) -> dict:
    """One game's ``welch_counts`` row at one m: the Welch test of the method's ``final_score`` against
    the baseline's, and its verdict (``no_difference`` also when the test is not possible)."""
    side = {h: cell[cell["hashing"] == h]["final_score"].dropna().to_numpy() for h in (method, baseline)}
    alphas = {h: cell[cell["hashing"] == h]["alpha"].max() for h in (method, baseline)}
    stat, p = welch(side[method], side[baseline])
    if math.isnan(p) or p >= 1 - level:
        verdict = "no_difference"
    else:
        verdict = "better" if side[method].mean() > side[baseline].mean() else "worse"
    return dict(
        method=method,
        baseline=baseline,
        m=int(m),
        game=game,
        method_mean=float(side[method].mean()) if side[method].size else math.nan,
        baseline_mean=float(side[baseline].mean()) if side[baseline].size else math.nan,
        method_n=int(side[method].size),
        baseline_n=int(side[baseline].size),
        t=stat,
        p_value=p,
        testable=not math.isnan(p),
        verdict=verdict,
        method_alpha=alphas[method],
        baseline_alpha=alphas[baseline],
    )


def _count_verdicts(per_game: pd.DataFrame) -> pd.DataFrame:
    """Per (method, baseline, m): how many games each verdict of ``per_game`` has, 0 for none."""
    counts = []
    for (method, baseline, m), g in per_game.groupby(["method", "baseline", "m"], sort=False):
        c = g["verdict"].value_counts()
        counts.append(
            dict(
                method=method,
                baseline=baseline,
                m=int(m),
                **{k: int(c.get(k, 0)) for k in ("better", "worse", "no_difference")},
            )
        )
    out = pd.DataFrame(counts, columns=["method", "baseline", "m", "better", "worse", "no_difference"])
    out["games"] = out[["better", "worse", "no_difference"]].sum(axis=1)
    # The paper's counts, on its 55 games, for its own pair only; blank elsewhere.
    paper = [
        PAPER_WELCH.get(int(m)) if (meth, base) == ("tug_of_war", "standard") else None
        for meth, base, m in zip(out["method"], out["baseline"], out["m"], strict=True)
    ]
    out["paper_better"] = pd.array([c[0] if c else None for c in paper], dtype="Int64")
    out["paper_worse"] = pd.array([c[1] if c else None for c in paper], dtype="Int64")
    out["paper_no_difference"] = pd.array([PAPER_GAMES - sum(c) if c else None for c in paper], dtype="Int64")
    out["paper_games"] = pd.array([PAPER_GAMES if c else None for c in paper], dtype="Int64")
    return out


_M_STYLES = ("-", "--", ":", "-.")  # one line style per table size; the colour is the method's


def plot_score_distribution(distribution: pd.DataFrame, games: int, path: Path, name: str) -> Path:
    """Figure 3: one line per configuration, fraction of games with normalised score >= x.

    The colour is the method's (``style.METHOD_COLOURS``, as in every figure); the line style is the
    table size m: solid for the smallest, then dashed, dotted, dash-dotted.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ms = sorted(distribution["m"].unique())
    dash = {m: _M_STYLES[i % len(_M_STYLES)] for i, m in enumerate(ms)}
    fig, ax = plt.subplots(figsize=(6.6, 4.6))
    several = distribution.groupby(["hashing", "m"])["alpha"].nunique().max() > 1
    methods = style.method_order(distribution["hashing"].unique())
    order = sorted(
        distribution.groupby(["hashing", "m", "alpha"]).groups, key=lambda k: (methods.index(k[0]), k[1], k[2])
    )
    for hashing, m, alpha in order:
        g = distribution[
            (distribution["hashing"] == hashing) & (distribution["m"] == m) & (distribution["alpha"] == alpha)
        ]
        label = f"{style.method_label(hashing)}, m={m:,}" + (f", α={alpha:g}" if several else f" (α={alpha:g})")
        ax.plot(
            g["x"],
            g["fraction"],
            linestyle=dash[m],
            color=style.colour(hashing),
            label=label,
            drawstyle="steps-post",
            linewidth=1.8,
        )
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1.02)
    ax.set_xlabel("inter-algorithm normalised score x")
    ax.set_ylabel("fraction of games with score ≥ x")
    ax.set_title(f"{name}: inter-algorithm score distributions over {games} games\n(Sec. 4.2.2, Figure 3)", fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def plot_alpha_selection(selection: pd.DataFrame, games: int, path: Path, name: str) -> Path:
    """The alpha sweep's rule drawn: per m, each method's mean normalised score over the games against
    alpha (``atari_alpha_selection``), an alpha that diverged on some game as an open marker on the axis
    floor, the selected alpha ringed, and the paper's alpha as a tick of the method's colour at the top.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sizes = sorted(selection["m"].unique())
    methods = style.method_order(selection["hashing"].unique())
    fig, axes = plt.subplots(1, len(sizes), figsize=(3.4 * len(sizes) + 0.4, 3.6), squeeze=False, sharey=True)
    for ax, m in zip(axes[0], sizes, strict=True):
        for h in methods:
            g = selection[(selection["hashing"] == h) & (selection["m"] == m)].sort_values("alpha")
            if g.empty:
                continue
            c, marker = style.colour(h), style.METHOD_MARKERS.get(h, "o")
            ok = g[g["diverged_games"] == 0]
            ax.plot(ok["alpha"], ok["mean_z"], color=c, marker=marker, linestyle=style.METHOD_LINESTYLES.get(h, "-"),
                    lw=1.4, markersize=5, label=style.method_label(h))  # fmt: skip
            bad = g[g["diverged_games"] > 0]
            ax.scatter(bad["alpha"], np.zeros(len(bad)), marker=marker, facecolors="none", edgecolors=c, s=36, lw=1.2)
            chosen = g[g["selected"]]
            ax.scatter(chosen["alpha"], chosen["mean_z"], s=170, facecolors="none", edgecolors=c, lw=1.6)
            for r in chosen[chosen["alpha_edge"].fillna("") != ""].itertuples():
                ax.annotate("*", (r.alpha, r.mean_z), xytext=(6, 4), textcoords="offset points", color=c, fontsize=11)
            paper = g["paper_alpha"].dropna()
            if not paper.empty:
                ax.plot([paper.iloc[0]], [1.0], marker="v", color=c, markersize=7, clip_on=False)
        ax.set_xscale("log")
        grid = sorted(selection["alpha"].unique())
        ax.set_xticks(grid, [f"{a:g}" for a in grid])
        ax.minorticks_off()
        ax.set_ylim(0, 1.0)
        ax.set_title(f"m = {m:,}", fontsize=9)
        ax.set_xlabel("α", fontsize=9)
        ax.grid(alpha=0.3)
        ax.tick_params(labelsize=8)
    axes[0, 0].set_ylabel(f"mean normalised score over {games} games", fontsize=8)
    axes[0, 0].legend(fontsize=7, loc="upper left")
    edge = "; *: at an end of the alphas run" if (selection["alpha_edge"].fillna("") != "").any() else ""
    fig.suptitle(
        f"{name}: the alpha rule (ringed: selected; open, on the floor: diverged on some game; ▼: the paper's "
        f"alpha{edge})",
        fontsize=9,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
