"""What an Atari sweep of many episodes will cost, per game, predicted from a finished shorter sweep.

    python -m benchmarks.atari_cost sweeps/atari_paper.yaml --from atari_alpha_sweep \
        [--tracking-uri URI] [--cores 64,256,1024] [--out cost.csv]

An Atari trial's cost is its agent steps, and they depend on how long the episodes of the learned
policy are, which differs by game and changes as the agent learns.  So each FINISHED trial of the
short sweep (``--from``) on a game that the long sweep also has stands for one long trial of that
game: its own episodes (``curve.csv``) as they ran, then, for each further episode the long sweep
asks for, the mean length of its last ``TAIL`` episodes.  A long sweep with a frame budget
(``max_frames``) stops there.  A trial that diverged is counted at the steps it took (the learner
stops).  The prediction per game is the mean over the short sweep's trials of that game, times the
long sweep's trials of that game; agent steps per second are the short trials' own, per game.

Wall time on a cluster of C cores is at least the core-hours over C, and at least the longest single
trial (a trial runs on one core): the table gives the larger.  Where the long sweep has FINISHED
trials in the store, their mean steps per trial are printed beside the prediction, which is the
test of the model.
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


def predicted_steps(lengths: np.ndarray, episodes: int, max_steps: float | None, diverged: bool) -> float:
    """One long trial's agent steps from a short trial's episode lengths (module docstring)."""
    lengths = np.asarray(lengths, dtype=float)
    if diverged or lengths.size == 0:
        return float(lengths.sum())
    if episodes <= lengths.size:
        steps = float(lengths[:episodes].sum())
    else:
        steps = float(lengths.sum() + (episodes - lengths.size) * lengths[-TAIL:].mean())
    return min(steps, max_steps) if max_steps is not None else steps


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.atari_cost", description=__doc__.split("\n\n")[0])
    ap.add_argument("sweep", type=Path, help="the long sweep file")
    ap.add_argument("--from", dest="short", required=True, help="the finished short sweep's name in the store")
    ap.add_argument("--tracking-uri", default=None, help="the MLflow store (default: as sweep run)")
    ap.add_argument("--cores", default=",".join(map(str, CORES)), help="cluster sizes for the wall time")
    ap.add_argument("--out", type=Path, default=None, help="write the table as CSV here")
    args = ap.parse_args(argv)

    from envs.ale_protocols import PROTOCOLS, is_atari
    from sweep.spec import SpecError, load_spec
    from sweep.tracking import Tracking, finished, resolve_tracking_uri

    try:
        spec = load_spec(args.sweep)
        cores = [int(c) for c in args.cores.split(",")]
    except (SpecError, ValueError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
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
    for r in finished_runs(args.short):
        game = r.data.params.get("env_id", "")
        if not is_atari(game) or game not in trials_per_game:
            continue
        lengths = np.asarray(tr.read_curve(r.info.run_id)["length"], dtype=float)
        diverged = r.data.tags.get("outcome") == "diverged"
        m = r.data.metrics
        rate = m["steps"] / m["seconds"] if m.get("seconds") else float("nan")
        tail = float(lengths[-TAIL:].mean()) if lengths.size else float("nan")
        per_game[game].append((predicted_steps(lengths, first.episodes, max_steps, diverged), rate, tail, diverged))
    if not per_game:
        print(f"error: {args.short!r} has no FINISHED trial of the games of {spec.name!r}", file=sys.stderr)
        return 2
    measured = collections.defaultdict(list)
    for r in finished_runs(spec.name):
        measured[r.data.params.get("env_id", "")].append(r.data.metrics["steps"])

    rows, total_hours, longest = [], 0.0, 0.0
    for game in sorted(per_game):
        p = per_game[game]
        steps = float(np.mean([x[0] for x in p]))
        rate = float(np.nanmean([x[1] for x in p]))
        hours = trials_per_game[game] * steps / rate / 3600
        total_hours += hours
        longest = max(longest, max(x[0] for x in p) / rate / 3600)
        got = measured.get(game, [])
        rows.append(
            {
                "game": game,
                "short_trials": len(p),
                "diverged_fraction": f"{np.mean([x[3] for x in p]):.3f}",
                "frames_per_episode": f"{np.nanmean([x[2] for x in p]) * skip:.0f}",
                "agent_steps_per_second": f"{rate:.0f}",
                "predicted_steps_per_trial": f"{steps:.4g}",
                "trials": trials_per_game[game],
                "predicted_core_hours": f"{hours:.1f}",
                "finished_trials": len(got),
                "measured_steps_per_trial": f"{np.mean(got):.4g}" if got else "",
            }
        )
    budget = f"{first.episodes} episodes" + (f" or {first.max_frames:,} frames" if first.max_frames else "")
    print(f"{spec.name}: {budget} a trial, predicted from {args.short} (last {TAIL} episodes' length)")
    print_table(rows)
    missing = sorted(set(trials_per_game) - set(per_game))
    print(f"total: {total_hours:,.1f} core-hours" + (f" ({len(missing)} games have no prediction)" if missing else ""))
    print(f"longest single trial: {longest:.1f} h")
    for c in cores:
        print(f"  on {c:>5} cores: {max(total_hours / c, longest):,.1f} h wall")
    write_table(rows, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
