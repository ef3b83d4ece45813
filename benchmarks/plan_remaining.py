"""What is left of the long-run plan (``sweeps/long_runs.sh``), in trials and in hours on this machine.

    python -m benchmarks.plan_remaining [--from PART] [--workers N] [--figures DIR] [--rate ENV_ID=STEPS_PER_SECOND]

A run's progress is carried in its committed report (``docs/figures/NAME/trials.csv``, docs/reproduction.md), so
that is what this reads: a part's trials (its ``--only`` selection of its sweep file, as ``sweep run`` selects
them) less the ones committed are left.  Trials finished in the store since the last commit count as left; commit
first (``sweeps/report_into_docs.sh NAME``) for an exact count.

Hours are predicted from the committed trials' own run times (the ``seconds`` column, wall time on the machine
that ran them): each trial left costs the mean of the committed trials of the same sweep file and game (env_id).
A game this file has not timed yet takes its mean from the other committed report with the most timed trials of
that game, scaled by the ratio of the two files' means on the games both have timed (the Atari comparison's
later games from the alpha sweep's, scaled by their Freeway times), and else the file's mean over its games.  A
file with no timed trial of its own but a committed screen (``SCREENS``: the same grid at 1,000 episodes) is
timed from the screen: each trial left costs the agent steps that ``benchmarks.paper_cost``'s model predicts from
the screen's trials of its cell, at the agent steps per second per worker of the committed timed trials of its
environment (or ``--rate``); the model's error on a file that has both its own timed trials and a screen is printed
beside it.  Any other file is "not timed", and its hours are not summed.  The divisor is ``--workers``, the
trials run at once (this machine's 2 cores).  The figures are as good as the timed trials are like the ones left: a
run's later trials are the same configurations as its earlier ones, but the machine and what else ran on it may
differ.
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

from benchmarks.paper_cost import predicted_steps
from sweep.spec import SpecError, SweepSpec, Trial, load_spec, select_trials

REPO = Path(__file__).resolve().parent.parent
LONG_RUNS = REPO / "sweeps" / "long_runs.sh"
# The paper-budget files of issue 20 and the screens that ran their grids at 1,000 episodes (sweeps/screen/NAME.yaml,
# committed in docs/figures/NAME): a file's agent steps before any of its own trials ran.
SCREENS = {
    "mountain_car_paper_replacing": "screen_mountain_car_replacing",
    "acrobot_book_paper_replacing": "screen_acrobot_book_replacing",
    "mountain_car_paper_action_bias": "screen_mountain_car_action_bias",
}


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


def _budget(spec: SweepSpec) -> tuple[int, int]:
    """(training episodes, evaluation episodes) of a file's trials, which all share them."""
    config = spec.trials[0].config
    return config.episodes, config.eval_episodes


def screen_steps(screen: pd.DataFrame, screen_spec: SweepSpec, spec: SweepSpec) -> dict[str, float]:
    """The predicted agent steps of one trial of ``spec`` per grid cell: the mean over the screen's trials of that
    cell of ``paper_cost.predicted_steps`` (a diverged trial counts at the steps it took)."""
    short, long = _budget(screen_spec), _budget(spec)
    per_trial = [
        predicted_steps(dict(row), row["outcome"] == "diverged", short, long)
        for row in screen[["steps", "final_score", "eval_length_mean", "outcome"]].to_dict("records")
    ]
    return pd.Series(per_trial, index=screen["cell"].to_numpy()).groupby(level=0).mean().to_dict()


def step_rates(reports: dict[str, pd.DataFrame]) -> dict[str, float]:
    """Agent steps per second per worker, per environment, over every committed trial timed with its steps."""
    timed = [
        t[["env_id", "steps", "seconds"]] for t in reports.values() if {"steps", "seconds"} <= set(t.columns) and len(t)
    ]
    if not timed:
        return {}
    rows = pd.concat(timed)
    rows = rows[rows["seconds"].notna() & (rows["seconds"] > 0) & rows["steps"].notna()]
    sums = rows.groupby("env_id")[["steps", "seconds"]].sum()
    return (sums["steps"] / sums["seconds"]).to_dict()


