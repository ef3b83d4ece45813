"""Figure 2 (Sec. 4.2.1), for Mountain Car and Acrobot runs: steps to goal against m at the paper's
alpha, and the per-m Welch comparisons of the methods.

``performance_vs_m.csv`` / ``.png``: evaluation steps to goal of the best never-diverged alpha
against m, every trial drawn, bootstrap 95% intervals, the random agent's level.
``comparison.csv``: per m and pair of methods (tug-of-war against standard hashing; with
``dependent_sign`` runs, also dependent sign against each), a two-sided Welch test at 95%.
``divergence_vs_m.csv`` / ``.png``: the fraction of trials that diverged, per method, m and alpha,
with Wilson 95% intervals.  The paper's rule drops an alpha at the first diverged trial, so this is
what decides which alphas Figure 2 may use, and why a point is missing.
"""

from __future__ import annotations

import functools
import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from sweep.report import style
from sweep.report.summary import PAIRS, alpha_list, possible_range
from sweep.stats import bootstrap_ci, mean_ci, welch, wilson_ci

__all__ = [
    "FIGURE2_ENVS",
    "PAIRS",
    "STEPS_RULE",
    "AT_CAP_RULE",
    "RANGE_RULE",
    "out_of_range",
    "mark_out_of_range",
    "random_agent_steps",
    "score_diverged_at_cap",
    "figure2_performance",
    "figure2_comparison",
    "figure2_divergence",
    "plot_performance",
    "plot_divergence",
]

FIGURE2_ENVS = ("MountainCar-v0", "AcrobotBook-v0", "Acrobot-v1")
"""The environments of the paper's Figure 2, in panel order: Mountain Car (left), then Acrobot (right) as the
book defines it (``AcrobotBook-v0``, docs/acrobot.md) and as gymnasium does (``Acrobot-v1``, a variant)."""

STEPS_RULE = "lowest mean eval_length_mean (evaluation steps) among never-diverged alphas"
"""How Figure 2 selects: the paper's rule applied to the measure Figure 2 reports."""

AT_CAP_RULE = (
    "lowest mean eval_length_mean (evaluation steps) among all alphas, each diverged trial scored at the "
    "episode cap (a sensitivity reading, not the paper's rule)"
)
"""``sweep report --diverged-at-cap``: no alpha is disqualified; a diverged trial counts as the worst
possible outcome instead.  It asks whether the paper's rule, which turns one diverged trial in 100
into a missing point, decides a comparison."""


RANGE_RULE = (
    "lowest mean eval_length_mean (evaluation steps) among alphas with no trial diverged or out of range "
    "(a value estimate below -2 x cap or above +cap while learning; a reading of 'diverge', not the paper's)"
)
"""Figure 2 when "diverge" is read from the values: with gamma = 1, a reward of -1 a step and an episode
cap H, every true value lies in [-H, 0].  A trial whose estimates left [-2H, +H], farther outside the
possible range than the range is wide, counts as diverged, beside the paper's own test (|Q| or |delta|
beyond 1e9).  The margin keeps ordinary approximation error (an estimate a little above 0, as
tug-of-war's stalled agents show) from counting; anything beyond it is no value of any policy."""


def out_of_range(trials: pd.DataFrame) -> pd.Series:
    """Per trial: its value estimates left [-2H, +H] while learning (``RANGE_RULE``); False where unknown."""
    cap = trials["max_episode_steps"].astype(float)
    low = pd.to_numeric(trials.get("q_min", pd.Series(np.nan, index=trials.index)), errors="coerce")
    high = pd.to_numeric(trials.get("q_max", pd.Series(np.nan, index=trials.index)), errors="coerce")
    return ((low < -2.0 * cap) | (high > cap)).fillna(False).astype(bool)


def mark_out_of_range(trials: pd.DataFrame) -> pd.DataFrame:
    """A copy of ``trials`` in which each trial that ``out_of_range`` flags has ``outcome`` diverged."""
    out = trials.copy()
    out.loc[out_of_range(out), "outcome"] = "diverged"
    return out


