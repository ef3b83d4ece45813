"""``sweep report``: a sweep's FINISHED trial runs, read back from MLflow, as a table and a figure.

The table has one row per configuration, i.e. per distinct set of trial params other than
``seed``, ``hash_seed`` and ``version`` (so per grid cell).  For ``final_score`` (the mean training
return over the last min(500, episodes) episodes, the paper's Sec. 4.2.2 measure) and the
per-trial evaluation means ``eval_return_mean`` and ``eval_length_mean`` it gives the mean over
the cell's FINISHED runs, the half-width of the Student-t 95% confidence interval of that mean, and
the count of runs with the metric; diverged runs are counted and included.  It also counts
``diverged`` runs and ``failed`` trials (keys with no FINISHED run).

The figure follows Fig. 2 of the paper: performance against the table size m, one line per
hashing method, each point the best alpha for that (hashing, m) among the alphas none of whose
trials diverged ("the best value which did not cause the value estimates to diverge", Sec. 4.2.1).

Two analyses follow, each for the runs it applies to:

* **Figure 2** (Sec. 4.2.1), for Mountain Car and Acrobot runs: ``performance_vs_m.csv`` /
  ``.png`` (evaluation steps to goal of the best non-diverged alpha against m, 95% bands, the random
  agent's level) and ``comparison.csv`` (per m, tug-of-war against standard hashing by a two-sided
  Welch test at 95%).  See ``figure2_performance`` and ``figure2_comparison``.
* **Figure 3 and the Welch counts** (Sec. 4.2.2), for ``ALE/...`` runs: ``normalized_scores.csv``
  (inter-algorithm normalised scores), ``score_distribution.png`` / ``.csv`` and ``welch.csv``
  (games where tug-of-war is significantly better / worse / not different at 99%, per m).  See
  ``normalized_scores``, ``score_distribution`` and ``welch_counts``.
"""

from __future__ import annotations

import json
import math
import re
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from agents.config import TrialConfig
from sweep.tracking import TAG_CELL, TAG_KEY, TAG_ROLE, Tracking, TrackingError, slug, trial_params

__all__ = [
    "mean_ci",
    "load_runs",
    "summarize",
    "best_alpha",
    "plot",
    "make_report",
    "Report",
    "METRICS",
    "trial_values",
    "welch",
    "FIGURE2_ENVS",
    "VERDICTS",
    "random_agent_steps",
    "figure2_performance",
    "figure2_comparison",
    "plot_performance",
    "TIE_RTOL",
    "game_name",
    "normalized_scores",
    "atari_alpha_selection",
    "score_distribution",
    "welch_counts",
    "plot_score_distribution",
]

METRICS = ("final_score", "eval_return_mean", "eval_length_mean")
"""The per-trial metrics the table aggregates; their columns drop the ``_mean`` suffix."""

_NOT_CONFIG = ("seed", "hash_seed", "version")
_LEAD = ("env_id", "hashing", "m", "alpha")
_NUMERIC = ("m", "alpha", "lambda", "gamma", "epsilon", "episodes", "eval_episodes", "max_episode_steps")


def mean_ci(values: Sequence[float] | np.ndarray) -> tuple[float, float, int]:
    """(mean, half-width of the Student-t 95% confidence interval of the mean, count).

    Non-finite values are dropped.  The half-width is NaN below two values, the mean below one.
    """
    from scipy import stats

    x = np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=np.float64)
    n = int(x.size)
    if n == 0:
        return float("nan"), float("nan"), 0
    mean = float(x.mean())
    if n < 2:
        return mean, float("nan"), 1
    half = float(stats.t.ppf(0.975, n - 1) * x.std(ddof=1) / math.sqrt(n))
    return mean, half, n


def _column(metric: str) -> str:
    return metric[: -len("_mean")] if metric.endswith("_mean") else metric


def load_runs(uri: str, name: str) -> tuple[pd.DataFrame, str]:
    """All trial runs of sweep ``name`` (any status) as ``mlflow.search_runs`` gives them."""
    import mlflow

    tracking = Tracking(uri)
    exp = tracking.experiment_id(name, create=False)
    if exp is None:
        raise TrackingError(f"no sweep named {name!r} in {uri}")
    mlflow.set_tracking_uri(uri)
    df = mlflow.search_runs(experiment_ids=[exp], filter_string=f"tags.`{TAG_ROLE}` = 'trial'")
    return df, exp


