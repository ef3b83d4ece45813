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
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from agents.config import TrialConfig
from sweep.tracking import TAG_CELL, TAG_KEY, TAG_ROLE, Tracking, TrackingError, slug, trial_params

__all__ = ["mean_ci", "load_runs", "summarize", "best_alpha", "plot", "make_report", "Report", "METRICS"]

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


@dataclass
class Report:
    name: str
    table: pd.DataFrame
    best: pd.DataFrame
    files: list[Path]
    parent_run_id: str | None


def make_report(name: str, uri: str, out_dir: str | Path) -> Report:
    """Write ``summary.csv``, ``best_alpha.csv`` and the figures to ``out_dir``, and log them as
    artifacts (under ``report/``) on the sweep's parent run."""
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
    tracking = Tracking(uri)
    parent = tracking.find_parent(exp)
    if parent is not None:
        for f in files:
            tracking._call("log_artifact", parent, str(f), "report")
    return Report(name, table, best, files, parent)
