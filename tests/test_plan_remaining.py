"""``benchmarks.plan_remaining``: the long-run plan's trials left and their hours, from committed trials.csv files.

The plan is the real one (``sweeps/long_runs.sh --list``); the committed reports are written by the test, so that
each count and each predicted second is known exactly.
"""

from __future__ import annotations

import math

import pandas as pd
import pytest

from benchmarks.plan_remaining import REPO, main, plan_parts, remaining
from sweep.spec import load_spec, select_trials

COMPARE = "sweeps/atari_training_comparison.yaml"


def _part(game: str) -> int:
    return next(n for n, f, only in plan_parts() if f == COMPARE and only == (f"env_id=ALE/{game}-v5",))


def _write(figures, name, trials, seconds):
    rows = [
        dict(key=t.key, cell=t.cell, env_id=t.config.env_id, seconds=s) for t, s in zip(trials, seconds, strict=True)
    ]
    (figures / name).mkdir(parents=True)
    pd.DataFrame(rows).to_csv(figures / name / "trials.csv", index=False)


@pytest.fixture(scope="module")
def figures(tmp_path_factory):
    """Committed reports: 3 Freeway trials of the comparison, and the alpha sweep's trials of two of the same cells
    (Freeway and Seaquest) and of a cell the comparison does not have (Seaquest at alpha 1.0)."""
    figures = tmp_path_factory.mktemp("figures")
    spec = load_spec(REPO / COMPARE)
    freeway = select_trials(spec, ["env_id=ALE/Freeway-v5"])
    _write(figures, spec.name, freeway[:3], [100.0, 200.0, 300.0])  # mean 200 s
    sweep = load_spec(REPO / "sweeps" / "atari_alpha_sweep.yaml")
    cell = dict(hashing="standard", m=1000, alpha=0.01)
    same = [
        t
        for t in sweep.trials
        if (t.config.hashing, t.config.m, t.config.alpha) == tuple(cell.values())
        and t.index == 0
        and t.config.env_id in ("ALE/Freeway-v5", "ALE/Seaquest-v5")
    ]
    other = next(t for t in sweep.trials if t.config.env_id == "ALE/Seaquest-v5" and t.config.alpha == 1.0)
    # Freeway 50 s and Seaquest 40 s in the comparison's cells; the Seaquest cell it lacks would pull the mean to 520 s.
    _write(figures, sweep.name, [*same, other], [50.0 if "Freeway" in t.key else 40.0 for t in same] + [1000.0])
    return figures


def test_trials_left_are_the_parts_less_the_committed_and_hours_follow_their_game(figures):
    parts, notes = remaining(figures, first=_part("Freeway"))
    by_part = {p.part: p for p in parts}
    freeway, seaquest = by_part[_part("Freeway")], by_part[_part("Seaquest")]
    assert (freeway.trials, freeway.left) == (120, 117)
    assert freeway.seconds == pytest.approx(117 * 200.0)
    # Seaquest has no timed trial of its own: the alpha sweep's 40 s in the same cells, times 200 / 50 (Freeway).
    assert (seaquest.trials, seaquest.left) == (120, 120)
    assert seaquest.seconds == pytest.approx(120 * 40.0 * 4.0)
    assert any("ALE/Seaquest-v5: atari_alpha_sweep's 40 s x 4.00" in n for n in notes)
    # A game timed in no report falls back to the file's own mean over its games (here Freeway's 200 s).
    asterix = by_part[_part("Asterix")]
    assert asterix.seconds == pytest.approx(120 * 200.0)
    # Sweep files with no committed trial here are not timed, and their trials are all left.
    mountain_car = [p for p in parts if p.sweep_file == "sweeps/mountain_car_paper_replacing.yaml"]
    assert mountain_car and all(p.left == p.trials == 560 and math.isnan(p.seconds) for p in mountain_car)
    assert [p.part for p in parts] == list(range(_part("Freeway"), _part("Freeway") + len(parts)))


def test_the_command_prints_the_totals_and_refuses_bad_input(figures, capsys):
    assert main(["--from", str(_part("Freeway")), "--workers", "2", "--figures", str(figures)]) == 0
    out = capsys.readouterr().out
    # Freeway, Seaquest, and 3 games timed nowhere here, at the file's own mean (200 s); on 2 workers.
    hours = (117 * 200.0 + 120 * 160.0 + 3 * 120 * 200.0) / 3600 / 2
    assert f"  {COMPARE}: 597 trials left, {hours:.1f} h\n" in out
    # A file with no timed part says so, not "0.0 h", which would read as done.
    mc = "sweeps/mountain_car_paper_replacing.yaml"
    mc_parts = [n for n, f, _ in plan_parts() if f == mc and n > _part("Freeway")]
    assert f"{mc}: 10080 trials left, not timed (parts {mc_parts[0]}-{mc_parts[-1]})\n" in out
    for argv, words in (
        (["--workers", "0"], "--workers"),
        (["--figures", str(figures / "absent")], "--figures"),
        (["--from", "1000"], "no such part"),
    ):
        assert main([*argv, "--figures", str(figures)] if "--figures" not in argv else argv) == 2
        assert words in capsys.readouterr().err