def summarize(runs: pd.DataFrame) -> pd.DataFrame:
    """One row per configuration: counts, and mean / ci95 / n of each of ``METRICS``."""
    if runs.empty:
        return pd.DataFrame()
    params = [c for c in runs.columns if c.startswith("params.") and c[7:] not in _NOT_CONFIG]
    # A run recorded before a setting existed ran with that setting's default.
    defaults = trial_params(TrialConfig())
    runs = runs.assign(**{p: runs[p].fillna(defaults.get(p[7:], "None")) for p in params})
    fin = runs[runs["status"] == "FINISHED"]
    key_col, cell_col = f"tags.{TAG_KEY}", f"tags.{TAG_CELL}"
    # A trial is failed if its key has no FINISHED run; its configuration is its latest run's.
    latest = runs.sort_values("start_time").groupby(key_col, as_index=False).last()
    failed = latest[~latest[key_col].isin(set(fin[key_col]))]

    groups = fin.groupby(params, dropna=False, sort=False) if not fin.empty else []
    rows = []
    for values, g in groups:
        values = values if isinstance(values, tuple) else (values,)
        row = {p[7:]: v for p, v in zip(params, values, strict=True)}
        row["cell"] = g[cell_col].iloc[0] if cell_col in g else ""
        row["trials"] = int(len(g))
        outcome = g.get("tags.outcome", pd.Series(dtype=object))
        row["diverged"] = int((outcome == "diverged").sum())
        row["failed"] = 0
        for metric in METRICS:
            col = f"metrics.{metric}"
            vals = g[col].to_numpy(dtype=np.float64) if col in g else np.zeros(0)
            mean, half, n = mean_ci(vals.tolist())
            base = _column(metric)
            row[f"{base}_mean"], row[f"{base}_ci95"], row[f"{base}_n"] = mean, half, n
        rows.append(row)
    table = pd.DataFrame(rows)
    if not failed.empty and cell_col in failed:
        counts = failed.groupby(cell_col).size()
        if not table.empty:
            table["failed"] = table["cell"].map(counts).fillna(0).astype(int)
        missing = [c for c in counts.index if table.empty or c not in set(table["cell"])]
        if missing:
            extra = []
            for cell in missing:
                first = failed[failed[cell_col] == cell].iloc[0]
                row = {p[7:]: first.get(p) for p in params}
                row.update(cell=cell, trials=0, diverged=0, failed=int(counts[cell]))
                extra.append(row)
            table = pd.concat([table, pd.DataFrame(extra)], ignore_index=True)
    if table.empty:
        return table
    for c in _NUMERIC:
        if c in table:
            table[c] = pd.to_numeric(table[c], errors="coerce")
    # Lead with the grid keys and the settings that vary; constant settings stay at the end.
    config_cols = [p[7:] for p in params]
    varying = [c for c in config_cols if c not in _LEAD and table[c].nunique(dropna=False) > 1]
    constant = [c for c in config_cols if c not in _LEAD and c not in varying]
    stats_cols = ["trials", "diverged", "failed"] + [
        f"{_column(m)}_{s}" for m in METRICS for s in ("mean", "ci95", "n")
    ]
    order = [c for c in _LEAD if c in table] + varying + [c for c in stats_cols if c in table] + constant + ["cell"]
    table = table[order].sort_values([c for c in _LEAD if c in table] + varying, kind="stable")
    return table.reset_index(drop=True)


def best_alpha(table: pd.DataFrame) -> pd.DataFrame:
    """Per (env_id, hashing, m): the configuration with the best mean final score among those
    with no diverged trial (and at least one score)."""
    if table.empty:
        return table
    ok = table[(table["diverged"] == 0) & (table["final_score_n"] > 0)]
    if ok.empty:
        return ok
    idx = ok.groupby(["env_id", "hashing", "m"], sort=True)["final_score_mean"].idxmax()
    return ok.loc[idx.to_numpy()].reset_index(drop=True)


