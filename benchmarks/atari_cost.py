"""What an Atari sweep of many episodes will cost, per game, predicted from a finished shorter sweep.

    python -m benchmarks.atari_cost sweeps/atari_paper.yaml --from atari_alpha_sweep \
        [--tracking-uri URI] [--cores 64,256,1024] [--out cost.csv]
    python -m benchmarks.atari_cost sweeps/atari_paper.yaml --from sweeps/atari_alpha_sweep.yaml \
        --trials-csv docs/figures/atari_alpha_sweep/trials.csv [--tracking-uri URI]
    python -m benchmarks.atari_cost sweeps/atari_paper.yaml \
        --from sweeps/atari_alpha_sweep.yaml --trials-csv docs/figures/atari_alpha_sweep/trials.csv \
        --from sweeps/atari_training_comparison.yaml --trials-csv docs/figures/atari_training_comparison/trials.csv

An Atari trial's cost is its agent steps, and they depend on how long the episodes of the learned
policy are, which differs by game and changes as the agent learns.  So each FINISHED trial of the
short sweep (``--from``) on a game that the long sweep also has stands for one long trial of that
game: its own episodes (``curve.csv``) as they ran, then, for each further episode the long sweep
asks for, the mean length of its last ``TAIL`` episodes.  A long sweep with a frame budget
(``max_frames``) stops there.  A trial that diverged is counted at the steps it took (the learner
stops).  The prediction per game is the mean over the short sweep's trials of that game, times the
long sweep's trials of that game; agent steps per second are the short trials' own, per game (their
steps over their seconds, both summed).

Several short sweeps of the same games and budget (``--from`` repeated: the alpha sweep and the method
comparison, each 1,000,000 frames a trial) pool their trials: each stands for one long trial as above, and
each game's speed is over all of its timed trials.

A short sweep run over several machines is in no one store: ``--trials-csv`` carries in the trials of
committed reports, as ``sweep report --trials-csv`` does (``sweep.report.carried``; ``--from`` is then the
short sweep's file, and each trials.csv goes to the first ``--from`` file that holds all of its trials), their
episodes from the ``curves.csv.gz`` beside each trials.csv, and their speed from its ``seconds`` column.  A
trials.csv written before that column existed gives a trial's episodes and outcome but no speed: the agent
steps per second are then the other trials' (blank where a game has no timed trial).

Wall time on a cluster of C cores is at least the core-hours over C, and at least the longest single
trial (a trial runs on one core): the table gives the larger.  Where the long sweep has FINISHED
trials in the store, their mean steps per trial are printed beside the prediction, which is the
test of the model.

Without such a run the model is back-tested on the one horizon the short trials hold: each completed
(not diverged) short trial of at least ``2 * BACKTEST_HALF`` episodes predicts the steps of all its
episodes from its first half, by the same rule (``backtest_ratio``), and the table gives the ratio of
predicted to actual steps per game (``backtest_*``).  That tests a doubling of the horizon, not the 12 to
82 times that 10,000 episodes asked of the 1,000,000-frame trials of the training games, so it says how
the rule does where learning is still under way, not what its error is at the paper's scale.
"""

from __future__ import annotations

import argparse
import collections
import sys
from pathlib import Path

import numpy as np

from benchmarks.paper_cost import print_table, write_table

TAIL = 100
"""Episodes at the end of a short trial whose mean length stands for every later episode."""

CORES = (64, 256, 1024)

BACKTEST_HALF = 10
"""Fewest episodes in the first half of a short trial for the back-test (``backtest_ratio``)."""


def predicted_steps(
    lengths: np.ndarray, episodes: int, max_steps: float | None, diverged: bool, taken: float | None = None
) -> float:
    """One long trial's agent steps from a short trial's episode lengths (module docstring).

    ``taken``: the steps a diverged trial took, its partial last episode included (the ``steps``
    metric); without it, the steps of its whole episodes."""
    lengths = np.asarray(lengths, dtype=float)
    if diverged:
        return float(taken) if taken is not None else float(lengths.sum())
    if lengths.size == 0:
        return 0.0
    if episodes <= lengths.size:
        steps = float(lengths[:episodes].sum())
    else:
        steps = float(lengths.sum() + (episodes - lengths.size) * lengths[-TAIL:].mean())
    return min(steps, max_steps) if max_steps is not None else steps