def score_diverged_at_cap(trials: pd.DataFrame) -> pd.DataFrame:
    """A copy of ``trials`` in which each diverged trial's ``eval_length_mean`` is its episode cap.

    A diverged trial has no evaluation (its weights are not finite); the cap is the most steps an
    evaluation episode can take, so this scores it as a policy that never reaches the goal.
    """
    out = trials.copy()
    hit = out["outcome"] == "diverged"
    out["eval_length_mean"] = out["eval_length_mean"].astype(float)
    out.loc[hit, "eval_length_mean"] = out.loc[hit, "max_episode_steps"].astype(float)
    return out


def _at_cap(performance: pd.DataFrame) -> bool:
    """Whether the performance table was selected by ``AT_CAP_RULE`` (its ``reading`` column says so)."""
    return _reading(performance) == "diverged_at_cap"


def _reading(performance: pd.DataFrame) -> str:
    """The reading of "diverge" a performance table was made under: ``paper``, ``diverged_at_cap`` or
    ``out_of_range`` (``figure2_performance``'s ``reading`` column; an empty table is ``paper``)."""
    if len(performance) == 0 or "reading" not in performance:
        return "paper"
    return str(performance["reading"].iloc[0])


def _scored(trials: pd.DataFrame, performance: pd.DataFrame) -> pd.DataFrame:
    """The trials as the performance table scored them."""
    return score_diverged_at_cap(trials) if _at_cap(performance) else trials


def random_agent_steps(env_id: str, max_episode_steps: int = 5000, env_kwargs: dict | None = None) -> float:
    """Mean steps to goal of the uniformly random policy: Figure 2's reference level.

    The mean of ``trials.baselines.random_agent_lengths(env_id, episodes=500, max_episode_steps, seed=0)``
    (capped episodes count at the cap), with Acrobot's ``book_or_nips`` taken from the runs' ``env_kwargs``.
    Each level is simulated once per process, however many tables and readings ask for it.
    """
    variant = None
    if env_kwargs and "book_or_nips" in env_kwargs:
        variant = str(env_kwargs["book_or_nips"])
    return _random_agent_mean(env_id, int(max_episode_steps), variant)


@functools.cache
def _random_agent_mean(env_id: str, max_episode_steps: int, book_or_nips: str | None) -> float:
    from trials.baselines import random_agent_lengths

    kwargs = {} if book_or_nips is None else {"book_or_nips": book_or_nips}
    lengths = random_agent_lengths(env_id, episodes=500, max_episode_steps=max_episode_steps, seed=0, **kwargs)
    return float(np.mean(lengths))


def _selected(trials: pd.DataFrame, env_id: str, hashing: str, m: int, alpha: float) -> np.ndarray:
    sel = trials[
        (trials["env_id"] == env_id) & (trials["hashing"] == hashing) & (trials["m"] == m) & (trials["alpha"] == alpha)
    ]
    return sel["eval_length_mean"].dropna().to_numpy(dtype=np.float64)


