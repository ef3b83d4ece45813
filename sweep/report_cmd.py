"""``sweep report NAME_OR_FILE``: per-configuration table, the paper's figures and tests, from MLflow.

Figure 2 and its per-m comparison for Mountain Car / Acrobot runs (Sec. 4.2.1); Figure 3, the
normalised scores and the Welch counts for Atari runs (Sec. 4.2.2).  See the ``sweep.report`` package.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

from sweep.cli import add_tracking_uri, load_spec_or_fail, tracking_uri_or_fail

__all__ = ["add_parser", "main"]


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "report",
        help="summarise a sweep's MLflow runs: summary.csv, the paper's Figure 2 or Figure 3, and Welch tests",
        description=(
            "Read a sweep's FINISHED trial runs from MLflow and write DIR/summary.csv (mean, 95%% CI "
            "and count of final_score and the eval metrics, and diverged counts, per configuration) "
            "and DIR/final_score_vs_m-ENV.png (alpha per hashing method and m: the best never-diverged "
            "by final score; every trial a dot, bootstrap 95%% intervals).  Mountain Car / Acrobot runs "
            "add Figure 2 (DIR/performance_vs_m.png and .csv: evaluation steps to goal against m, alpha "
            "the best never-diverged by evaluation steps, every trial, bootstrap 95%% intervals within "
            "[0, cap], the random agent) and DIR/comparison.csv (per m and pair of methods, two-sided "
            "Welch test at 95%%).  Atari runs add DIR/normalized_scores.csv, DIR/score_distribution.png "
            "(Figure 3) and DIR/welch.csv (per pair of methods and m, games where the method is better / "
            "worse / not different at 99%%).  dependent_sign runs are compared with both other methods.  "
            "Every file is also logged on the sweep's parent run, under report/."
        ),
    )
    p.add_argument("sweep", metavar="NAME_OR_FILE", help="the sweep's name, or its sweep file")
    add_tracking_uri(p)
    p.add_argument("--out", default=None, help="output directory (default: reports/NAME)")
    p.add_argument(
        "--diverged-at-cap",
        action="store_true",
        help=(
            "also write Figure 2 under a sensitivity reading that is not the paper's rule: every alpha "
            "admissible, each diverged trial scored at the episode cap (DIR/performance_vs_m_diverged_at_cap"
            ".png and .csv, DIR/comparison_diverged_at_cap.csv)"
        ),
    )
    p.add_argument(
        "--include-incomplete",
        action="store_true",
        help=(
            "draw Figure 2 cells that hold fewer FINISHED trials than the sweep file's trials (left out by "
            "default, and the figures' titles say how many)"
        ),
    )
    p.add_argument(
        "--random-episodes",
        type=int,
        default=None,
        metavar="N",
        help=(
            "Atari: episodes of uniformly random play per game, the level that DIR/learning_curves.png draws and "
            "DIR/learning_vs_random.csv tests the last 100 training episodes against (default: 30; 0 for none)"
        ),
    )
    p.add_argument(
        "--no-figures",
        dest="figures",
        action="store_false",
        help=(
            "write and log every CSV and print the summary, but draw no figure: seconds instead of a minute "
            "of drawing on a large sweep, and no matplotlib"
        ),
    )
    p.add_argument(
        "--alpha-from",
        default=None,
        metavar="SOURCE",
        help=(
            "Atari: the alpha per (hashing, m) of Figure 3 and the Welch counts, instead of the best on this "
            "sweep's own trials: 'paper' (the paper's: standard 0.01, 0.05, 0.2 at m = 1,000, 5,000, 20,000; "
            "tug-of-war 0.5), or the alpha_selection.csv of an alpha sweep's report (its selected rows).  "
            "Writes DIR/alpha_pairing.csv (DIR defaults to reports/NAME-alpha-from-paper or -alpha-from-file), "
            "and logs under report/alpha-from-paper or report/alpha-from-file"
        ),
    )
    p.add_argument(
        "--trials-csv",
        action="append",
        default=[],
        metavar="CSV",
        help=(
            "also report the trials of CSV, a trials.csv that an earlier report wrote (repeatable): the parts "
            "of a sweep run on other machines, or a committed report rebuilt without its store.  Needs the "
            "sweep file; every row must be one of its trials, with the seeds it derives, and a trial given "
            "twice must carry the same numbers.  With no store at the --tracking-uri, only these are reported"
        ),
    )
    p.set_defaults(func=main)


def _exact(frame, columns) -> dict:
    """``to_string`` formatters that print these float columns exactly: at the tables' two decimals an
    alpha of 0.005 would read as 0.01."""
    import pandas as pd

    return {c: "{:g}".format for c in columns if c in frame and pd.api.types.is_float_dtype(frame[c])}


def _comparison_text(comparison) -> str:
    shown = ["env_id", "m", "method", "method_alpha", "method_steps", "baseline", "baseline_alpha"]
    return (
        comparison[shown + ["baseline_steps", "verdict"]]
        .assign(p_value=comparison["p_value"].map(lambda p: f"{p:.3g}"))
        .to_string(index=False, formatters=_exact(comparison, ["method_alpha", "baseline_alpha"]))
    )


def main(args: argparse.Namespace) -> int:
    name, spec = args.sweep, None
    if Path(name).is_file() or name.endswith((".yaml", ".yml")):
        spec = load_spec_or_fail(args.sweep)
        name = spec.name
    if args.trials_csv and spec is None:
        print(
            f"sweep report: --trials-csv: give the sweep file, not the name {name!r}: "
            "its rows are checked against the file's trials",
            file=sys.stderr,
        )
        return 2

    import pandas as pd

    from sweep.report.build import make_report
    from sweep.report.learning import RANDOM_EPISODES
    from sweep.safe_files import UnsafeOutput, check_out_dir, publish
    from sweep.tracking import TrackingError, slug, sqlite_path

    if args.random_episodes is not None and args.random_episodes < 0:
        print(f"sweep report: --random-episodes: must be 0 or more; got {args.random_episodes}", file=sys.stderr)
        return 2
    alphas = None
    if args.alpha_from is not None:
        from sweep.report.atari import alpha_from_label, alpha_pairing

        try:
            alphas = alpha_pairing(args.alpha_from)
        except ValueError as err:
            print(f"sweep report: --alpha-from: {err}", file=sys.stderr)
            return 2
    uri = tracking_uri_or_fail(args.tracking_uri)
    db = sqlite_path(uri)
    carried = curves = None
    if args.trials_csv:
        from sweep.report.carried import CarriedError, carried_curves, carried_runs, trial_keys

        try:
            carried = carried_runs(spec, args.trials_csv)
            curves = carried_curves(args.trials_csv, trial_keys(carried))
        except CarriedError as err:
            print(f"sweep report: --trials-csv: {err}", file=sys.stderr)
            return 2
    if db is not None and not db.exists():
        if carried is None:
            print(f"sweep report: no MLflow database at {db} (give --tracking-uri)", file=sys.stderr)
            return 2
        print(f"note: no MLflow database at {db}: reporting the --trials-csv trials only")
        uri = None
    # Beside the default report, not over it: the two analyses share every file name.
    given = "" if alphas is None else "-" + alpha_from_label(args.alpha_from)
    out = args.out or str(Path("reports") / (slug(name) + given))
    try:
        check_out_dir(Path(out))  # a link in the way is refused before any work, and nothing is made yet
        # Drawn in a private directory, then moved into --out without following links (sweep.safe_files).
        with tempfile.TemporaryDirectory(prefix="sweep-report-") as staging:
            rep = make_report(
                name,
                uri,
                staging,
                diverged_at_cap=args.diverged_at_cap,
                include_incomplete=args.include_incomplete,
                random_episodes=RANDOM_EPISODES if args.random_episodes is None else args.random_episodes,
                carried=carried,
                planned=spec.trials_per_cell if carried is not None else None,
                carried_curves=curves,
                figures=args.figures,
                kept_dir=Path(out),  # the last report's random play, reused where drawn alike
                alphas=alphas,
                alphas_source=args.alpha_from or "",
            )
            rep.files, replaced = publish(Path(staging), Path(out), rep.files)
            rep.notes += replaced
    except UnsafeOutput as err:
        print(f"sweep report: --out: {err}", file=sys.stderr)
        return 2
    except TrackingError as err:
        print(f"sweep report: {err}", file=sys.stderr)
        return 2
    # Columns with no value at all (the eval metrics of an Atari sweep) stay in summary.csv only.
    shown = [c for c in rep.table.columns if c != "cell" and not c.endswith("_n") and rep.table[c].notna().any()]
    lead = shown[: shown.index("trials")] if "trials" in shown else shown
    counts = ("trials", "diverged", "failed", "running")
    cols = lead + [c for c in shown if c in counts or c.endswith(("_mean", "_ci95"))]
    with pd.option_context("display.width", 200, "display.max_columns", 50, "display.float_format", "{:.2f}".format):
        print(rep.table[cols].to_string(index=False, formatters=_exact(rep.table, lead)))
        if not rep.comparison.empty:
            print(
                "\nFigure 2 (Sec. 4.2.1): evaluation steps to goal at each method's best never-diverged alpha "
                "(selected by evaluation steps); two-sided Welch test at 95%"
            )
            print(_comparison_text(rep.comparison))
            if not rep.comparison_at_cap.empty:
                print(
                    "\nFigure 2 under --diverged-at-cap (not the paper's rule): every alpha admissible, each "
                    "diverged trial scored at the episode cap"
                )
                print(_comparison_text(rep.comparison_at_cap))
            if not rep.comparison_out_of_range.empty:
                print(
                    "\nFigure 2 when a trial whose values left [-2 cap, cap] while learning counts as diverged "
                    "(a reading of 'diverge', not the paper's rule)"
                )
                print(_comparison_text(rep.comparison_out_of_range))
            _edge_notes(rep.performance, lambda r: r.env_id)
            for env_id, level in rep.performance.groupby("env_id", sort=False)["random_agent_steps"].first().items():
                print(f"random agent on {env_id}: {level:.1f} steps (mean of 500 episodes)")
        if not rep.welch.empty:
            games = rep.scores["game"].nunique()
            at = f", at the alphas of --alpha-from {args.alpha_from}" if args.alpha_from else ""
            print(
                f"\nAtari (Sec. 4.2.2), {games} games{at}: games where the method is better / worse than the "
                "baseline, two-tailed Welch test at 99%"
            )
            print(rep.welch.to_string(index=False))
            _edge_notes(rep.alpha_selection, lambda r: "Atari")
            mean_z = rep.scores.groupby(["hashing", "m", "alpha"])["z"].agg(["mean", "count"])
            print("\nmean inter-algorithm normalised score z per configuration (count = games with a score)")
            print(mean_z.reset_index().rename(columns={"mean": "mean_z", "count": "games"}).to_string(index=False))
    for note in rep.notes:
        print(f"note: {note}")
    for f in rep.files:
        print(f"wrote {f}")
    if rep.parent_run_id:
        print(f"logged to the parent run {rep.parent_run_id} under report/")
    return 0


def _edge_notes(rows, where) -> None:
    """A note per selected alpha at an end of the alphas run (``alpha_edge``): its optimum may lie beyond the grid."""
    if rows.empty:
        return
    for r in rows[rows["alpha_edge"].fillna("") != ""].itertuples():
        print(f"note: {where(r)}, {r.hashing}, m={r.m}: the selected alpha {r.alpha:g} is the {r.alpha_edge} run")