def plot(best: pd.DataFrame, out_dir: Path, name: str) -> list[Path]:
    """One figure per environment: final score against m per hashing method (best non-diverged alpha)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    for env_id, g in best.groupby("env_id", sort=True):
        fig, ax = plt.subplots(figsize=(6.4, 4.2))
        for hashing, h in g.groupby("hashing", sort=True):
            h = h.sort_values("m")
            err = np.nan_to_num(h["final_score_ci95"].to_numpy(dtype=float), nan=0.0)
            if hashing == "none":
                y = float(h["final_score_mean"].max())
                ax.axhline(y, color="0.4", linestyle="--", label="none (no hashing)")
                continue
            ax.errorbar(h["m"], h["final_score_mean"], yerr=err, marker="o", capsize=3, label=hashing)
            for m, y, a in zip(h["m"], h["final_score_mean"], h["alpha"], strict=True):
                ax.annotate(f"α={a:g}", (m, y), textcoords="offset points", xytext=(4, 4), fontsize=7)
        ax.set_xscale("log")
        ax.set_xlabel("hash table size m")
        ax.set_ylabel("final score (mean return, last ≤500 episodes)")
        ax.set_title(f"{name}: {env_id}\nbest non-diverged α per (hashing, m); bars: 95% CI")
        ax.grid(True, alpha=0.3)
        ax.legend()
        fig.tight_layout()
        path = out_dir / f"final_score_vs_m-{slug(str(env_id))}.png"
        fig.savefig(path, dpi=120)
        plt.close(fig)
        paths.append(path)
    return paths


# ------------------------------------------------------------------------ per-trial values and tests


def trial_values(runs: pd.DataFrame) -> pd.DataFrame:
    """One row per FINISHED trial run, the only runs that count (docs/sweep.md).

    Columns: ``env_id``, ``hashing``, ``m`` (int), ``alpha`` (float), ``key``, ``outcome``,
    ``max_episode_steps``, ``env_kwargs`` (a dict) and each of ``METRICS`` (NaN where the run has none).
    """
    cols = ["env_id", "hashing", "m", "alpha", "key", "outcome", "max_episode_steps", "env_kwargs", *METRICS]
    if runs.empty or "status" not in runs:
        return pd.DataFrame(columns=cols)
    fin = runs[runs["status"] == "FINISHED"]

    def col(name: str, default: object = None) -> pd.Series:
        return fin[name] if name in fin else pd.Series(default, index=fin.index, dtype=object)

    out = pd.DataFrame(
        {
            "env_id": col("params.env_id").astype(str),
            "hashing": col("params.hashing").astype(str),
            "m": pd.to_numeric(col("params.m"), errors="coerce"),
            "alpha": pd.to_numeric(col("params.alpha"), errors="coerce").astype(float),
            "key": col(f"tags.{TAG_KEY}", ""),
            "outcome": col("tags.outcome", "completed"),
            "max_episode_steps": pd.to_numeric(col("params.max_episode_steps", "5000"), errors="coerce"),
            "env_kwargs": [_json_dict(v) for v in col("params.env_kwargs", "{}")],
            **{metric: pd.to_numeric(col(f"metrics.{metric}"), errors="coerce").astype(float) for metric in METRICS},
        }
    )
    out = out.dropna(subset=["m", "alpha"])
    out["m"] = out["m"].astype(int)
    return out.reset_index(drop=True)[cols]


def _json_dict(text: object) -> dict:
    try:
        value = json.loads(str(text))
    except (TypeError, ValueError):
        return {}
    return value if isinstance(value, dict) else {}


def welch(x: Sequence[float] | np.ndarray, y: Sequence[float] | np.ndarray) -> tuple[float, float]:
    """Two-sided Welch t-test of ``x`` against ``y``: ``(t, p)``, with its edge cases made explicit.

    The test is ``scipy.stats.ttest_ind(x, y, equal_var=False)`` on the finite values.  Where it has
    no answer, the rules are:

    * fewer than 2 values on either side: ``(nan, nan)``, *not testable* (callers count it as no
      significant difference);
    * zero variance on both sides: the difference is exact, so ``(0, 1)`` when the two constants are
      equal (no difference) and ``(+-inf, 0)`` when they differ (significant at any level, in the
      direction of the difference).  With zero variance on one side only, scipy's test is defined
      and is used as it is.
    """
    from scipy import stats

    a = np.asarray([v for v in x if v is not None and math.isfinite(v)], dtype=np.float64)
    b = np.asarray([v for v in y if v is not None and math.isfinite(v)], dtype=np.float64)
    if a.size < 2 or b.size < 2:
        return float("nan"), float("nan")
    if np.ptp(a) == 0 and np.ptp(b) == 0:
        if a[0] == b[0]:
            return 0.0, 1.0
        return (math.inf if a[0] > b[0] else -math.inf), 0.0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # scipy's precision warning on near-constant data
        res = stats.ttest_ind(a, b, equal_var=False)
    return float(res.statistic), float(res.pvalue)


def _alpha_list(alphas: Sequence[float]) -> str:
    return "[" + ", ".join(f"{a:g}" for a in sorted(alphas)) + "]"


# ------------------------------------------------------------------------------ Figure 2 (4.2.1)

FIGURE2_ENVS = ("MountainCar-v0", "Acrobot-v1")
"""The environments of the paper's Figure 2, in its panel order (left, right)."""

VERDICTS = ("tug_of_war better", "standard better", "indistinguishable", "not tested")
"""``comparison.csv`` verdicts; ``not tested`` only when a method has no admissible alpha at that m."""