def figure2_performance(
    trials: pd.DataFrame,
    random_steps: dict[str, float] | None = None,
    at_cap: bool = False,
    out_of_range: bool = False,
) -> pd.DataFrame:
    """Figure 2's points: per (env_id, hashing, m), the paper's alpha and its steps to goal (Sec. 4.2.1).

    The paper's rule: "for each domain and each hashing method we performed a parameter sweep over
    the learning rate alpha and selected the best value which did not cause the value estimates to
    diverge".  Here an alpha is admissible for (env_id, hashing, m) when none of its FINISHED trials
    has ``outcome=diverged``, and the best admissible alpha is the one with the lowest mean
    ``eval_length_mean`` (evaluation steps to goal, alpha = 0), ties going to the smaller alpha
    (``STEPS_RULE``).  When no alpha is admissible, the row has no point (``alpha``, ``steps_mean``
    NaN) and ``note`` says why.

    :param trials: ``trial_values`` of the runs (other environments are ignored).
    :param random_steps: ``env_id -> random_agent_steps``; computed when not given.
    :param at_cap: select by ``AT_CAP_RULE`` instead: every alpha is admissible and each diverged
        trial is scored at the episode cap (``score_diverged_at_cap``); ``diverged_alphas`` then lists
        the alphas with a diverged trial, none of them disqualified.
    :param out_of_range: select by ``RANGE_RULE`` instead: a trial whose value estimates left the
        possible range counts as diverged (``mark_out_of_range``).
    :returns: columns ``env_id``, ``hashing``, ``m``, ``alpha``, ``selected_by`` (the rule, in words),
        ``reading`` (``paper``, ``diverged_at_cap`` or ``out_of_range``: which the code tests), ``steps_mean`` (mean
        over the trials of ``eval_length_mean``), ``ci_low`` and ``ci_high`` (the percentile-bootstrap
        95% interval, within [0, the episode cap]: what the figure draws), ``ci95`` (Student-t
        half-width, as ``mean_ci``), ``n``, ``reached_goal`` (how many of the n trials evaluate below the
        episode cap: on bimodal outcomes the mean mostly counts these), ``alphas`` (those run),
        ``diverged_alphas`` (those disqualified), ``alpha_edge`` (``lowest`` or ``highest`` when the
        selected alpha is an end of the alphas run: the optimum may lie beyond the grid; else empty),
        ``max_episode_steps``, ``random_agent_steps``, ``note``.
    """
    cols = ["env_id", "hashing", "m", "alpha", "selected_by", "reading", "steps_mean", "ci_low", "ci_high", "ci95"]
    cols += ["n", "reached_goal", "alphas", "diverged_alphas", "alpha_edge", "max_episode_steps", "random_agent_steps"]
    cols += ["note"]
    t = trials[trials["env_id"].isin(FIGURE2_ENVS)]
    if t.empty:
        return pd.DataFrame(columns=cols)
    t, rule, reading = _under_reading(t, at_cap, out_of_range)
    random_steps = dict(random_steps or {})
    rows = []
    for (env_id, hashing, m), g in t.groupby(["env_id", "hashing", "m"], sort=True):
        cap = int(g["max_episode_steps"].iloc[0])
        if env_id not in random_steps:
            random_steps[env_id] = random_agent_steps(env_id, cap, g["env_kwargs"].iloc[0])
        candidates, diverged = _alpha_candidates(g, at_cap)
        alphas = sorted(g["alpha"].unique())
        row = dict(
            env_id=env_id, hashing=hashing, m=int(m), alphas=alpha_list(alphas), selected_by=rule, reading=reading
        )
        row.update(diverged_alphas=alpha_list(diverged), max_episode_steps=cap, random_agent_steps=random_steps[env_id])
        if candidates:
            row.update(_point(t, env_id, hashing, m, min(candidates), alphas, cap))
        else:
            row.update(_no_point(diverged, alphas))
        rows.append(row)
    order = {e: i for i, e in enumerate(FIGURE2_ENVS)}
    out = pd.DataFrame(rows, columns=cols).astype({"reached_goal": "Int64"})  # empty where there is no point
    out = out.sort_values(["env_id", "hashing", "m"], key=lambda c: c.map(order) if c.name == "env_id" else c)
    return out.reset_index(drop=True)


def _under_reading(t: pd.DataFrame, at_cap: bool, out_of_range: bool) -> tuple[pd.DataFrame, str, str]:
    """The trials as the asked reading of "diverge" scores them, the rule's words (``selected_by``) and
    the reading's name (``reading``): the paper's, ``AT_CAP_RULE`` or ``RANGE_RULE``."""
    if at_cap and out_of_range:
        raise ValueError("at_cap and out_of_range are two readings; ask for one at a time")
    if at_cap:
        t = score_diverged_at_cap(t)
    if out_of_range:
        t = mark_out_of_range(t)
    rule = AT_CAP_RULE if at_cap else RANGE_RULE if out_of_range else STEPS_RULE
    reading = "diverged_at_cap" if at_cap else "out_of_range" if out_of_range else "paper"
    return t, rule, reading