def backtest_ratio(lengths: np.ndarray) -> float | None:
    """Predicted over actual agent steps of a completed short trial's episodes, predicted from its first half
    (``predicted_steps`` on the first ``n // 2`` episodes, asked for all ``n``); None under ``2 * BACKTEST_HALF``
    episodes."""
    lengths = np.asarray(lengths, dtype=float)
    if lengths.size < 2 * BACKTEST_HALF:
        return None
    return predicted_steps(lengths[: lengths.size // 2], lengths.size, None, False) / float(lengths.sum())


def _games(n: int) -> str:
    return "1 game has" if n == 1 else f"{n} games have"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.atari_cost", description=__doc__.split("\n\n")[0])
    ap.add_argument("sweep", type=Path, help="the long sweep file")
    ap.add_argument(
        "--from", dest="short", required=True, action="append",
        help="a finished short sweep: its name in the store, or its file (needed with --trials-csv); repeatable",
    )  # fmt: skip
    ap.add_argument(
        "--trials-csv", action="append", default=[], metavar="CSV",
        help="a committed report's trials.csv of the short sweep, carried in (repeatable)",
    )  # fmt: skip
    ap.add_argument("--tracking-uri", default=None, help="the MLflow store (default: as sweep run)")
    ap.add_argument("--cores", default=",".join(map(str, CORES)), help="cluster sizes for the wall time")
    ap.add_argument("--out", type=Path, default=None, help="write the table as CSV here")
    args = ap.parse_args(argv)

    import pandas as pd

    from envs.ale_protocols import PROTOCOLS, is_atari
    from sweep.report.carried import CarriedError, carried_curves, carried_runs, is_carried, merge_runs
    from sweep.report.summary import load_runs
    from sweep.spec import SpecError, load_spec
    from sweep.tracking import TAG_KEY, Tracking, TrackingError, finished, resolve_tracking_uri

    try:
        spec = load_spec(args.sweep)
        cores = [int(c) for c in args.cores.split(",")]
        # (name in the store, the trials.csv files carried for it, their rows) per short sweep.
        shorts: list[tuple[str, list[str], pd.DataFrame | None]] = []
        if args.trials_csv:
            short_specs = []
            for given in args.short:
                if not Path(given).is_file():
                    raise ValueError(f"--from: with --trials-csv, give the short sweep's file, not {given!r}")
                short_specs.append(load_spec(given))
            assigned: dict[str, list[str]] = {s.name: [] for s in short_specs}
            for path in args.trials_csv:
                refusals = []
                for short in short_specs:
                    try:
                        carried_runs(short, [path])
                    except CarriedError as err:
                        refusals.append(err)
                        continue
                    assigned[short.name].append(path)
                    break
                else:
                    if len(short_specs) == 1:
                        raise refusals[0]
                    raise CarriedError(f"--trials-csv {path}: not the trials of any --from file ({refusals[0]})")
            for short in short_specs:
                csvs = assigned[short.name]
                shorts.append((short.name, csvs, carried_runs(short, csvs) if csvs else None))
        else:
            shorts = [(name, [], None) for name in args.short]
    except (SpecError, ValueError, CarriedError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    short_name = " + ".join(name for name, _, _ in shorts)
    if spec.feature_kind != "atari":
        print(f"error: {args.sweep} is not an Atari sweep (use benchmarks.paper_cost)", file=sys.stderr)
        return 2
    first = spec.trials[0].config
    skip = PROTOCOLS[first.protocol]["frame_skip"]
    max_steps = first.max_frames / skip if first.max_frames else None
    trials_per_game = collections.Counter(t.config.env_id for t in spec.trials)
    tr = Tracking(resolve_tracking_uri(args.tracking_uri))

    def finished_runs(name: str) -> list:
        exp = tr.experiment_id(name, create=False)
        return [] if exp is None else list(finished(tr.trial_runs(exp)).values())

    per_game: dict[str, list[tuple[float, float, float, bool]]] = collections.defaultdict(list)
    backtests: dict[str, list[float]] = collections.defaultdict(list)

    def add(game: str, lengths: np.ndarray, diverged: bool, seconds: float, taken: float) -> None:
        if not is_atari(game) or game not in trials_per_game:
            return
        tail = float(lengths[-TAIL:].mean()) if lengths.size else float("nan")
        steps = predicted_steps(lengths, first.episodes, max_steps, diverged, taken)
        per_game[game].append((steps, (taken, seconds), tail, diverged))
        ratio = None if diverged else backtest_ratio(lengths)
        if ratio is not None:
            backtests[game].append(ratio)

    def add_short(name: str, csvs: list[str], carried: pd.DataFrame | None) -> int:
        """Every FINISHED trial of one short sweep into ``per_game``; returns how many carried trials lacked episodes.

        The store's runs and the carried ones are merged as sweep report merges them: a key in both must carry the
        same numbers, and its store run is the one used (``CarriedError``)."""
        try:
            runs, _ = load_runs(tr.uri, name)
            if not runs.empty:  # oldest first: the FINISHED run of a key that ``finished`` takes
                runs = runs.sort_values("start_time", kind="stable")
        except TrackingError:  # no such sweep in the store: only the carried trials, if any
            runs = pd.DataFrame()
        runs = merge_runs(runs, carried) if carried is not None else runs
        key = f"tags.{TAG_KEY}"
        fin = runs[runs["status"] == "FINISHED"].drop_duplicates(key) if not runs.empty else runs
        from_files = is_carried(fin) if not fin.empty else pd.Series(dtype=bool)
        curves = carried_curves(csvs, set(fin.loc[from_files, key])) if from_files.any() else None
        episodes = dict(tuple(curves.groupby("key"))) if curves is not None else {}
        no_curve = 0
        for row, carried_row in zip(fin.to_dict("records"), from_files, strict=True):
            diverged = row.get("tags.outcome") == "diverged"
            # A trial that diverged in its first episode has no episode to write to curves.csv.gz, and it counts:
            # leaving such trials out made Seaquest's diverged fraction 4 of 52 instead of 12 of 60.
            if carried_row and row[key] not in episodes and not diverged:
                no_curve += 1
                continue
            if carried_row:
                lengths = np.asarray(episodes[row[key]]["length"], dtype=float) if row[key] in episodes else np.zeros(0)
            else:
                lengths = np.asarray(tr.read_curve(row["run_id"], row.get("artifact_uri"))["length"], dtype=float)
            seconds = row.get("metrics.seconds")  # absent from a trials.csv older than the column
            seconds = float(seconds) if seconds and not pd.isna(seconds) else float("nan")
            add(str(row.get("params.env_id", "")), lengths, diverged, seconds, float(row["metrics.steps"]))
        return no_curve

    try:
        no_curve = sum(add_short(name, csvs, carried) for name, csvs, carried in shorts)
    except CarriedError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    if no_curve:
        print(f"note: {no_curve} carried trials have no episodes in a curves.csv.gz and are left out", file=sys.stderr)
    if not per_game:
        print(f"error: {short_name!r} has no FINISHED trial of the games of {spec.name!r}", file=sys.stderr)
        return 2
    measured = collections.defaultdict(list)
    for r in finished_runs(spec.name):
        measured[r.data.params.get("env_id", "")].append(r.data.metrics["steps"])

    rows, total_hours, longest, untimed = [], 0.0, 0.0, []
    for game in sorted(per_game):
        p = per_game[game]
        steps = float(np.mean([x[0] for x in p]))
        timed = [x[1] for x in p if not np.isnan(x[1][1])]
        # Steps over seconds, summed: the mean of per-trial rates weighted short trials (a trial that diverged
        # in its first episodes, mostly start-up) as much as long ones, and read Seaquest's 574 as 687.
        rate = sum(t for t, _ in timed) / sum(x for _, x in timed) if timed else float("nan")  # NaN: no time held
        hours = trials_per_game[game] * steps / rate / 3600
        if timed:
            total_hours += hours
            longest = max(longest, max(x[0] for x in p) / rate / 3600)
        else:
            untimed.append(game)
        got = measured.get(game, [])
        back = backtests.get(game, [])
        rows.append(
            {
                "game": game,
                "short_trials": len(p),
                "diverged_fraction": f"{np.mean([x[3] for x in p]):.3f}",
                "frames_per_episode": f"{np.nanmean([x[2] for x in p]) * skip:.0f}",
                "agent_steps_per_second": f"{rate:.0f}" if timed else "",
                "timed_trials": len(timed),
                "predicted_steps_per_trial": f"{steps:.4g}",
                "trials": trials_per_game[game],
                "predicted_core_hours": f"{hours:.1f}" if timed else "",
                "finished_trials": len(got),
                "measured_steps_per_trial": f"{np.mean(got):.4g}" if got else "",
                "backtest_trials": len(back),
                "backtest_ratio_mean": f"{np.mean(back):.3f}" if back else "",
                "backtest_ratio_min": f"{min(back):.3f}" if back else "",
                "backtest_ratio_max": f"{max(back):.3f}" if back else "",
            }
        )
    budget = f"{first.episodes} episodes" + (f" or {first.max_frames:,} frames" if first.max_frames else "")
    print(f"{spec.name}: {budget} a trial, predicted from {short_name} (last {TAIL} episodes' length)")
    print_table(rows)
    missing = sorted(set(trials_per_game) - set(per_game))
    left = [f"{_games(len(missing))} no prediction"] if missing else []
    left += [f"{_games(len(untimed))} no timed trial"] if untimed else []
    print(f"total: {total_hours:,.1f} core-hours" + (f" ({'; '.join(left)})" if left else ""))
    timed_games = len(per_game) - len(untimed)
    if (missing or untimed) and timed_games:
        # For sizing a cluster before every game has run: the games' costs differ several-fold, so this is no
        # prediction, and it is printed as an extrapolation, never written into the table.
        each = total_hours / timed_games
        print(
            f"extrapolation, not a prediction: at the {timed_games} predicted games' mean of {each:,.1f} core-hours "
            f"a game, all {len(trials_per_game)} games would take {each * len(trials_per_game):,.0f} core-hours"
        )
    print(f"longest single trial: {longest:.1f} h")
    print(
        "backtest_*: each completed short trial's first half of episodes predicting all of them, predicted over "
        "actual steps (a doubling of the horizon, not the long sweep's)"
    )
    for c in cores:
        print(f"  on {c:>5} cores: {max(total_hours / c, longest):,.1f} h wall")
    write_table(rows, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