def random_agent_steps(env_id: str, max_episode_steps: int = 5000, env_kwargs: dict | None = None) -> float:
    """Mean steps to goal of the uniformly random policy: Figure 2's reference level.

    The mean of ``agents.baselines.random_agent_lengths(env_id, episodes=500, max_episode_steps, seed=0)``
    (capped episodes count at the cap), with Acrobot's ``book_or_nips`` taken from the runs' ``env_kwargs``.
    """
    from agents.baselines import random_agent_lengths

    kwargs = {}
    if env_kwargs and "book_or_nips" in env_kwargs:
        kwargs["book_or_nips"] = str(env_kwargs["book_or_nips"])
    lengths = random_agent_lengths(env_id, episodes=500, max_episode_steps=int(max_episode_steps), seed=0, **kwargs)
    return float(np.mean(lengths))


def figure2_performance(trials: pd.DataFrame, random_steps: dict[str, float] | None = None) -> pd.DataFrame:
    """Figure 2's points: per (env_id, hashing, m), the paper's alpha and its steps to goal (Sec. 4.2.1).

    The paper's rule: "for each domain and each hashing method we performed a parameter sweep over
    the learning rate alpha and selected the best value which did not cause the value estimates to
    diverge".  Here an alpha is admissible for (env_id, hashing, m) when none of its FINISHED trials
    has ``outcome=diverged``, and the best admissible alpha is the one with the lowest mean
    ``eval_length_mean`` (evaluation steps to goal, alpha = 0), ties going to the smaller alpha.
    When no alpha is admissible, the row has no point (``alpha``, ``steps_mean`` NaN) and ``note``
    says why.

    :param trials: ``trial_values`` of the runs (other environments are ignored).
    :param random_steps: ``env_id -> random_agent_steps``; computed when not given.
    :returns: columns ``env_id``, ``hashing``, ``m``, ``alpha``, ``steps_mean`` (mean over the
        trials of ``eval_length_mean``), ``ci95`` (Student-t half-width, as ``mean_ci``), ``n``,
        ``alphas`` (those run), ``diverged_alphas`` (those disqualified), ``random_agent_steps``, ``note``.
    """
    cols = ["env_id", "hashing", "m", "alpha", "steps_mean", "ci95", "n", "alphas", "diverged_alphas"]
    cols += ["random_agent_steps", "note"]
    t = trials[trials["env_id"].isin(FIGURE2_ENVS)]
    if t.empty:
        return pd.DataFrame(columns=cols)
    random_steps = dict(random_steps or {})
    rows = []
    for (env_id, hashing, m), g in t.groupby(["env_id", "hashing", "m"], sort=True):
        if env_id not in random_steps:
            random_steps[env_id] = random_agent_steps(
                env_id, int(g["max_episode_steps"].iloc[0]), g["env_kwargs"].iloc[0]
            )
        candidates, diverged = [], []
        for alpha, a in g.groupby("alpha", sort=True):
            if (a["outcome"] == "diverged").any():
                diverged.append(alpha)
                continue
            mean, half, n = mean_ci(a["eval_length_mean"].tolist())
            if n:
                candidates.append((mean, alpha, half, n))
        alphas = sorted(g["alpha"].unique())
        row = dict(env_id=env_id, hashing=hashing, m=int(m), alphas=_alpha_list(alphas))
        row.update(diverged_alphas=_alpha_list(diverged), random_agent_steps=random_steps[env_id])
        if candidates:
            mean, alpha, half, n = min(candidates)
            row.update(alpha=alpha, steps_mean=mean, ci95=half, n=n, note="")
        else:
            why = (
                "every alpha diverged in some trial"
                if len(diverged) == len(alphas)
                else "no evaluation (eval_length_mean) for any alpha that never diverged"
            )
            row.update(alpha=math.nan, steps_mean=math.nan, ci95=math.nan, n=0, note=why)
        rows.append(row)
    order = {e: i for i, e in enumerate(FIGURE2_ENVS)}
    out = pd.DataFrame(rows, columns=cols)
    out = out.sort_values(["env_id", "hashing", "m"], key=lambda c: c.map(order) if c.name == "env_id" else c)
    return out.reset_index(drop=True)


