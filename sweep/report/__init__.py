"""``sweep report``: a sweep's FINISHED trial runs, read back from MLflow, as tables and figures.

The package is split by what a change touches:

* ``sweep.report.summary``: the runs, the per-configuration table (``summary.csv``), the per-trial
  values every analysis starts from, ``best_alpha.csv`` and the final-score figure of every sweep;
* ``sweep.report.classic``: Figure 2 (Sec. 4.2.1) for Mountain Car and Acrobot, and the per-m
  Welch comparisons of the methods (``comparison.csv``);
* ``sweep.report.atari``: Figure 3 and the Welch counts (Sec. 4.2.2) for ``ALE/...`` runs;
* ``sweep.report.style``: one colour per method (``METHOD_COLOURS``) and the trial-level drawing;
* ``sweep.report.build``: ``make_report``, which runs the analyses that apply and logs the files.

The statistics (``mean_ci``, ``welch``, ``bootstrap_ci``) live in ``sweep.stats``.

The names below are importable from ``sweep.report`` itself.  They are loaded on first use, so that
``import sweep.report.style`` (the Fig. 1 figure's colours) does not load pandas and the analyses.
"""

from __future__ import annotations

import importlib

_HOME = {
    "make_report": "build",
    "Report": "build",
    "METRICS": "summary",
    "PAIRS": "summary",
    "load_runs": "summary",
    "summarize": "summary",
    "best_alpha": "summary",
    "trial_values": "summary",
    "possible_range": "summary",
    "plot_final_score": "summary",
    "FIGURE2_ENVS": "classic",
    "random_agent_steps": "classic",
    "figure2_performance": "classic",
    "figure2_comparison": "classic",
    "plot_performance": "classic",
    "game_name": "atari",
    "normalized_scores": "atari",
    "atari_alpha_selection": "atari",
    "score_distribution": "atari",
    "welch_counts": "atari",
    "plot_score_distribution": "atari",
    "METHOD_COLOURS": "style",
}

__all__ = sorted(_HOME)


def __getattr__(name: str):
    if name not in _HOME:
        raise AttributeError(f"module 'sweep.report' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"sweep.report.{_HOME[name]}"), name)
    globals()[name] = value  # later lookups skip this function
    return value
