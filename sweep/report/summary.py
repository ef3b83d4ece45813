"""The shared part of the report: the runs read back from MLflow, the per-configuration table, the
per-trial values every analysis starts from, and the final-score figure drawn for every sweep.

The table has one row per configuration, i.e. per distinct set of trial params other than
``seed``, ``hash_seed`` and ``version`` (so per grid cell).  For ``final_score`` (the mean training
return over the last min(500, episodes) episodes, the paper's Sec. 4.2.2 measure) and the
per-trial evaluation means ``eval_return_mean`` and ``eval_length_mean`` it gives the mean over
the cell's FINISHED runs, the half-width of the Student-t 95% confidence interval of that mean, and
the count of runs with the metric; diverged runs are counted and included.  It also counts
``diverged`` runs and ``failed`` trials (keys with no FINISHED run).
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from sweep.report import style
from sweep.stats import bootstrap_ci, mean_ci
from sweep.tracking import (
    LEGACY_PARAMS,
    TAG_CELL,
    TAG_KEY,
    TAG_ROLE,
    TAG_TRIAL,
    Tracking,
    TrackingError,
    slug,
    trial_params,
)
from trials.config import TrialConfig

__all__ = [
    "METRICS",
    "PAIRS",
    "FINAL_SCORE_RULE",
    "load_runs",
    "summarize",
    "best_alpha",
    "trial_values",
    "possible_range",
    "plot_final_score",
]

METRICS = ("final_score", "eval_return_mean", "eval_length_mean")
"""The per-trial metrics the table aggregates; their columns drop the ``_mean`` suffix."""

VALUE_METRICS = ("q_min", "q_max", "q_abs_max", "q_start")
"""What the value estimates did in each trial (``trials.trial.value_statistics``): in ``trial_values``
and trials.csv, NaN for runs recorded before they were logged."""

FINAL_SCORE_RULE = "highest mean final_score (training) among never-diverged alphas"
"""How ``best_alpha`` selects: the paper's rule applied to the measure that figure reports."""

PAIRS = (("tug_of_war", "standard"), ("dependent_sign", "standard"), ("tug_of_war", "dependent_sign"))
"""The (method, baseline) pairs the Welch comparisons test, each where both methods are in the runs:
the paper's question first, then whether a sign alone helps, then whether its 4-wise independence
matters (``dependent_sign``'s sign is not 4-wise independent)."""

_NOT_CONFIG = ("seed", "hash_seed", "version")
_LEAD = ("env_id", "hashing", "m", "alpha")
_NUMERIC = ("m", "alpha", "lambda", "gamma", "epsilon", "episodes", "eval_episodes", "max_episode_steps")
_NEGATIVE_REWARD_ENVS = ("MountainCar-v0", "Acrobot-v1", "AcrobotBook-v0")  # -1 a step (Acrobot-v1: 0 on the last)


def _column(metric: str) -> str:
    return metric[: -len("_mean")] if metric.endswith("_mean") else metric


def possible_range(env_id: str, metric: str, max_episode_steps: float) -> tuple[float, float]:
    """The values ``metric`` can take on ``env_id``: intervals are clipped to it.

    Steps (``eval_length_mean``) lie in [0, cap].  Returns (``final_score``, ``eval_return_mean``)
    lie in [-cap, 0] on Mountain Car and Acrobot, whose reward is -1 per step; elsewhere they are
    unbounded as far as the report knows.
    """
    cap = float(max_episode_steps) if max_episode_steps and math.isfinite(max_episode_steps) else math.inf
    if metric == "eval_length_mean":
        return 0.0, cap
    if env_id in _NEGATIVE_REWARD_ENVS:
        return -cap, 0.0
    return -math.inf, math.inf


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
    # Sorted: MLflow's column order varies from process to process, and a report should not.
    params = sorted(c for c in runs.columns if c.startswith("params.") and c[7:] not in _NOT_CONFIG)
    # A run recorded before a setting existed ran with the value of that time (LEGACY_PARAMS, e.g. the
    # 0.01 trace cut-off), else with the setting's default; filling them in keeps old runs in their cell.
    defaults = {**trial_params(TrialConfig()), **LEGACY_PARAMS}
    runs = runs.assign(**{p: runs[p].fillna(defaults.get(p[7:], "None")) for p in params})
    fin = runs[runs["status"] == "FINISHED"]
    key_col, cell_col = f"tags.{TAG_KEY}", f"tags.{TAG_CELL}"
    # A trial with no FINISHED run is running if its latest run is RUNNING in the store (under way, or left so
    # by a driver that died: a resume runs it again), and failed otherwise; its configuration is its latest
    # run's.  A partial report of a sweep under way would otherwise count every trial in flight as failed.
    latest = runs.sort_values("start_time").groupby(key_col, as_index=False).last()
    unfinished = latest[~latest[key_col].isin(set(fin[key_col]))]
    in_flight = unfinished["status"] == "RUNNING"
    running, failed = unfinished[in_flight], unfinished[~in_flight]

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
        row["running"] = 0
        for metric in METRICS:
            col = f"metrics.{metric}"
            vals = g[col].to_numpy(dtype=np.float64) if col in g else np.zeros(0)
            mean, half, n = mean_ci(vals.tolist())
            base = _column(metric)
            row[f"{base}_mean"], row[f"{base}_ci95"], row[f"{base}_n"] = mean, half, n
        rows.append(row)
    table = pd.DataFrame(rows)
    for column, which in (("failed", failed), ("running", running)):
        if which.empty or cell_col not in which:
            continue
        counts = which.groupby(cell_col).size()
        if not table.empty:
            table[column] = table["cell"].map(counts).fillna(0).astype(int)
        missing = [c for c in counts.index if table.empty or c not in set(table["cell"])]
        if missing:
            extra = []
            for cell in missing:
                first = which[which[cell_col] == cell].iloc[0]
                row = {p[7:]: first.get(p) for p in params}
                row.update(cell=cell, trials=0, diverged=0, failed=0, running=0)
                row[column] = int(counts[cell])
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
    stats_cols = ["trials", "diverged", "failed", "running"] + [
        f"{_column(m)}_{s}" for m in METRICS for s in ("mean", "ci95", "n")
    ]
    order = [c for c in _LEAD if c in table] + varying + [c for c in stats_cols if c in table] + constant + ["cell"]
    table = table[order].sort_values([c for c in _LEAD if c in table] + varying, kind="stable")
    return table.reset_index(drop=True)