def figure2_comparison(trials: pd.DataFrame, performance: pd.DataFrame, level: float = 0.95) -> pd.DataFrame:
    """Per (env_id, m): tug-of-war against standard hashing at the alphas Figure 2 selected.

    A two-sided Welch t-test (``welch``) on the per-trial ``eval_length_mean`` of the two selected
    alphas; significant when p < 1 - ``level``.  Fewer steps is better.  ``verdict`` is
    ``tug_of_war better``, ``standard better`` or ``indistinguishable`` (also when the test is not
    possible for lack of 2 trials on a side, which ``note`` then says), and ``not tested`` when one
    method has no admissible alpha at that m (every alpha diverged somewhere): there is then nothing
    to compare, and ``note`` says which.

    :returns: columns ``env_id``, ``m``, ``standard_steps``, ``tug_of_war_steps``, ``verdict``,
        ``p_value``, then ``standard_alpha``, ``tug_of_war_alpha``, ``standard_n``, ``tug_of_war_n``,
        ``t``, ``note``.
    """
    cols = ["env_id", "m", "standard_steps", "tug_of_war_steps", "verdict", "p_value"]
    cols += ["standard_alpha", "tug_of_war_alpha", "standard_n", "tug_of_war_n", "t", "note"]
    perf = performance[performance["hashing"].isin(("standard", "tug_of_war"))]
    rows = []
    for (env_id, m), g in perf.groupby(["env_id", "m"], sort=False):
        sides = {h: g[g["hashing"] == h] for h in ("standard", "tug_of_war")}
        row: dict[str, object] = dict(env_id=env_id, m=int(m))
        samples, missing = {}, []
        for h, r in sides.items():
            alpha = float(r["alpha"].iloc[0]) if len(r) else math.nan
            row[f"{h}_alpha"] = alpha
            if math.isnan(alpha):
                missing.append(f"{h}: {r['note'].iloc[0] if len(r) else 'not in the sweep'}")
                samples[h] = np.zeros(0)
            else:
                sel = trials[
                    (trials["env_id"] == env_id)
                    & (trials["hashing"] == h)
                    & (trials["m"] == m)
                    & (trials["alpha"] == alpha)
                ]
                samples[h] = sel["eval_length_mean"].dropna().to_numpy(dtype=np.float64)
            row[f"{h}_steps"] = float(samples[h].mean()) if samples[h].size else math.nan
            row[f"{h}_n"] = int(samples[h].size)
        if missing:
            row.update(verdict="not tested", p_value=math.nan, t=math.nan, note="; ".join(missing))
        else:
            t, p = welch(samples["tug_of_war"], samples["standard"])
            if math.isnan(p):
                verdict, note = "indistinguishable", "not testable: fewer than 2 trials on a side"
            elif p < 1 - level:
                verdict = "tug_of_war better" if row["tug_of_war_steps"] < row["standard_steps"] else "standard better"
                note = ""
            else:
                verdict, note = "indistinguishable", ""
            row.update(verdict=verdict, p_value=p, t=t, note=note)
        rows.append(row)
    return pd.DataFrame(rows, columns=cols)