def _alpha_candidates(g: pd.DataFrame, at_cap: bool) -> tuple[list[tuple], list[float]]:
    """One (env_id, hashing, m)'s admissible alphas as ``(mean, alpha, half, n)`` (``mean_ci`` of
    ``eval_length_mean``, those with an evaluation), and the alphas with a diverged trial, which
    only ``at_cap`` admits."""
    candidates, diverged = [], []
    for alpha, a in g.groupby("alpha", sort=True):
        if (a["outcome"] == "diverged").any():
            diverged.append(alpha)
            if not at_cap:
                continue
        mean, half, n = mean_ci(a["eval_length_mean"].tolist())
        if n:
            candidates.append((mean, alpha, half, n))
    return candidates, diverged


def _point(t: pd.DataFrame, env_id: str, hashing: str, m: int, best: tuple, alphas: list, cap: int) -> dict:
    """The point of the selected alpha (``best``, the lowest mean of ``_alpha_candidates``): its steps
    to goal with both intervals, how many trials reached the goal, and whether it is an end of the grid."""
    mean, alpha, half, n = best
    steps = _selected(t, env_id, hashing, m, alpha)
    _, low, high, _ = bootstrap_ci(steps, bounds=possible_range(env_id, "eval_length_mean", cap))
    row = dict(alpha=alpha, steps_mean=mean, ci_low=low, ci_high=high, ci95=half, n=n, note="")
    row.update(reached_goal=int((steps < cap).sum()))
    edge = "lowest" if alpha == alphas[0] else "highest" if alpha == alphas[-1] else ""
    row.update(alpha_edge=edge if len(alphas) > 1 else "")
    return row


def _no_point(diverged: list[float], alphas: list) -> dict:
    """The fields of a row without a point (no admissible alpha), and in ``note`` why."""
    why = (
        "every alpha diverged in some trial"
        if len(diverged) == len(alphas)
        else "no evaluation (eval_length_mean) for any alpha that never diverged"
    )
    row = dict(alpha=math.nan, steps_mean=math.nan, ci_low=math.nan, ci_high=math.nan, ci95=math.nan)
    row.update(n=0, alpha_edge="", note=why)
    return row


def figure2_comparison(trials: pd.DataFrame, performance: pd.DataFrame, level: float = 0.95) -> pd.DataFrame:
    """Per (env_id, pair of methods, m): the method against its baseline at the alphas Figure 2 selected.

    The pairs are ``PAIRS`` whose two methods both ran on that environment.  A two-sided Welch
    t-test (``sweep.stats.welch``) on the per-trial ``eval_length_mean`` of the two selected alphas;
    significant when p < 1 - ``level``.  Fewer steps is better.  ``verdict`` is ``METHOD better``
    (e.g. ``tug_of_war better``), ``BASELINE better`` or ``indistinguishable`` (also when the test is
    not possible for lack of 2 trials on a side, which ``note`` then says), and ``not tested`` when
    one method has no admissible alpha at that m (every alpha diverged somewhere): there is then
    nothing to compare, and ``note`` says which.

    :returns: columns ``env_id``, ``m``, ``method``, ``baseline``, ``method_steps``,
        ``baseline_steps``, ``verdict``, ``p_value``, then ``method_alpha``, ``baseline_alpha``,
        ``method_n``, ``baseline_n``, ``t``, ``note``.
    """
    cols = ["env_id", "m", "method", "baseline", "method_steps", "baseline_steps", "verdict", "p_value"]
    cols += ["method_alpha", "baseline_alpha", "method_n", "baseline_n", "t", "note"]
    rows = []
    trials = _scored(trials, performance)
    for env_id in dict.fromkeys(performance["env_id"]):
        perf = performance[performance["env_id"] == env_id]
        present = set(perf["hashing"])
        for method, baseline in PAIRS:
            if not {method, baseline} <= present:
                continue
            for m in sorted(perf[perf["hashing"].isin((method, baseline))]["m"].unique()):
                rows.append(_compare(trials, perf[perf["m"] == m], env_id, int(m), method, baseline, level))
    return pd.DataFrame(rows, columns=cols)


