"""The Atari comparison under several alpha pairings, side by side: per m and game, the Welch verdict of each.

``sweep report FILE --alpha-from paper`` judges tug-of-war against standard hashing at the paper's alphas (0.01,
0.05 and 0.2 for standard hashing at m = 1,000, 5,000 and 20,000, 0.5 for tug-of-war), and ``--alpha-from
alpha_selection.csv`` at the alphas an alpha sweep selected for each method; each report writes its per-game
tests (``welch_games.csv``) and counts (``welch.csv``, with the paper's counts over its 55 games beside them).
Whether the comparison changes with the pairing is the question those two answer together, so this module
stacks any such report folders into one table and draws them as one verdict map::

    python -m sweep.report.pairings docs/figures/atari_training_comparison-alpha-from-paper \\
        docs/figures/atari_training_comparison-alpha-from-file \\
        --out docs/figures/atari_pairings.csv --figure docs/figures/atari_pairings.png

A row per (analysis, m), a column per game, each cell coloured by its verdict at 99% (the colours of
``sweep.report.screen``) and labelled with Welch's p and the two alphas; beside each row its counts and the
paper's.  The analysis is named by its report folder (in the table; the figure drops the sweep name that the
folders share, so a row reads "alpha from paper").
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import pandas as pd

from sweep.report.screen import VERDICT_COLOURS, verdict_legend

__all__ = ["pairing_table", "pairing_counts", "row_names", "plot_pairings", "main"]

_VERDICTS = {"better": "tug_of_war better", "worse": "standard better", "no_difference": "indistinguishable"}
"""``welch_games.csv``'s verdicts (tug-of-war, the method, against standard hashing, the baseline) in the names
of the verdict map."""

_FILES = ("welch_games.csv", "welch.csv")


def pairing_table(report_dirs: list[Path]) -> pd.DataFrame:
    """One row per (analysis, m, game) of tug-of-war against standard hashing: the two alphas, the means and
    trials of each side, Welch's p and the verdict (``VERDICT_COLOURS``' names; "not tested" where a side had
    fewer than 2 scored trials), and ``differs``: whether another analysis of the table gives that (m, game)
    another verdict."""
    rows = []
    for d in report_dirs:
        games = pd.read_csv(d / "welch_games.csv")
        games = games[(games["method"] == "tug_of_war") & (games["baseline"] == "standard")]
        for g in games.itertuples():
            verdict = _VERDICTS[g.verdict] if bool(g.testable) else "not tested"
            rows.append(
                dict(
                    analysis=d.name,
                    m=int(g.m),
                    game=g.game,
                    tug_of_war_alpha=g.method_alpha,
                    standard_alpha=g.baseline_alpha,
                    tug_of_war_mean=g.method_mean,
                    standard_mean=g.baseline_mean,
                    tug_of_war_n=g.method_n,
                    standard_n=g.baseline_n,
                    p_value=g.p_value,
                    verdict=verdict,
                )
            )
    table = pd.DataFrame(rows)
    if table.empty:
        return table.assign(differs=pd.Series(dtype=bool))
    n_verdicts = table.groupby(["m", "game"])["verdict"].transform("nunique")
    return table.assign(differs=n_verdicts > 1)


def pairing_counts(report_dirs: list[Path]) -> pd.DataFrame:
    """One row per (analysis, m): the games where tug-of-war is better, worse and not different (``welch.csv``),
    and the paper's counts at that m over its 55 games (blank where the paper has no such m)."""
    frames = []
    for d in report_dirs:
        counts = pd.read_csv(d / "welch.csv")
        counts = counts[(counts["method"] == "tug_of_war") & (counts["baseline"] == "standard")]
        frames.append(counts.drop(columns=["method", "baseline"]).assign(analysis=d.name))
    if not frames:
        return pd.DataFrame()
    out = pd.concat(frames, ignore_index=True)
    return out[["analysis", *[c for c in out.columns if c != "analysis"]]]


def row_names(analyses: list[str]) -> dict[str, str]:
    """Each analysis's row label: its folder name less the sweep name that all of them share, dashes as spaces
    ("atari_training_comparison-alpha-from-paper" reads "alpha from paper"); the whole name where nothing is shared
    or nothing would be left."""
    heads = {a.split("-", 1)[0] for a in analyses}
    if len(heads) != 1 or any("-" not in a for a in analyses):
        return {a: a for a in analyses}
    return {a: a.split("-", 1)[1].replace("-", " ") for a in analyses}


