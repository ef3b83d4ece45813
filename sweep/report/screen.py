"""The Figure 2 screen's table: every factor level and every reading of "diverge" against the per-m verdicts.

The screen (``sweeps/screen/``) runs one sweep file per level of one factor (traces, Acrobot's dynamics,
the action-bias ablation) on the same trial keys and seeds.  Each file's ``sweep report`` writes its
Figure 2 comparisons under the paper's rule (``comparison.csv``), the at-cap reading
(``comparison_diverged_at_cap.csv``, with ``--diverged-at-cap``) and the out-of-range reading
(``comparison_out_of_range.csv``), and its divergence counts (``performance_vs_alpha.csv``).  This module
stacks them into one table, and ``--figure`` draws it: a panel per (environment, reading), a row per
sweep, a column per m, each cell coloured by its verdict and labelled with Welch's p::

    python -m sweep.report.screen reports/screen_* --out docs/figures/screen.csv --figure docs/figures/screen.png

Any report directories stack, the paper-budget runs' as well as the screen's, so the same table and
figure hold every factor level at both budgets.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import pandas as pd

from sweep.report.classic import FIGURE2_ENVS
from sweep.report.style import METHOD_COLOURS

__all__ = ["READINGS", "VERDICT_COLOURS", "verdict_legend", "screen_table", "screen_cells", "plot_screen", "main"]

READINGS = {
    "paper": "comparison.csv",
    "diverged_at_cap": "comparison_diverged_at_cap.csv",
    "out_of_range": "comparison_out_of_range.csv",
}
"""Each reading of "diverge" and the comparison file a report writes for it."""

VERDICT_COLOURS = {
    "standard better": METHOD_COLOURS["standard"],
    "tug_of_war better": METHOD_COLOURS["tug_of_war"],
    "indistinguishable": "#dddddd",
    "not tested": "#ffffff",
}
"""Each verdict's cell colour in the figure: a method's own colour where it is significantly better."""


def verdict_legend() -> list:
    """The verdict map's legend: a patch per verdict, in ``VERDICT_COLOURS``' order."""
    from matplotlib.patches import Patch

    return [Patch(facecolor=c, edgecolor="#888888", label=v) for v, c in VERDICT_COLOURS.items()]


_READING_TITLES = {
    "paper": "paper's rule",
    "diverged_at_cap": "diverged trials at the cap",
    "out_of_range": "out-of-range values diverged",
}

_SHOWN = ["env_id", "m", "method_alpha", "method_steps", "baseline_alpha", "baseline_steps", "verdict", "p_value"]


def screen_table(report_dirs: list[Path]) -> pd.DataFrame:
    """One row per (sweep, reading, m) of the tug-of-war / standard comparison, with each method's trials,
    diverged trials and out-of-range trials summed over every alpha at that m.

    The sweep's name is its report directory's name (``sweep report``'s default ``reports/NAME``)."""
    rows = []
    for d in report_dirs:
        counts = None
        if (d / "performance_vs_alpha.csv").exists():
            s = pd.read_csv(d / "performance_vs_alpha.csv")
            counts = s.groupby(["env_id", "hashing", "m"])[["trials", "diverged", "out_of_range"]].sum()
        for reading, file in READINGS.items():
            if not (d / file).exists():
                continue
            c = pd.read_csv(d / file)
            c = c[(c["method"] == "tug_of_war") & (c["baseline"] == "standard")]
            for r in c.itertuples():
                row = dict(sweep=d.name, reading=reading, **{k: getattr(r, k) for k in _SHOWN})
                if counts is not None:
                    for side, h in (("standard", "standard"), ("tug_of_war", "tug_of_war")):
                        if (r.env_id, h, r.m) in counts.index:
                            n = counts.loc[(r.env_id, h, r.m)]
                            row.update({f"{side}_trials": int(n["trials"]), f"{side}_diverged": int(n["diverged"])})
                            row[f"{side}_out_of_range"] = int(n["out_of_range"])
                rows.append(row)
    return pd.DataFrame(rows)


def screen_cells(table: pd.DataFrame) -> pd.DataFrame:
    """What ``plot_screen`` draws, one row per cell: ``env_id``, ``reading``, ``sweep``, ``m``, ``verdict``,
    ``colour`` and ``label`` (Welch's p to two significant figures, or "n/t" where it was not tested)."""
    cells = table[["env_id", "reading", "sweep", "m", "verdict", "p_value"]].copy()
    unknown = set(cells["verdict"]) - set(VERDICT_COLOURS)
    if unknown:
        raise ValueError(f"screen: verdicts with no colour: {sorted(unknown)}")
    cells["colour"] = cells["verdict"].map(VERDICT_COLOURS)
    cells["label"] = [
        "n/t" if v == "not tested" or pd.isna(p) else f"{p:.2g}"
        for v, p in zip(cells["verdict"], cells["p_value"], strict=True)
    ]
    return cells.drop(columns="p_value").reset_index(drop=True)


def plot_screen(table: pd.DataFrame, path: Path) -> Path:
    """The verdict map: a panel per (environment, reading of "diverge"), environments in Figure 2's order,
    rows the sweeps in the table's order, columns the m; each cell coloured by its verdict
    (``VERDICT_COLOURS``) and labelled with p."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    cells = screen_cells(table)
    seen = list(dict.fromkeys(cells["env_id"]))
    envs = [e for e in FIGURE2_ENVS if e in seen] + [e for e in seen if e not in FIGURE2_ENVS]
    readings = [r for r in READINGS if r in set(cells["reading"])]
    sweeps = {e: list(dict.fromkeys(cells.loc[cells["env_id"] == e, "sweep"])) for e in envs}
    heights = [max(len(sweeps[e]), 1) + 1.2 for e in envs]
    fig, axes = plt.subplots(
        len(envs),
        len(readings),
        figsize=(4.6 * len(readings) + 2.4, 0.42 * sum(heights) + 0.8),
        squeeze=False,
        gridspec_kw={"height_ratios": heights},
    )
    for i, env_id in enumerate(envs):
        mine = cells[cells["env_id"] == env_id]
        ms = sorted(mine["m"].unique())
        rows = sweeps[env_id]
        for j, reading in enumerate(readings):
            ax = axes[i][j]
            for c in mine[mine["reading"] == reading].itertuples():
                x, y = ms.index(c.m), rows.index(c.sweep)
                ax.add_patch(Rectangle((x, y), 1, 1, facecolor=c.colour, edgecolor="#888888", linewidth=0.5))
                dark = c.verdict in ("standard better", "tug_of_war better")
                ax.text(
                    x + 0.5, y + 0.5, c.label, ha="center", va="center", fontsize=7, color="white" if dark else "black"
                )
            ax.set_xlim(0, len(ms))
            ax.set_ylim(len(rows), 0)
            ax.set_xticks([k + 0.5 for k in range(len(ms))], [str(m) for m in ms], fontsize=7)
            ax.set_yticks([k + 0.5 for k in range(len(rows))], rows if j == 0 else [], fontsize=7)
            ax.tick_params(length=0)
            ax.set_xlabel("m", fontsize=8)
            ax.set_title(f"{env_id}: {_READING_TITLES.get(reading, reading)}", fontsize=8)
    fig.legend(handles=verdict_legend(), loc="center left", bbox_to_anchor=(1.0, 0.5), fontsize=8, frameon=False)
    fig.suptitle("Tug-of-war against standard hashing, Welch's test at 95% per m (cell text: p)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m sweep.report.screen", description=__doc__.splitlines()[0])
    p.add_argument("reports", nargs="+", type=Path, help="report directories written by sweep report")
    p.add_argument("--out", type=Path, required=True, help="the CSV to write")
    p.add_argument("--figure", type=Path, help="also draw the verdict map to this PNG")
    args = p.parse_args(argv)
    missing = [str(d) for d in args.reports if not (d / "comparison.csv").exists()]
    if missing:
        print(f"screen: no comparison.csv in {', '.join(missing)} (run sweep report first)", file=sys.stderr)
        return 2
    table = screen_table(args.reports)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    table.to_csv(args.out, index=False)
    if args.figure is not None:
        args.figure.parent.mkdir(parents=True, exist_ok=True)
        plot_screen(table, args.figure)
    with pd.option_context("display.width", 220, "display.max_rows", 500):
        print(table.to_string(index=False))
    return 0


if __name__ == "__main__":
    sys.exit(main())