def best_alpha(table: pd.DataFrame, trials: pd.DataFrame | None = None) -> pd.DataFrame:
    """Per (env_id, hashing, m): the configuration with the best mean final score among those
    with no diverged trial (and at least one score), i.e. ``FINAL_SCORE_RULE``.

    This is the paper's rule ("the best value which did not cause the value estimates to diverge")
    applied to the measure the final-score figure reports; Figure 2 applies it to evaluation steps
    (``figure2_performance``), so the two may select different alphas.  The ``selected_by`` column
    says which rule made each row.

    :param trials: ``trial_values`` of the runs; when given, the rows gain ``final_score_ci_low``
        and ``final_score_ci_high``, the clipped bootstrap interval the figure draws.
    """
    if table.empty:
        return table
    ok = table[(table["diverged"] == 0) & (table["final_score_n"] > 0)]
    if ok.empty:
        return ok
    idx = ok.groupby(["env_id", "hashing", "m"], sort=True)["final_score_mean"].idxmax()
    best = ok.loc[idx.to_numpy()].reset_index(drop=True)
    best.insert(best.columns.get_loc("alpha") + 1, "selected_by", FINAL_SCORE_RULE)
    if trials is not None:
        lows, highs = [], []
        for row in best.itertuples():
            _, low, high, _ = bootstrap_ci(
                _cell_sample(trials, row, "final_score"),
                bounds=possible_range(row.env_id, "final_score", _cap(row)),
            )
            lows.append(low)
            highs.append(high)
        at = best.columns.get_loc("final_score_ci95") + 1
        best.insert(at, "final_score_ci_low", lows)
        best.insert(at + 1, "final_score_ci_high", highs)
    return best


def _cap(row) -> float:
    cap = getattr(row, "max_episode_steps", math.nan)
    return float(cap) if cap is not None and not pd.isna(cap) else math.nan


def _cell_sample(trials: pd.DataFrame, row, metric: str) -> np.ndarray:
    """The per-trial ``metric`` of the summary row's configuration (its grid cell)."""
    sel = trials[trials["cell"] == row.cell] if getattr(row, "cell", "") else trials.iloc[0:0]
    if sel.empty:  # runs written without the cell tag: match on the grid keys instead
        sel = trials[
            (trials["env_id"] == row.env_id)
            & (trials["hashing"] == row.hashing)
            & (trials["m"] == row.m)
            & (trials["alpha"] == row.alpha)
        ]
    return sel[metric].dropna().to_numpy(dtype=np.float64)