def plot_pairings(table: pd.DataFrame, counts: pd.DataFrame, path: Path) -> Path:
    """The verdict map: a row per (analysis, m), a column per game, and the counts beside each row."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    unknown = set(table["verdict"]) - set(VERDICT_COLOURS)
    if unknown:
        raise ValueError(f"pairings: verdicts with no colour: {sorted(unknown)}")
    rows = list(dict.fromkeys(zip(table["analysis"], table["m"], strict=True)))
    games = sorted(set(table["game"]))
    fig, ax = plt.subplots(figsize=(1.5 * len(games) + 5.5, 0.55 * len(rows) + 1.6))
    for c in table.itertuples():
        x, y = games.index(c.game), rows.index((c.analysis, c.m))
        ax.add_patch(Rectangle((x, y), 1, 1, facecolor=VERDICT_COLOURS[c.verdict], edgecolor="#888888", lw=0.5))
        p = "n/t" if pd.isna(c.p_value) else f"p={c.p_value:.2g}"
        dark = c.verdict in ("standard better", "tug_of_war better")
        label = f"{p}\n{c.tug_of_war_alpha:g} / {c.standard_alpha:g}"
        ax.text(x + 0.5, y + 0.5, label, ha="center", va="center", fontsize=6.5, color="white" if dark else "black")
    for (analysis, m), y in zip(rows, range(len(rows)), strict=True):
        row = counts[(counts["analysis"] == analysis) & (counts["m"] == m)]
        if row.empty:
            continue
        r = row.iloc[0]
        text = f"{int(r.better)} better, {int(r.worse)} worse, {int(r.no_difference)} n.d. of {int(r.games)}"
        if "paper_games" in r and pd.notna(r.paper_games):
            text += f"\npaper: {int(r.paper_better)}, {int(r.paper_worse)}, {int(r.paper_no_difference)} of 55"
        ax.text(len(games) + 0.1, y + 0.5, text, ha="left", va="center", fontsize=7)
    ax.set_xlim(0, len(games) + 2.6)
    ax.set_ylim(len(rows), 0)
    ax.set_xticks([k + 0.5 for k in range(len(games))], games, fontsize=7)
    names = row_names([a for a, _ in rows])
    ax.set_yticks([k + 0.5 for k in range(len(rows))], [f"{names[a]}\nm = {m:,}" for a, m in rows], fontsize=7)
    ax.tick_params(length=0)
    for side in ("top", "right", "bottom"):
        ax.spines[side].set_visible(False)
    ax.legend(
        handles=verdict_legend(), loc="upper center", bbox_to_anchor=(0.4, -0.08), ncol=4, fontsize=7, frameon=False
    )
    # Where row_names dropped the shared sweep name, the title carries it.
    renamed = any(label != a for a, label in names.items())
    ax.set_title(
        (f"{rows[0][0].split('-', 1)[0]}: t" if renamed else "T")
        + "ug-of-war against standard hashing per game, Welch's test at 99% (cell: p; alpha tug-of-war / standard)",
        fontsize=8,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m sweep.report.pairings", description=__doc__.splitlines()[0])
    p.add_argument("reports", nargs="+", type=Path, help="Atari report directories written by sweep report")
    p.add_argument("--out", type=Path, required=True, help="the per-game CSV to write (the counts go beside it)")
    p.add_argument("--figure", type=Path, help="also draw the verdict map to this PNG")
    args = p.parse_args(argv)
    missing = [f"{d}/{f}" for d in args.reports for f in _FILES if not (d / f).is_file()]
    if missing:
        print(f"pairings: no {', '.join(missing)} (run sweep report on an Atari sweep first)", file=sys.stderr)
        return 2
    table, counts = pairing_table(args.reports), pairing_counts(args.reports)
    if table.empty:
        print("pairings: no tug-of-war / standard comparison in these reports", file=sys.stderr)
        return 2
    args.out.parent.mkdir(parents=True, exist_ok=True)
    table.to_csv(args.out, index=False)
    counts_out = args.out.with_name(args.out.stem + "_counts.csv")
    counts.to_csv(counts_out, index=False)
    print(f"wrote {args.out}\nwrote {counts_out}")
    if args.figure is not None:
        args.figure.parent.mkdir(parents=True, exist_ok=True)
        print(f"wrote {plot_pairings(table, counts, args.figure)}")
    differs = table[table["differs"]].drop_duplicates(["m", "game"])
    print(
        f"{len(differs)} of {table[['m', 'game']].drop_duplicates().shape[0]} (m, game) change verdict between analyses"
    )
    for r in differs.itertuples():
        mine = table[(table["m"] == r.m) & (table["game"] == r.game)]
        print(
            f"  m={r.m} {r.game}: "
            + "; ".join(f"{a}: {v}" for a, v in zip(mine["analysis"], mine["verdict"], strict=True))
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