def _screen_cost(
    reports: dict[str, pd.DataFrame], spec: SweepSpec, rates: dict[str, float], own_timed: bool
) -> tuple[dict[str, float], list[str]]:
    """Predicted seconds of one trial per grid cell, from the file's committed screen (module docstring), and
    notes: the model's error where the file has timed trials of its own (``own_timed``: they time it, and the
    screen only checks the model), else what it was timed at or why it cannot be."""
    screen_name = SCREENS.get(spec.name)
    if screen_name is None or screen_name not in reports:
        return {}, []
    screen_spec = load_spec(REPO / "sweeps" / "screen" / f"{screen_name}.yaml")
    steps = screen_steps(reports[screen_name], screen_spec, spec)
    notes = []
    own = reports.get(spec.name)
    if own is not None and "steps" in own and len(own):
        measured = own.groupby("cell")["steps"].mean()
        shared = measured.index.intersection(list(steps))
        if len(shared):
            ratio = sum(steps[c] for c in shared) / measured[shared].sum()
            notes.append(
                f"{spec.name}: {screen_name}'s trials predict {ratio:.2f} times the agent steps its committed "
                f"trials took ({len(shared)} cells)"
            )
    if own_timed:
        return {}, notes
    envs = {t.config.env_id for t in spec.trials}
    missing = sorted(envs - set(rates))
    if missing:
        notes.append(
            f"{spec.name}: {screen_name} predicts {sum(steps.values()) / len(steps):.3g} agent steps a trial, but no "
            f"committed trial times {', '.join(missing)}: give --rate {missing[0]}=STEPS_PER_SECOND"
        )
        return {}, notes
    env_of = {t.cell: t.config.env_id for t in spec.trials}
    seconds = {cell: n / rates[env_of[cell]] for cell, n in steps.items() if cell in env_of}
    rate_text = ", ".join(f"{env} {rates[env] / 1e6:.2f}M" for env in sorted(envs))
    notes.append(f"{spec.name}: timed from {screen_name}'s trials, at {rate_text} agent steps/s a worker")
    return seconds, notes


def remaining(figures: Path, first: int = 0, rates: dict[str, float] | None = None) -> tuple[list[PartLeft], list[str]]:
    """Every part from ``first`` on (its trials, those not committed, their predicted seconds), and the notes on
    games whose time was borrowed from another report or predicted from a screen.  ``rates`` (agent steps per
    second per worker, by env_id) replace the committed trials' own."""
    out, specs, tables, times, screened, notes = [], {}, {}, {}, {}, []
    # Each committed report read once: every sweep file's time may borrow from any of them.
    reports = {p.parent.name: _committed(figures, p.parent.name) for p in sorted(figures.glob("*/trials.csv"))}
    all_rates = {**step_rates(reports), **(rates or {})}
    for part, sweep_file, only in plan_parts():
        if part < first:
            continue
        if sweep_file not in specs:
            specs[sweep_file] = spec = plan_spec(sweep_file)
            tables[sweep_file] = reports.get(spec.name, _committed(figures, spec.name))
            times[sweep_file] = seconds_per_trial(reports, spec.name, {t.cell for t in spec.trials})
            notes += [f"{spec.name}: {n}" for n in times[sweep_file][2]]
            own_timed = bool(times[sweep_file][0])  # its own timed trials first: they ran on the real budget
            screened[sweep_file], screen_notes = _screen_cost(reports, spec, all_rates, own_timed)
            notes += screen_notes
        done = set(tables[sweep_file]["key"])
        by_game, overall, _ = times[sweep_file]
        trials = part_trials(sweep_file, only)
        left = [t for t in trials if t.key not in done]
        if not screened[sweep_file]:
            seconds = sum(by_game.get(t.config.env_id, overall) for t in left)
        else:
            seconds = sum(screened[sweep_file].get(t.cell, math.nan) for t in left)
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
    parser.add_argument(
        "--rate",
        action="append",
        default=[],
        metavar="ENV_ID=STEPS_PER_SECOND",
        help="agent steps per second per worker of an environment, for a file timed from its screen (repeatable)",
    )
    args = parser.parse_args(argv)
    rates = {}
    for item in args.rate:
        env_id, _, value = item.partition("=")
        try:
            rates[env_id] = float(value)
        except ValueError:
            rates[env_id] = math.nan
        if not env_id or not rates[env_id] > 0:
            print(f"plan_remaining: --rate: expected ENV_ID=STEPS_PER_SECOND (> 0); got {item!r}", file=sys.stderr)
            return 2
    if args.workers < 1:
        print(f"plan_remaining: --workers: must be 1 or more; got {args.workers}", file=sys.stderr)
        return 2
    if not args.figures.is_dir():
        print(f"plan_remaining: --figures: no folder {args.figures}", file=sys.stderr)
        return 2
    try:
        parts, notes = remaining(args.figures, args.first, rates)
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
        print(f"time: {note}")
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
