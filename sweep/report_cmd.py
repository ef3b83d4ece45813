"""``sweep report NAME_OR_FILE``: per-configuration table and score-vs-m figure from MLflow."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

__all__ = ["add_parser", "main"]


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "report",
        help="summarise a sweep's MLflow runs: summary.csv and a final-score-vs-m plot",
        description=(
            "Read a sweep's FINISHED trial runs from MLflow and write DIR/summary.csv (mean, 95%% CI "
            "and count of final_score and the eval metrics, and diverged counts, per configuration) "
            "and DIR/final_score_vs_m-ENV.png (best non-diverged alpha per hashing method and m); "
            "both are also logged as artifacts on the sweep's parent run."
        ),
    )
    p.add_argument("sweep", metavar="NAME_OR_FILE", help="the sweep's name, or its sweep file")
    p.add_argument(
        "--tracking-uri",
        default=None,
        help="MLflow tracking URI (default: MLFLOW_TRACKING_URI, else sqlite:///mlflow.db here)",
    )
    p.add_argument("--out", default=None, help="output directory (default: reports/NAME)")
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from sweep.spec import SpecError, load_spec

    name = args.sweep
    if Path(name).is_file() or name.endswith((".yaml", ".yml")):
        try:
            name = load_spec(args.sweep).name
        except SpecError as err:
            print(f"sweep report: {args.sweep}: {err.key}: {err.reason}", file=sys.stderr)
            return 2

    import pandas as pd

    from sweep.report import make_report
    from sweep.tracking import TrackingError, resolve_tracking_uri, slug, sqlite_path

    try:
        uri = resolve_tracking_uri(args.tracking_uri)
    except TrackingError as err:
        print(f"sweep report: --tracking-uri: {err}", file=sys.stderr)
        return 2
    db = sqlite_path(uri)
    if db is not None and not db.exists():
        print(f"sweep report: no MLflow database at {db} (give --tracking-uri)", file=sys.stderr)
        return 2
    out = args.out or str(Path("reports") / slug(name))
    try:
        rep = make_report(name, uri, out)
    except TrackingError as err:
        print(f"sweep report: {err}", file=sys.stderr)
        return 2
    shown = [c for c in rep.table.columns if c != "cell" and not c.endswith("_n")]
    lead = shown[: shown.index("trials")] if "trials" in shown else shown
    cols = lead + [c for c in shown if c in ("trials", "diverged", "failed") or c.endswith(("_mean", "_ci95"))]
    with pd.option_context("display.width", 200, "display.max_columns", 50, "display.float_format", "{:.2f}".format):
        print(rep.table[cols].to_string(index=False))
    for f in rep.files:
        print(f"wrote {f}")
    if rep.parent_run_id:
        print(f"logged to the parent run {rep.parent_run_id} under report/")
    return 0
