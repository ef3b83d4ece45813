"""What a long sweep will cost, predicted from a finished short sweep of the same grid.

    python -m benchmarks.paper_cost sweeps/acrobot_paper.yaml --from acrobot_quick \
        [--tracking-uri URI] [--rate STEPS_PER_WORKER_SECOND] [--out cost.csv]

A trial's cost is its agent steps, and those depend on how long the learned policy's episodes
are, which only a run can tell.  So each FINISHED trial of the short sweep (``--from``, the
experiment name in the store) of a method and m that the long sweep also has stands for one
long trial of that cell:

    its training steps  +  (long episodes - short episodes) x (the length of its last episodes)
                        +  long evaluation episodes x its evaluation length

where the length of its last episodes is minus ``final_score`` (the mean return of the last 500
training episodes: -1 a step on Mountain Car and Acrobot).  A trial that diverged is counted at
the steps it took.  The prediction per m is the mean over the short sweep's trials, times the long
sweep's trials at that m.

If the long sweep has FINISHED trials in the store, each m's measured mean steps per trial is
printed beside the prediction, which is the test of the model.  ``--rate`` (agent steps per second
per worker) turns steps into core-hours; by default it is the rate the long sweep's trials ran at,
else the short sweep's.
"""

from __future__ import annotations

import argparse
import collections
import csv
import sys
from pathlib import Path


def predicted_steps(metrics: dict[str, float], diverged: bool, short: tuple[int, int], long: tuple[int, int]) -> float:
    """One long trial's agent steps, from a short trial's summary metrics (module docstring).

    :param short: (training episodes, evaluation episodes) of the short sweep.
    :param long: the same of the long sweep.
    """
    if diverged or "final_score" not in metrics:
        return float(metrics["steps"])
    eval_length = metrics.get("eval_length_mean", 0.0)
    train = metrics["steps"] - short[1] * eval_length
    return train + (long[0] - short[0]) * -metrics["final_score"] + long[1] * eval_length


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.paper_cost", description=__doc__.split("\n\n")[0])
    ap.add_argument("sweep", type=Path, help="the long sweep file")
    ap.add_argument("--from", dest="short", required=True, help="the finished short sweep's name in the store")
    ap.add_argument("--tracking-uri", default=None, help="the MLflow store (default: as sweep run)")
    ap.add_argument("--rate", type=float, default=None, help="agent steps per second per worker")
    ap.add_argument("--out", type=Path, default=None, help="write the table as CSV here")
    args = ap.parse_args(argv)

    from sweep.spec import SpecError, load_spec
    from sweep.tracking import Tracking, finished, resolve_tracking_uri

    try:
        spec = load_spec(args.sweep)
    except SpecError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    tr = Tracking(resolve_tracking_uri(args.tracking_uri))

    def finished_runs(name: str) -> list:
        """The FINISHED run of each trial of sweep ``name``, as resume counts them."""
        exp = tr.experiment_id(name, create=False)
        return [] if exp is None else list(finished(tr.trial_runs(exp)).values())

    short_runs = finished_runs(args.short)
    if not short_runs:
        print(f"error: no FINISHED trial of {args.short!r} in the store", file=sys.stderr)
        return 2
    trials_per_m = collections.Counter(int(t.config.m) for t in spec.trials)
    methods = {t.config.hashing for t in spec.trials}
    first = spec.trials[0].config
    long = (int(first.episodes), int(first.eval_episodes))

    predicted: dict[int, list[float]] = collections.defaultdict(list)
    short_steps = short_seconds = 0.0
    for r in short_runs:
        p, m = r.data.params, r.data.metrics
        short_steps += m.get("steps", 0.0)
        short_seconds += m.get("seconds", 0.0)
        if p.get("hashing") not in methods or int(p["m"]) not in trials_per_m:
            continue
        short = (int(p["episodes"]), int(p["eval_episodes"]))
        predicted[int(p["m"])].append(predicted_steps(m, r.data.tags.get("outcome") == "diverged", short, long))
    measured: dict[int, list[tuple[float, float]]] = collections.defaultdict(list)
    for r in finished_runs(spec.name):
        measured[int(r.data.params["m"])].append((r.data.metrics["steps"], r.data.metrics.get("seconds", 0.0)))
    if not predicted:
        print(f"error: {args.short!r} has no trial of the methods and m of {spec.name!r}", file=sys.stderr)
        return 2

    all_measured = [x for v in measured.values() for x in v]
    if args.rate:
        rate, rate_from = args.rate, "--rate"
    elif all_measured and sum(s for _, s in all_measured) > 0:
        rate = sum(x for x, _ in all_measured) / sum(s for _, s in all_measured)
        rate_from = f"{spec.name}'s {len(all_measured)} finished trials"
    else:
        rate, rate_from = short_steps / max(short_seconds, 1e-9), f"{args.short}'s trials"

    rows = []
    for m in sorted(predicted):
        each = sum(predicted[m]) / len(predicted[m])
        got = measured.get(m, [])
        rows.append(
            {
                "m": m,
                "short_trials": len(predicted[m]),
                "predicted_steps_per_trial": f"{each:.4g}",
                "trials": trials_per_m[m],
                "predicted_core_hours": f"{trials_per_m[m] * each / rate / 3600:.2f}",
                "finished_trials": len(got),
                "measured_steps_per_trial": f"{sum(x for x, _ in got) / len(got):.4g}" if got else "",
            }
        )
    total = sum(trials_per_m[m] * sum(v) / len(v) for m, v in predicted.items())
    print(f"{spec.name}: {long[0]} episodes + {long[1]} evaluation episodes a trial, predicted from {args.short}")
    print(f"rate: {rate:,.0f} agent steps per second per worker ({rate_from})")
    print_table(rows)
    missing = sorted(set(trials_per_m) - set(predicted))
    print(
        f"total: {total:.3g} agent steps, {total / rate / 3600:.1f} core-hours"
        + (f" (no prediction for m = {missing})" if missing else "")
    )
    write_table(rows, args.out)
    return 0


def print_table(rows: list[dict]) -> None:
    """The rows (one dict each, the same keys) as right-aligned columns under their names."""
    cols = list(rows[0])
    width = {c: max(len(c), *(len(str(row[c])) for row in rows)) for c in cols}
    for row in [dict(zip(cols, cols, strict=True)), *rows]:
        print("  ".join(f"{row[c]!s:>{width[c]}}" for c in cols))


def write_table(rows: list[dict], out: Path | None) -> None:
    """The rows as CSV at ``out`` (nothing when ``out`` is None)."""
    if out is None:
        return
    with out.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    print(f"wrote {out}")


if __name__ == "__main__":
    sys.exit(main())