def plot_final_score(best: pd.DataFrame, trials: pd.DataFrame, out_dir: Path, name: str) -> list[Path]:
    """One figure per environment: final score against m per hashing method, at ``best_alpha``'s alphas.

    Every trial is a point; each mean carries its bootstrap 95% interval, clipped to the possible
    range (``possible_range``).  ``none`` is a horizontal line (its table size does not matter),
    and the selected alpha of each point is written under the axis, one row per method.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib import ticker

    paths = []
    for env_id, g in best.groupby("env_id", sort=True):
        fig, ax = plt.subplots(figsize=(7.6, 4.6))
        methods = style.method_order(g["hashing"].unique())
        hashed = [h for h in methods if h != "none"]
        ms = sorted(g["m"].unique())
        strip = []
        for hashing in methods:
            h = g[g["hashing"] == hashing].sort_values("m")
            bounds = possible_range(str(env_id), "final_score", _cap(next(h.itertuples())))
            samples = [_cell_sample(trials, r, "final_score") for r in h.itertuples()]
            if hashing == "none":
                best_row = int(np.argmax(h["final_score_mean"].to_numpy()))
                style.draw_reference(ax, hashing, samples[best_row], bounds)
                continue
            style.draw_trials(ax, hashing, hashed.index(hashing), len(hashed), h["m"].tolist(), samples, bounds)
            by_m = dict(zip(h["m"], h["alpha"], strict=True))
            strip.append((hashing, ms, [by_m.get(m, math.nan) for m in ms]))
        ax.set_xscale("log")
        plain = ticker.FuncFormatter(lambda v, _: f"{v:,.0f}")
        ax.xaxis.set_major_locator(ticker.FixedLocator(ms))
        ax.xaxis.set_major_formatter(plain)
        ax.xaxis.set_minor_formatter(ticker.NullFormatter())
        ax.set_xlabel("hash table size m")
        ax.set_ylabel("final score (mean training return, last ≤500 episodes)")
        ax.set_title(
            f"{name}: {env_id}\nα per (method, m): best never-diverged by mean final score; "
            "dots: trials; bars: bootstrap 95% CI",
            fontsize=9,
        )
        ax.grid(True, alpha=0.3)
        style.alpha_strip(ax, strip)
        style.shared_legend(fig, [ax])
        path = out_dir / f"final_score_vs_m-{slug(str(env_id))}.png"
        fig.savefig(path, dpi=120, bbox_inches="tight")
        plt.close(fig)
        paths.append(path)
    return paths


def trial_values(runs: pd.DataFrame) -> pd.DataFrame:
    """One row per FINISHED trial run, the only runs that count (docs/sweep.md).

    Columns: ``env_id``, ``hashing``, ``m`` (int), ``alpha`` (float), ``key``, ``cell``, ``outcome``,
    ``max_episode_steps``, ``env_kwargs`` (a dict), each of ``METRICS`` (NaN where the run has none),
    then ``trial`` (the index in its cell), ``steps`` (agent steps), ``seed`` and ``hash_seed`` (as
    text: 64-bit values), with which ``sweep trial`` reruns one trial, each of ``VALUE_METRICS``, and
    ``seconds`` (the trial's run time, for its speed: a measurement, not a result).
    """
    cols = ["env_id", "hashing", "m", "alpha", "key", "cell", "outcome", "max_episode_steps", "env_kwargs"]
    cols += list(METRICS) + ["trial", "steps", "seed", "hash_seed"] + list(VALUE_METRICS) + ["seconds"]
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
            "cell": col(f"tags.{TAG_CELL}", ""),
            "outcome": col("tags.outcome", "completed"),
            "max_episode_steps": pd.to_numeric(col("params.max_episode_steps", "5000"), errors="coerce"),
            "env_kwargs": [_json_dict(v) for v in col("params.env_kwargs", "{}")],
            **{metric: pd.to_numeric(col(f"metrics.{metric}"), errors="coerce").astype(float) for metric in METRICS},
            "trial": pd.to_numeric(col(f"tags.{TAG_TRIAL}"), errors="coerce").astype("Int64"),
            "steps": pd.to_numeric(col("metrics.steps"), errors="coerce").round().astype("Int64"),
            "seed": col("params.seed", "").astype(str),
            "hash_seed": col("params.hash_seed", "").astype(str),
            **{
                metric: pd.to_numeric(col(f"metrics.{metric}"), errors="coerce").astype(float)
                for metric in VALUE_METRICS
            },
            "seconds": pd.to_numeric(col("metrics.seconds"), errors="coerce").astype(float),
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


def alpha_list(alphas: Sequence[float]) -> str:
    return "[" + ", ".join(f"{a:g}" for a in sorted(alphas)) + "]"


def pooled_settings(runs: pd.DataFrame, env_mask: pd.Series) -> list[str]:
    """Settings besides the grid keys that vary within one environment among the FINISHED runs an
    analysis pools (the analyses separate environments, and vary only hashing, m and alpha)."""
    fin = runs[(runs["status"] == "FINISHED") & env_mask]
    skip = {f"params.{c}" for c in (*_NOT_CONFIG, *_LEAD)}
    cols = [c for c in fin.columns if c.startswith("params.") and c not in skip]
    if fin.empty or not cols:
        return []
    varying = fin.groupby("params.env_id")[cols].nunique().max() > 1
    return [c[7:] for c in varying[varying].index]