def _compare(trials, perf, env_id: str, m: int, method: str, baseline: str, level: float) -> dict:
    row: dict[str, object] = dict(env_id=env_id, m=m, method=method, baseline=baseline)
    samples, missing = {}, []
    for side, h in (("method", method), ("baseline", baseline)):
        r = perf[perf["hashing"] == h]
        alpha = float(r["alpha"].iloc[0]) if len(r) else math.nan
        row[f"{side}_alpha"] = alpha
        if math.isnan(alpha):
            missing.append(f"{h}: {r['note'].iloc[0] if len(r) else 'not in the sweep at this m'}")
            samples[side] = np.zeros(0)
        else:
            samples[side] = _selected(trials, env_id, h, m, alpha)
        row[f"{side}_steps"] = float(samples[side].mean()) if samples[side].size else math.nan
        row[f"{side}_n"] = int(samples[side].size)
    if missing:
        row.update(verdict="not tested", p_value=math.nan, t=math.nan, note="; ".join(missing))
        return row
    t, p = welch(samples["method"], samples["baseline"])
    if math.isnan(p):
        verdict, note = "indistinguishable", "not testable: fewer than 2 trials on a side"
    elif p < 1 - level:
        verdict = f"{method if row['method_steps'] < row['baseline_steps'] else baseline} better"
        note = ""
    else:
        verdict, note = "indistinguishable", ""
    row.update(verdict=verdict, p_value=p, t=t, note=note)
    return row


