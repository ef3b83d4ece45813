"""What Figure 2 hides: performance against alpha at each m, and what the value estimates did.

The paper reports each method at its best never-diverged alpha and never shows the sweep behind it.
``alpha_sensitivity`` / ``plot_alpha_sensitivity`` show it: per (env, method, m, alpha), the mean
evaluation steps over the trials that did not diverge, how many diverged, and how many left the
possible range of values (``classic.out_of_range``).  An alpha with a diverged trial is drawn hollow:
the paper's rule may not select it.

``value_estimates`` / ``plot_value_estimates`` measure, per trial, where the start state's value
ended (``q_start``) against how the policy did: a stalled agent (its evaluation episodes all at the
cap) whose values stay near zero has learned nothing about the cost of its own policy, one whose
values drift far below -cap has learned something no policy can earn.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from sweep.report import style
from sweep.report.classic import FIGURE2_ENVS, out_of_range
from sweep.report.summary import possible_range
from sweep.stats import bootstrap_ci

__all__ = [
    "NEAR_ZERO",
    "alpha_sensitivity",
    "plot_alpha_sensitivity",
    "value_estimates",
    "plot_value_estimates",
]

NEAR_ZERO = 100.0
"""A stalled trial's start value within +-this is "near zero": a policy at a 5,000-step cap costs 50x more.
At or above +this it is counted apart (``stalled_positive``): every true value is at most 0."""


def alpha_sensitivity(trials: pd.DataFrame) -> pd.DataFrame:
    """Per (env_id, hashing, m, alpha): ``trials``, ``diverged``, ``out_of_range`` (among the others),
    ``steps_mean`` with its bootstrap 95% ``ci_low``/``ci_high`` over the trials that did not diverge,
    and ``reached_goal`` (of those, how many evaluate below the cap)."""
    cols = ["env_id", "hashing", "m", "alpha", "trials", "diverged", "out_of_range", "steps_mean", "ci_low"]
    cols += ["ci_high", "reached_goal", "max_episode_steps"]
    t = trials[trials["env_id"].isin(FIGURE2_ENVS)]
    if t.empty:
        return pd.DataFrame(columns=cols)
    t = t.assign(_range=out_of_range(t))
    rows = []
    for (env_id, hashing, m, alpha), g in t.groupby(["env_id", "hashing", "m", "alpha"], sort=True):
        cap = float(g["max_episode_steps"].iloc[0])
        kept = g[g["outcome"] != "diverged"]
        steps = kept["eval_length_mean"].dropna().to_numpy(dtype=np.float64)
        mean, low, high = math.nan, math.nan, math.nan
        if steps.size:
            mean, low, high, _ = bootstrap_ci(steps, bounds=possible_range(env_id, "eval_length_mean", cap))
        rows.append(
            dict(
                env_id=env_id,
                hashing=hashing,
                m=int(m),
                alpha=float(alpha),
                trials=int(len(g)),
                diverged=int((g["outcome"] == "diverged").sum()),
                out_of_range=int(kept["_range"].sum()),
                steps_mean=mean,
                ci_low=low,
                ci_high=high,
                reached_goal=int((steps < cap).sum()),
                max_episode_steps=cap,
            )
        )
    return pd.DataFrame(rows, columns=cols)


def plot_alpha_sensitivity(sensitivity: pd.DataFrame, performance: pd.DataFrame, path: Path, name: str) -> Path:
    """Evaluation steps against alpha (log-log): a row of panels per environment, one panel per m, one line
    per method.  Filled markers: no trial diverged at that alpha; hollow: some did (the count is written
    beside it).  The alpha that Figure 2 selected is ringed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib import ticker

    envs = [e for e in FIGURE2_ENVS if e in set(sensitivity["env_id"])]
    per_env = {e: sorted(sensitivity[sensitivity["env_id"] == e]["m"].unique()) for e in envs}
    n_cols = min(4, max(len(ms) for ms in per_env.values()))
    rows_of = {e: -(-len(ms) // n_cols) for e, ms in per_env.items()}  # ceil: 8 m make 2 rows of 4
    n_rows = sum(rows_of.values())
    fig, axes = plt.subplots(n_rows, n_cols, figsize=(3.3 * n_cols, 2.8 * n_rows), squeeze=False)
    methods = style.method_order(sensitivity["hashing"].unique())
    first = 0
    for env_id in envs:
        e = sensitivity[sensitivity["env_id"] == env_id]
        cap = float(e["max_episode_steps"].iloc[0])
        ms = per_env[env_id]
        panels = axes[first : first + rows_of[env_id]].ravel()
        first += rows_of[env_id]
        for ax in panels[len(ms) :]:
            ax.set_visible(False)
        finite = e["steps_mean"].to_numpy(dtype=float)
        finite = finite[np.isfinite(finite)]
        low = 0.8 * float(finite.min()) if finite.size else 1.0
        for ax, m in zip(panels, ms, strict=False):
            for hashing in methods:
                h = e[(e["hashing"] == hashing) & (e["m"] == m)].sort_values("alpha")
                if h.empty:
                    continue
                c = style.colour(hashing)
                x, y = h["alpha"].to_numpy(dtype=float), h["steps_mean"].to_numpy(dtype=float)
                ax.plot(x, y, color=c, linestyle=style.METHOD_LINESTYLES.get(hashing, "-"), linewidth=1.0,
                        label=style.method_label(hashing))  # fmt: skip
                clean = h["diverged"].to_numpy() == 0
                marker = style.METHOD_MARKERS.get(hashing, "o")
                ax.plot(x[clean], y[clean], marker, color=c, markersize=4, linestyle="none")
                ax.plot(x[~clean], y[~clean], marker, color=c, markersize=4, linestyle="none", fillstyle="none")
                for xi, yi, k in zip(x[~clean], y[~clean], h["diverged"].to_numpy()[~clean], strict=True):
                    if math.isfinite(yi):
                        ax.annotate(f"{k}", (xi, yi), xytext=(2, 2), textcoords="offset points", fontsize=6, color=c)
                sel = performance[
                    (performance["env_id"] == env_id) & (performance["hashing"] == hashing) & (performance["m"] == m)
                ]
                if len(sel) and math.isfinite(sel["alpha"].iloc[0]):
                    at = h[h["alpha"] == sel["alpha"].iloc[0]]
                    ax.plot(at["alpha"], at["steps_mean"], "o", markersize=9, fillstyle="none", color=c, alpha=0.6)
            ax.axhline(cap, color="0.6", linewidth=0.8)
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.set_ylim(low, 1.3 * cap)  # one scale per environment, so that panels compare at a glance
            ax.xaxis.set_major_formatter(ticker.FuncFormatter(lambda v, _: f"{v:g}"))
            ax.yaxis.set_major_formatter(ticker.FuncFormatter(lambda v, _: f"{v:,.0f}"))
            ax.tick_params(labelsize=7)
            ax.set_title(f"{env_id}, m = {m:,}", fontsize=8)
            ax.set_xlabel("α", fontsize=8)
            ax.grid(True, which="both", alpha=0.3)
        for ax in panels[::n_cols]:
            ax.set_ylabel("evaluation steps\n(non-diverged trials)", fontsize=8)
    style.shared_legend(fig, axes.ravel())
    counts = sensitivity["trials"]
    n = f"{counts.min()}" if counts.min() == counts.max() else f"{counts.min()}–{counts.max()}"
    fig.suptitle(
        f"{name}\nsteps to goal against α, {n} trials per point; hollow: some trials diverged (count beside), "
        "which the paper's rule excludes; ringed: Figure 2's α; grey line: the cap",
        fontsize=9,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def value_estimates(trials: pd.DataFrame) -> pd.DataFrame:
    """Per (env_id, hashing, m): the completed trials with a recorded ``q_start``, how many of them stalled
    (every evaluation episode at the cap), and among the stalled ones how many end with the start value near
    zero (within +-``NEAR_ZERO``), at or above +``NEAR_ZERO``, or below -cap, with the median start value of
    stalled and of other trials, and how many completed trials went out of range (``classic.out_of_range``)."""
    cols = ["env_id", "hashing", "m", "completed", "stalled", "stalled_near_zero", "stalled_positive"]
    cols += ["stalled_below_cap"]
    cols += ["q_start_median_stalled", "q_start_median_other", "out_of_range"]
    if "q_start" not in trials:
        return pd.DataFrame(columns=cols)
    t = trials[trials["env_id"].isin(FIGURE2_ENVS) & (trials["outcome"] == "completed")]
    t = t[t["q_start"].notna()]
    rows = []
    for (env_id, hashing, m), g in t.groupby(["env_id", "hashing", "m"], sort=True):
        cap = g["max_episode_steps"].astype(float)
        stalled = g["eval_length_mean"].astype(float) >= cap
        q = g["q_start"].astype(float)
        rows.append(
            dict(
                env_id=env_id,
                hashing=hashing,
                m=int(m),
                completed=int(len(g)),
                stalled=int(stalled.sum()),
                stalled_near_zero=int((stalled & (q.abs() < NEAR_ZERO)).sum()),
                stalled_positive=int((stalled & (q >= NEAR_ZERO)).sum()),
                stalled_below_cap=int((stalled & (q < -cap)).sum()),
                q_start_median_stalled=float(q[stalled].median()) if stalled.any() else math.nan,
                q_start_median_other=float(q[~stalled].median()) if (~stalled).any() else math.nan,
                out_of_range=int(out_of_range(g).sum()),
            )
        )
    return pd.DataFrame(rows, columns=cols)


def plot_value_estimates(trials: pd.DataFrame, path: Path, name: str) -> Path:
    """Every completed trial: its start value after training (symlog) against its evaluation steps (log), a
    panel per environment, a colour per method; the possible range [-cap, 0] shaded."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = trials[trials["env_id"].isin(FIGURE2_ENVS) & (trials["outcome"] == "completed")]
    t = t[t["q_start"].notna()]
    envs = [e for e in FIGURE2_ENVS if e in set(t["env_id"])]
    fig, axes = plt.subplots(1, len(envs), figsize=(6.0 * len(envs), 4.4), squeeze=False)
    for ax, env_id in zip(axes[0], envs, strict=True):
        e = t[t["env_id"] == env_id]
        cap = float(e["max_episode_steps"].iloc[0])
        for hashing in style.method_order(e["hashing"].unique()):
            h = e[e["hashing"] == hashing]
            ax.plot(h["eval_length_mean"], h["q_start"], style.METHOD_MARKERS.get(hashing, "o"), markersize=2.5,
                    alpha=0.35, color=style.colour(hashing), label=style.method_label(hashing))  # fmt: skip
        ax.axhspan(-cap, 0.0, color="0.85", zorder=0, label="possible values [−cap, 0]")
        near = f"near zero: start value within ±{NEAR_ZERO:g}"
        for bound, label in ((-NEAR_ZERO, near), (NEAR_ZERO, None)):
            ax.axhline(bound, color="0.4", linestyle=":", linewidth=0.8, label=label)
        # A value consistent with the policy the trial follows: Q(start) = -(its steps to goal), the diagonal.
        xs = np.geomspace(max(1.0, float(e["eval_length_mean"].min())), cap, 50)
        ax.plot(xs, -xs, color="0.3", linewidth=0.8, label="Q(start) = −steps (the policy's own value)")
        ax.set_xscale("log")
        ax.set_yscale("symlog", linthresh=10.0)
        ax.set_xlabel("evaluation steps to goal (α = 0)")
        ax.set_ylabel("max_a Q(start, a) after training")
        ax.set_title(f"{env_id}: {len(e)} completed trials, every α and m", fontsize=9)
        ax.grid(True, which="both", alpha=0.3)
    style.shared_legend(fig, axes[0])
    fig.suptitle(f"{name}\nwhere the start value ends, against how the policy does (right edge: the cap)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path
