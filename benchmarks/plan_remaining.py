"""What is left of the long-run plan (``sweeps/long_runs.sh``), in trials and in hours on this machine.

    python -m benchmarks.plan_remaining [--from PART] [--workers N] [--figures DIR]

A run's progress is carried in its committed report (``docs/figures/NAME/trials.csv``, docs/reproduction.md), so
that is what this reads: a part's trials (its ``--only`` selection of its sweep file, as ``sweep run`` selects
them) less the ones committed are left.  Trials finished in the store since the last commit count as left; commit
first (``sweeps/report_into_docs.sh NAME``) for an exact count.

Hours are predicted from the committed trials' own run times (the ``seconds`` column, wall time on the machine
that ran them): each trial left costs the mean of the committed trials of the same sweep file and game (env_id).
A game this file has not timed yet takes its mean from the other committed report with the most timed trials of
that game, scaled by the ratio of the two files' means on the games both have timed (the Atari comparison's
later games from the alpha sweep's, scaled by their Freeway times), and else the file's mean over its games.  A
file with no timed trial is "not timed", and its hours are not summed.  The divisor is ``--workers``, the trials
run at once (this machine's 2 cores).  The figures are as good as the timed trials are like the ones left: a run's
later trials are the same configurations as its earlier ones, but the machine and what else ran on it may differ.
"""

from __future__ import annotations

import argparse
import functools
import math
import os
import shlex
import subprocess
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from sweep.spec import SpecError, SweepSpec, Trial, load_spec, select_trials

REPO = Path(__file__).resolve().parent.parent
LONG_RUNS = REPO / "sweeps" / "long_runs.sh"


@dataclass(frozen=True)
class PartLeft:
    part: int
    sweep_file: str
    only: tuple[str, ...]
    trials: int  # the part's trials
    left: int  # not in the committed trials.csv
    seconds: float  # predicted wall seconds of its trials left, on one worker (nan: not timed)


@functools.cache
def plan_spec(sweep_file: str) -> SweepSpec:
    """A plan's sweep file, loaded once per process (an 11,200-trial file takes about 1 s)."""
    return load_spec(REPO / sweep_file)


@functools.cache
def part_trials(sweep_file: str, only: tuple[str, ...]) -> tuple[Trial, ...]:
    """A part's trials, as ``sweep run --only`` selects them, once per process."""
    return select_trials(plan_spec(sweep_file), only)


def plan_parts() -> list[tuple[int, str, tuple[str, ...]]]:
    """(part, sweep file, its --only items) for each line of ``long_runs.sh --list``."""
    out = subprocess.run(["bash", str(LONG_RUNS), "0", "x", "--list"], capture_output=True, text=True, check=True)
    parts = []
    for line in out.stdout.splitlines():
        number, sweep_file, *rest = shlex.split(line)
        if any(w != "--only" for w in rest[0::2]):
            raise ValueError(f"part {number}: only --only selections are expected: {line}")
        parts.append((int(number), sweep_file, tuple(rest[1::2])))
    return parts


def _committed(figures: Path, name: str) -> pd.DataFrame:
    path = figures / name / "trials.csv"
    if not path.is_file():
        return pd.DataFrame({"key": [], "env_id": [], "seconds": []})
    table = pd.read_csv(path)
    if "seconds" not in table:
        table["seconds"] = math.nan
    return table


def _game_means(table: pd.DataFrame, cells: set[str] | None = None) -> tuple[dict[str, float], dict[str, int]]:
    """Mean seconds per game of the timed trials, and their counts; only of ``cells``, where the table has them."""
    timed = table[table["seconds"].notna() & (table["seconds"] > 0)]
    if cells is not None and "cell" in timed:
        # The same configurations where another report ran them: what a configuration costs (how often it
        # diverges, how long its episodes grow) differs more between configurations than between reports.
        mine = timed[timed["cell"].isin(cells)]
        timed = pd.concat([mine, timed[~timed["env_id"].isin(set(mine["env_id"]))]])
    groups = timed.groupby("env_id")["seconds"]
    return groups.mean().to_dict(), groups.size().to_dict()


def seconds_per_trial(
    reports: dict[str, pd.DataFrame], name: str, cells: set[str]
) -> tuple[dict[str, float], float, list[str]]:
    """The predicted seconds of one trial of report ``name`` (whose grid has ``cells``) per game, its mean over
    games, and notes on borrowed games (module docstring); ``reports`` holds every committed trials.csv by name."""
    own, _ = _game_means(reports[name]) if name in reports else ({}, {})
    overall = sum(own.values()) / len(own) if own else math.nan
    means, notes = dict(own), []
    if not own:
        return means, overall, notes
    others = {other: _game_means(table, cells) for other, table in reports.items() if other != name}
    games = {g for m, _ in others.values() for g in m} - set(own)
    for game in sorted(games):
        source = max((o for o in others if game in others[o][0]), key=lambda o: others[o][1][game])
        theirs = others[source][0]
        shared = sorted(set(own) & set(theirs))
        if not shared:
            continue
        scale = sum(own[g] for g in shared) / sum(theirs[g] for g in shared)
        means[game] = theirs[game] * scale
        notes.append(f"{game}: {source}'s {theirs[game]:.0f} s x {scale:.2f} ({', '.join(shared)})")
    return means, overall, notes