def plot_performance(performance: pd.DataFrame, trials: pd.DataFrame, path: Path, name: str) -> Path:
    """Figure 2: evaluation steps to goal against m (log-log), one panel per environment.

    Every trial of each method's selected alpha is a dot; the line joins the means, each with its
    bootstrap 95% interval within [0, the episode cap].  A (hashing, m) with no admissible alpha is
    a gap in its line, marked with an x at the bottom of the panel.  The random agent and the
    episode cap are horizontal lines.  The y-axis is logarithmic because the random agent (about
    4,900 steps on Mountain Car, mostly capped episodes) lies an order of magnitude above the
    learners.  The selected alphas are written under the axis, one row per method.  A table made
    with ``at_cap`` draws its diverged trials at the cap, and its title says so.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    envs = list(dict.fromkeys(performance["env_id"]))
    trials = _scored(trials, performance)
    fig, axes = plt.subplots(1, len(envs), figsize=(6.6 * len(envs), 4.8), squeeze=False)
    for ax, env_id in zip(axes[0], envs, strict=True):
        _draw_panel(ax, performance[performance["env_id"] == env_id], trials, env_id)
    style.shared_legend(fig, axes[0])
    # Two lines, so that long sweep names fit over a single panel.
    fig.suptitle(
        f"{name}\nα per (method, m): {_rule_text(performance)}; dots: trials; bars: bootstrap 95% CI",
        fontsize=9,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)
    return path


def _draw_panel(ax: Any, g: pd.DataFrame, trials: pd.DataFrame, env_id: str) -> None:
    """One environment's panel of Figure 2: each method's trials and means, its gaps, the reference levels."""
    cap = float(g["max_episode_steps"].iloc[0])
    bounds = possible_range(env_id, "eval_length_mean", cap)
    methods = style.method_order(g["hashing"].unique())
    hashed = [h for h in methods if h != "none"]
    ms = sorted(g["m"].unique())
    strip, lowest = [], []
    for hashing in methods:
        h = g[g["hashing"] == hashing].sort_values("m")
        samples = [
            _selected(trials, env_id, hashing, int(r.m), r.alpha) if math.isfinite(r.alpha) else np.zeros(0)
            for r in h.itertuples()
        ]
        lowest += [float(s.min()) for s in samples if s.size]
        if hashing == "none":
            ok = h["steps_mean"].to_numpy(dtype=float)
            if np.isfinite(ok).any():
                style.draw_reference(ax, hashing, samples[int(np.nanargmin(ok))], bounds)
            continue
        style.draw_trials(ax, hashing, hashed.index(hashing), len(hashed), h["m"].tolist(), samples, bounds)
        edges = set(h["m"][h["alpha_edge"].fillna("") != ""]) if "alpha_edge" in h else set()
        alphas_at = dict(zip(h["m"], h["alpha"], strict=True))
        strip.append((hashing, ms, [alphas_at.get(m, math.nan) for m in ms], edges))
        gaps = h["m"].to_numpy(dtype=float)[~np.isfinite(h["steps_mean"].to_numpy(dtype=float))]
        if gaps.size:
            ax.plot(  # one height per method, so that two methods' marks at one m do not hide each other
                gaps,
                np.full(gaps.size, 0.02 + 0.035 * hashed.index(hashing)),
                "x",
                color=style.colour(hashing),
                markersize=8,
                transform=ax.get_xaxis_transform(),
                clip_on=False,
                label=f"{style.method_label(hashing)}: every α diverged",
            )
    level = float(g["random_agent_steps"].iloc[0])
    _draw_levels(ax, level, cap)
    _format_axes(ax, ms, 0.6 * min(lowest + [level]), 1.6 * max(level, cap))
    ax.set_title(env_id)
    style.alpha_strip(ax, strip)


def _draw_levels(ax: Any, level: float, cap: float) -> None:
    """The random agent and the episode cap: horizontal lines, with their values as text on them."""
    ax.axhline(level, color="0.2", linestyle=":", linewidth=1.2, label="random agent")
    ax.axhline(cap, color="0.6", linestyle="-", linewidth=0.8, label="episode cap")
    # The values differ per panel (the legend is shared).  On Mountain Car the two are 2% apart, so the
    # cap's label goes above its line and the random agent's below.
    for y, text, va, c in (
        (cap, f"cap {cap:,.0f}", "bottom", "0.45"),
        (level, f"random {level:,.0f}", "top", "0.2"),
    ):
        ax.annotate(
            text,
            xy=(1.0, y),
            xycoords=("axes fraction", "data"),
            xytext=(-3, 0),
            textcoords="offset points",
            ha="right",
            va=va,
            fontsize=7,
            color=c,
        )


def _format_axes(ax: Any, ms: list, y_low: float, y_high: float) -> None:
    """Log-log axes with plain numbers: a tick at every m, steps at 1-2-5 on the y-axis."""
    from matplotlib import ticker

    ax.set_xscale("log")
    style.widen_log_x(ax, ms)
    ax.set_yscale("log")
    ax.set_ylim(y_low, y_high)
    plain = ticker.FuncFormatter(lambda v, _: f"{v:,.0f}")
    ax.xaxis.set_major_locator(ticker.FixedLocator(ms))
    ax.xaxis.set_major_formatter(plain)
    ax.xaxis.set_minor_formatter(ticker.NullFormatter())
    ax.yaxis.set_major_locator(ticker.LogLocator(subs=(1.0, 2.0, 5.0)))
    ax.yaxis.set_major_formatter(plain)
    ax.yaxis.set_minor_formatter(ticker.NullFormatter())
    ax.set_xlabel("hash table size m")
    ax.set_ylabel("steps to goal (evaluation, α = 0)")
    ax.grid(True, which="both", alpha=0.3)


def _rule_text(performance: pd.DataFrame) -> str:
    """How the table selected its alphas, for the figure's title."""
    reading = _reading(performance)
    rule = (
        "best by mean evaluation steps, a diverged trial counted at the cap (not the paper's rule)"
        if reading == "diverged_at_cap"
        else "best never-diverged nor out of range [-2 cap, cap], by mean evaluation steps"
        if reading == "out_of_range"
        else "best never-diverged by mean evaluation steps"
    )
    if "alpha_edge" in performance and (performance["alpha_edge"].fillna("") != "").any():
        rule += "; * α at an end of its grid"
    return rule