def plot_performance(performance: pd.DataFrame, path: Path, name: str) -> Path:
    """Figure 2: evaluation steps to goal against m (log-log), one panel per environment.

    Each method is a line through its selected alphas' mean steps with a shaded 95% confidence band;
    a (hashing, m) with no admissible alpha is a gap in its line, marked with an x at the bottom of
    the panel.  The random agent is a dotted horizontal line.  The y-axis is logarithmic because the
    random agent (about 4,900 steps on Mountain Car, mostly capped episodes) lies an order of
    magnitude above the learners.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib import ticker

    envs = list(dict.fromkeys(performance["env_id"]))
    fig, axes = plt.subplots(1, len(envs), figsize=(6.0 * len(envs), 4.4), squeeze=False)
    style = {"standard": ("tab:blue", "--", "s"), "tug_of_war": ("tab:red", "-", "o")}
    for ax, env_id in zip(axes[0], envs, strict=True):
        g = performance[performance["env_id"] == env_id]
        for hashing, h in g.groupby("hashing", sort=True):
            h = h.sort_values("m")
            y = h["steps_mean"].to_numpy(dtype=float)
            if hashing == "none":
                if np.isfinite(y).any():
                    ax.axhline(np.nanmin(y), color="0.4", linestyle="-.", label="none (no hashing)")
                continue
            colour, ls, marker = style.get(hashing, ("tab:green", ":", "^"))
            x = h["m"].to_numpy(dtype=float)
            half = np.nan_to_num(h["ci95"].to_numpy(dtype=float), nan=0.0)
            ax.plot(x, y, color=colour, linestyle=ls, marker=marker, label=hashing)
            # A t-interval wider than its mean has no lower edge on a log axis: the band runs off the
            # bottom of the panel (set below), which reads as "unbounded", not as "1 step".
            ax.fill_between(x, np.maximum(y - half, 1e-3), y + half, color=colour, alpha=0.2, linewidth=0)
            gaps = x[~np.isfinite(y)]
            if gaps.size:
                ax.plot(
                    gaps,
                    np.full(gaps.size, 0.02),
                    "x",
                    color=colour,
                    transform=ax.get_xaxis_transform(),
                    clip_on=False,
                    label=f"{hashing}: every α diverged",
                )
        level = float(g["random_agent_steps"].iloc[0])
        ax.axhline(level, color="0.2", linestyle=":", label=f"random agent ({level:,.0f})")
        ax.set_xscale("log")
        ax.set_yscale("log")
        lowest = np.nanmin(g["steps_mean"].to_numpy(dtype=float)) if g["steps_mean"].notna().any() else level
        ax.set_ylim(0.5 * min(lowest, level), 1.5 * max(level, np.nanmax(g["steps_mean"].to_numpy(dtype=float))))
        plain = ticker.FuncFormatter(lambda v, _: f"{v:,.0f}")
        ax.xaxis.set_major_locator(ticker.FixedLocator(sorted(g["m"].unique())))
        ax.xaxis.set_major_formatter(plain)
        ax.xaxis.set_minor_formatter(ticker.NullFormatter())
        ax.yaxis.set_major_locator(ticker.LogLocator(subs=(1.0, 2.0, 5.0)))
        ax.yaxis.set_major_formatter(plain)
        ax.yaxis.set_minor_formatter(ticker.NullFormatter())
        ax.set_xlabel("hash table size m")
        ax.set_ylabel("steps to goal (evaluation, mean over trials)")
        ax.set_title(env_id)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    # Two lines, so that long sweep names fit over a single panel.
    fig.suptitle(f"{name}\nbest never-diverged α per (hashing, m), 95% CI bands", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


# -------------------------------------------------------------------- Atari: Figure 3 (Sec. 4.2.2)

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
    t = trials[trials["env_id"].str.startswith("ALE/")]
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


def atari_alpha_selection(scores: pd.DataFrame) -> pd.DataFrame:
    """The paper's game-independent alpha per (hashing, m), from an alpha sweep (Sec. 4.2.2).

    "We chose the step-size alpha using a parameter sweep over the training games: we selected the
    best-performing alpha which never resulted in divergence in the value function."  Here: among
    the alphas of a (hashing, m) with no diverged trial on any game, the one with the highest mean
    over the games of ``z`` (``normalized_scores`` over all the sweep's configurations), ties going
    to the smaller alpha.  A (hashing, m) whose every alpha diverged somewhere has no selection.

    :returns: one row per (hashing, m, alpha): ``games`` (with a score), ``diverged_games``,
        ``mean_z`` and ``selected`` (bool).
    """
    cols = ["hashing", "m", "alpha", "games", "diverged_games", "mean_z", "selected"]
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
    for _, idx in out.groupby(["hashing", "m"]).groups.items():
        ok = out.loc[idx]
        ok = ok[(ok["diverged_games"] == 0) & (ok["games"] > 0)]
        if not ok.empty:
            best = ok.sort_values(["mean_z", "alpha"], ascending=[False, True]).index[0]
            out.loc[best, "selected"] = True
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
    """Per m, the games where tug-of-war is significantly better / worse / not different (Sec. 4.2.2).

    For each m and each game, a two-tailed Welch t-test (``welch``, i.e. ``scipy.stats.ttest_ind``
    with ``equal_var=False``) of tug-of-war's per-trial ``final_score`` against standard hashing's,
    at ``level`` (99% as in the paper: significant when p < 0.01); "better" means a higher mean score.
    Every game of the analysis is counted once per m, so the three counts add up to the number of games:

    * a game with fewer than 2 scored trials on either side (or a side missing) is *not testable*
      and counts as ``no_difference``;
    * zero variance on both sides: equal constants count as ``no_difference``, different constants
      as ``better`` or ``worse`` (the difference is exact); zero variance on one side only is an
      ordinary Welch test.

    The trials must have one alpha per (game, hashing, m), as the paper's ``cases`` give (a
    ``ValueError`` otherwise: select the alphas first, ``atari_alpha_selection``).

    :returns: ``(counts, per_game)``: counts with columns ``m``, ``better``, ``worse``,
        ``no_difference``; per game ``m``, ``game``, ``standard_mean``, ``tug_of_war_mean``,
        ``standard_n``, ``tug_of_war_n``, ``t``, ``p_value``, ``testable``, ``verdict`` (one of the
        three count names), ``standard_alpha``, ``tug_of_war_alpha``.
    """
    t = trials[trials["env_id"].str.startswith("ALE/") & trials["hashing"].isin(("standard", "tug_of_war"))]
    several = t.groupby(["env_id", "hashing", "m"])["alpha"].nunique()
    if (several > 1).any():
        env_id, hashing, m = several[several > 1].index[0]
        raise ValueError(f"{env_id}, {hashing}, m={m} has several alphas; Welch tests compare one per (hashing, m)")
    games = sorted({game_name(e) for e in trials.loc[trials["env_id"].str.startswith("ALE/"), "env_id"]})
    t = t.assign(game=t["env_id"].map(game_name))
    rows = []
    for m in sorted(t["m"].unique()):
        for game in games:
            side = {
                h: t[(t["m"] == m) & (t["game"] == game) & (t["hashing"] == h)]["final_score"].dropna().to_numpy()
                for h in ("standard", "tug_of_war")
            }
            alphas = {
                h: t[(t["m"] == m) & (t["game"] == game) & (t["hashing"] == h)]["alpha"].max()
                for h in ("standard", "tug_of_war")
            }
            stat, p = welch(side["tug_of_war"], side["standard"])
            if math.isnan(p) or p >= 1 - level:
                verdict = "no_difference"
            else:
                verdict = "better" if side["tug_of_war"].mean() > side["standard"].mean() else "worse"
            rows.append(
                dict(
                    m=int(m),
                    game=game,
                    standard_mean=float(side["standard"].mean()) if side["standard"].size else math.nan,
                    tug_of_war_mean=float(side["tug_of_war"].mean()) if side["tug_of_war"].size else math.nan,
                    standard_n=int(side["standard"].size),
                    tug_of_war_n=int(side["tug_of_war"].size),
                    t=stat,
                    p_value=p,
                    testable=not math.isnan(p),
                    verdict=verdict,
                    standard_alpha=alphas["standard"],
                    tug_of_war_alpha=alphas["tug_of_war"],
                )
            )
    per_game = pd.DataFrame(
        rows,
        columns=[
            "m",
            "game",
            "standard_mean",
            "tug_of_war_mean",
            "standard_n",
            "tug_of_war_n",
            "t",
            "p_value",
            "testable",
            "verdict",
            "standard_alpha",
            "tug_of_war_alpha",
        ],
    )
    counts = []
    for m, g in per_game.groupby("m", sort=True):
        c = g["verdict"].value_counts()
        counts.append(dict(m=int(m), **{k: int(c.get(k, 0)) for k in ("better", "worse", "no_difference")}))
    return pd.DataFrame(counts, columns=["m", "better", "worse", "no_difference"]), per_game


def plot_score_distribution(distribution: pd.DataFrame, games: int, path: Path, name: str) -> Path:
    """Figure 3: one line per configuration, fraction of games with normalised score >= x.

    Standard hashing is dashed, tug-of-war solid, one colour per m (other methods dotted).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ms = sorted(distribution["m"].unique())
    colours = plt.get_cmap("viridis")(np.linspace(0.0, 0.85, max(len(ms), 1)))
    colour = {m: colours[i] for i, m in enumerate(ms)}
    dash = {"standard": "--", "tug_of_war": "-"}
    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    several = distribution.groupby(["hashing", "m"])["alpha"].nunique().max() > 1
    order = sorted(
        distribution.groupby(["hashing", "m", "alpha"]).groups, key=lambda k: (k[0] != "standard", k[1], k[2])
    )
    for hashing, m, alpha in order:
        g = distribution[
            (distribution["hashing"] == hashing) & (distribution["m"] == m) & (distribution["alpha"] == alpha)
        ]
        label = f"{hashing}, m={m:,}" + (f", α={alpha:g}" if several else "")
        ax.plot(
            g["x"],
            g["fraction"],
            linestyle=dash.get(hashing, ":"),
            color=colour[m],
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


# ---------------------------------------------------------------------------------- the report


@dataclass
class Report:
    """What ``make_report`` wrote: the tables (empty where an analysis does not apply) and the files."""

    name: str
    table: pd.DataFrame
    best: pd.DataFrame
    files: list[Path]
    parent_run_id: str | None
    performance: pd.DataFrame = field(default_factory=pd.DataFrame)
    comparison: pd.DataFrame = field(default_factory=pd.DataFrame)
    scores: pd.DataFrame = field(default_factory=pd.DataFrame)
    alpha_selection: pd.DataFrame = field(default_factory=pd.DataFrame)
    welch: pd.DataFrame = field(default_factory=pd.DataFrame)
    welch_games: pd.DataFrame = field(default_factory=pd.DataFrame)
    notes: list[str] = field(default_factory=list)


def _pooled_settings(runs: pd.DataFrame, env_mask: pd.Series) -> list[str]:
    """Settings besides the grid keys that vary within one environment among the FINISHED runs an
    analysis pools (the analyses separate environments, and vary only hashing, m and alpha)."""
    fin = runs[(runs["status"] == "FINISHED") & env_mask]
    skip = {f"params.{c}" for c in (*_NOT_CONFIG, *_LEAD)}
    cols = [c for c in fin.columns if c.startswith("params.") and c not in skip]
    if fin.empty or not cols:
        return []
    varying = fin.groupby("params.env_id")[cols].nunique().max() > 1
    return [c[7:] for c in varying[varying].index]


def make_report(name: str, uri: str, out_dir: str | Path) -> Report:
    """Write the report of sweep ``name`` to ``out_dir`` and log every file on its parent run (``report/``).

    Always: ``summary.csv``, ``best_alpha.csv`` and ``final_score_vs_m-ENV.png``.  For Mountain Car
    and Acrobot runs (Sec. 4.2.1, Figure 2): ``performance_vs_m.csv``, ``performance_vs_m.png`` and
    ``comparison.csv``.  For ``ALE/...`` runs (Sec. 4.2.2, Figure 3): ``normalized_scores.csv``,
    ``score_distribution.csv``, ``score_distribution.png``, ``welch.csv`` and ``welch_games.csv``,
    plus ``alpha_selection.csv`` when a (hashing, m) was run at several alphas; the cross-game
    analysis then uses the selected alpha of each (hashing, m).
    """
    runs, exp = load_runs(uri, name)
    table = summarize(runs)
    if table.empty:
        raise TrackingError(f"sweep {name!r} has no trial runs in {uri}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    summary_path = out / "summary.csv"
    table.to_csv(summary_path, index=False)
    best = best_alpha(table)
    best_path = out / "best_alpha.csv"
    best.to_csv(best_path, index=False)
    files = [summary_path, best_path] + (plot(best, out, name) if not best.empty else [])
    rep = Report(name, table, best, files, None)

    trials = trial_values(runs)
    env_ids = runs.get("params.env_id", pd.Series(dtype=object)).astype(str)
    if trials["env_id"].isin(FIGURE2_ENVS).any():
        pooled = _pooled_settings(runs, env_ids.isin(FIGURE2_ENVS))
        if pooled:
            rep.notes.append(f"Figure 2 pools runs whose {', '.join(pooled)} differ")
        rep.performance = figure2_performance(trials)
        rep.comparison = figure2_comparison(trials, rep.performance)
        for f, df in (("performance_vs_m.csv", rep.performance), ("comparison.csv", rep.comparison)):
            df.to_csv(out / f, index=False)
            files.append(out / f)
        files.append(plot_performance(rep.performance, out / "performance_vs_m.png", name))
        for r in rep.performance[rep.performance["note"] != ""].itertuples():
            rep.notes.append(f"Figure 2, {r.env_id}, {r.hashing}, m={r.m}: no point, {r.note} (alphas {r.alphas})")

    atari = trials[trials["env_id"].str.startswith("ALE/")]
    if not atari.empty:
        pooled = _pooled_settings(runs, env_ids.str.startswith("ALE/"))
        if pooled:
            rep.notes.append(f"the Atari analysis pools runs whose {', '.join(pooled)} differ")
        scores = normalized_scores(atari)
        if scores.groupby(["game", "hashing", "m"])["alpha"].nunique().max() > 1:
            rep.alpha_selection = atari_alpha_selection(scores)
            rep.alpha_selection.to_csv(out / "alpha_selection.csv", index=False)
            files.append(out / "alpha_selection.csv")
            chosen = rep.alpha_selection[rep.alpha_selection["selected"]][["hashing", "m", "alpha"]]
            for h, m in set(map(tuple, rep.alpha_selection[["hashing", "m"]].to_numpy())) - set(
                map(tuple, chosen[["hashing", "m"]].to_numpy())
            ):
                rep.notes.append(f"Atari, {h}, m={m}: every alpha diverged on some game; left out")
            atari = atari.merge(chosen, on=["hashing", "m", "alpha"])
            scores = normalized_scores(atari)
        rep.scores = scores
        rep.welch, rep.welch_games = welch_counts(atari)
        distribution = score_distribution(scores)
        for f, df in (
            ("normalized_scores.csv", scores),
            ("score_distribution.csv", distribution),
            ("welch.csv", rep.welch),
            ("welch_games.csv", rep.welch_games),
        ):
            df.to_csv(out / f, index=False)
            files.append(out / f)
        fine = score_distribution(scores, np.linspace(0.0, 1.0, 1001))  # the figure's steps within 0.001 of z
        files.append(plot_score_distribution(fine, scores["game"].nunique(), out / "score_distribution.png", name))

    tracking = Tracking(uri)
    rep.parent_run_id = tracking.find_parent(exp)
    if rep.parent_run_id is not None:
        for f in files:
            tracking._call("log_artifact", rep.parent_run_id, str(f), "report")
    return rep