def remaining(figures: Path, first: int = 0) -> tuple[list[PartLeft], list[str]]:
    """Every part from ``first`` on (its trials, those not committed, their predicted seconds), and the notes on
    games whose time was borrowed from another report."""
    out, specs, tables, times, notes = [], {}, {}, {}, []
    # Each committed report read once: every sweep file's time may borrow from any of them.
    reports = {p.parent.name: _committed(figures, p.parent.name) for p in sorted(figures.glob("*/trials.csv"))}
    for part, sweep_file, only in plan_parts():
        if part < first:
            continue
        if sweep_file not in specs:
            specs[sweep_file] = spec = plan_spec(sweep_file)
            tables[sweep_file] = reports.get(spec.name, _committed(figures, spec.name))
            times[sweep_file] = seconds_per_trial(reports, spec.name, {t.cell for t in spec.trials})
            notes += [f"{spec.name}: {n}" for n in times[sweep_file][2]]
        done = set(tables[sweep_file]["key"])
        by_game, overall, _ = times[sweep_file]
        trials = part_trials(sweep_file, only)
        left = [t for t in trials if t.key not in done]
        seconds = sum(by_game.get(t.config.env_id, overall) for t in left)
        out.append(PartLeft(part, sweep_file, only, len(trials), len(left), seconds if left else 0.0))
    return out, notes


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--from", dest="first", type=int, default=0, help="the first part to count (default: 0)")
    parser.add_argument(
        "--workers", type=int, default=os.cpu_count() or 1, help="trials at once (default: this machine's cores)"
    )
    parser.add_argument(
        "--figures", type=Path, default=REPO / "docs" / "figures", help="where the committed reports are"
    )
    args = parser.parse_args(argv)
    if args.workers < 1:
        print(f"plan_remaining: --workers: must be 1 or more; got {args.workers}", file=sys.stderr)
        return 2
    if not args.figures.is_dir():
        print(f"plan_remaining: --figures: no folder {args.figures}", file=sys.stderr)
        return 2
    try:
        parts, notes = remaining(args.figures, args.first)
    except (SpecError, ValueError, subprocess.CalledProcessError) as err:
        print(f"plan_remaining: {err}", file=sys.stderr)
        return 2
    if not parts:
        print(f"plan_remaining: --from {args.first}: the plan has no such part", file=sys.stderr)
        return 2
    print(f"{'part':>4}  {'trials left':>11}  {'hours':>7}  sweep file and selection")
    for p in parts:
        hours = (
            "done"
            if p.left == 0
            else ("not timed" if math.isnan(p.seconds) else f"{p.seconds / 3600 / args.workers:.1f}")
        )
        print(f"{p.part:>4}  {p.left:>5} / {p.trials:<5}  {hours:>7}  {p.sweep_file} {' '.join(p.only)}")
    for note in notes:
        print(f"time borrowed: {note}")
    print(f"\nper sweep file, on {args.workers} worker(s) at once:")
    for sweep_file in dict.fromkeys(p.sweep_file for p in parts):
        mine = [p for p in parts if p.sweep_file == sweep_file]
        left = sum(p.left for p in mine)
        untimed = [p.part for p in mine if p.left and math.isnan(p.seconds)]
        hours = sum(p.seconds for p in mine if p.left and not math.isnan(p.seconds)) / 3600 / args.workers
        timed = [p.part for p in mine if p.left and not math.isnan(p.seconds)]
        if untimed and not timed:  # nothing to sum: "0.0 h" would read as done
            print(f"  {sweep_file}: {left} trials left, not timed (parts {untimed[0]}-{untimed[-1]})")
            continue
        note = f"; parts {untimed[0]}-{untimed[-1]} not timed" if untimed else ""
        print(f"  {sweep_file}: {left} trials left, {hours:.1f} h{note}")
    timed_hours = sum(p.seconds for p in parts if p.left and not math.isnan(p.seconds)) / 3600 / args.workers
    untimed = sum(p.left for p in parts if p.left and math.isnan(p.seconds))
    print(f"in all: {sum(p.left for p in parts)} trials left; {timed_hours:.1f} h for the timed ones", end="")
    print(f", and {untimed} trials of sweep files with no timed trial yet" if untimed else "")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