def figure2_divergence(trials: pd.DataFrame, level: float = 0.95) -> pd.DataFrame:
    """Per (env_id, hashing, m, alpha): FINISHED trials, how many diverged, the fraction and its
    Wilson ``level`` interval (``wilson_ci``)."""
    cols = ["env_id", "hashing", "m", "alpha", "trials", "diverged", "fraction", "fraction_low", "fraction_high"]
    fig2 = trials[trials["env_id"].isin(FIGURE2_ENVS)]
    rows = []
    for (env_id, hashing, m, alpha), g in fig2.groupby(["env_id", "hashing", "m", "alpha"], sort=True):
        n, k = int(len(g)), int((g["outcome"] == "diverged").sum())
        low, high = wilson_ci(k, n, level)
        rows.append((env_id, hashing, int(m), float(alpha), n, k, k / n, low, high))
    order = {h: i for i, h in enumerate(style.method_order(sorted({r[1] for r in rows})))}
    rows.sort(key=lambda r: (r[0], order[r[1]], r[2], r[3]))  # the methods in the figures' order
    return pd.DataFrame(rows, columns=cols)


def plot_divergence(divergence: pd.DataFrame, path: Path, name: str) -> Path:
    """The fraction of trials that diverged against m: a row of panels per environment, one panel per
    alpha, one line per method (its colour), with Wilson 95% bars and the trial count per point."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib import ticker

    envs = list(dict.fromkeys(divergence["env_id"]))
    alphas = sorted(divergence["alpha"].unique())
    fig, axes = plt.subplots(
        len(envs), len(alphas), figsize=(3.3 * len(alphas), 3.0 * len(envs)), squeeze=False, sharey=True
    )
    methods = style.method_order(divergence["hashing"].unique())
    for row, env_id in zip(axes, envs, strict=True):
        e = divergence[divergence["env_id"] == env_id]
        ms = sorted(e["m"].unique())
        for ax, alpha in zip(row, alphas, strict=True):
            for i, hashing in enumerate(methods):
                h = e[(e["hashing"] == hashing) & (e["alpha"] == alpha)].sort_values("m")
                if h.empty:
                    continue
                # Methods side by side at each m (a few per cent of a decade), so the bars do not overlap.
                x = h["m"].to_numpy(dtype=float) * 10 ** (0.03 * (i - (len(methods) - 1) / 2))
                y = h["fraction"].to_numpy(dtype=float)
                err = np.vstack([y - h["fraction_low"].to_numpy(), h["fraction_high"].to_numpy() - y])
                ax.errorbar(
                    x,
                    y,
                    yerr=err,
                    color=style.colour(hashing),
                    marker=style.METHOD_MARKERS.get(hashing, "o"),
                    linestyle=style.METHOD_LINESTYLES.get(hashing, "-"),
                    markersize=4,
                    linewidth=1.2,
                    capsize=2,
                    label=style.method_label(hashing),
                )
            ax.set_xscale("log")
            style.widen_log_x(ax, ms)
            ax.set_ylim(-0.03, 1.03)
            ax.xaxis.set_major_locator(ticker.FixedLocator(ms))
            ax.xaxis.set_major_formatter(ticker.FuncFormatter(lambda v, _: f"{v:,.0f}"))
            ax.xaxis.set_minor_formatter(ticker.NullFormatter())
            ax.tick_params(axis="x", labelsize=7, labelrotation=45)
            ax.set_title(f"{env_id}, α = {alpha:g}", fontsize=9)
            ax.grid(True, alpha=0.3)
            ax.set_xlabel("hash table size m", fontsize=8)
        row[0].set_ylabel("fraction of trials diverged")
        counts = e["trials"]
        n = f"{counts.min()}" if counts.min() == counts.max() else f"{counts.min()}–{counts.max()}"
        row[-1].annotate(f"{n} trials per point", xy=(1.0, 1.0), xycoords="axes fraction", xytext=(-3, -3),
                         textcoords="offset points", ha="right", va="top", fontsize=7)  # fmt: skip
    style.shared_legend(fig, axes.ravel())
    fig.suptitle(f"{name}\nfraction of trials diverged (bars: Wilson 95% CI); an α that ever diverged is "
                 "not used in Figure 2", fontsize=9)  # fmt: skip
    fig.tight_layout()
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)
    return path
