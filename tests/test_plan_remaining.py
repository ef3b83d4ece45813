"""``benchmarks.plan_remaining``: the long-run plan's trials left and their hours, from committed trials.csv files.

The plan is the real one (``sweeps/long_runs.sh --list``); the committed reports are written by the test, so that
each count and each predicted second is known exactly.
"""

from __future__ import annotations

import math

import pandas as pd
import pytest

from benchmarks.plan_remaining import REPO, SCREENS, main, part_trials, plan_parts, plan_spec, remaining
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


def _screen_rows(spec, cells):
    """One planted screen trial per cell, its i-th cell with last episodes of 100 + i steps and evaluation
    episodes of 50 + i steps (1,000 training and 100 evaluation episodes, as the screens), and the agent steps one
    trial of ``spec`` (10,000 and 500) is then predicted to take, per cell.  The first cell's trial diverged: it
    counts at the steps it took."""
    rows, predicted = [], {}
    for i, cell in enumerate(cells):
        length, evaluation = 100 + i, 50 + i
        steps = 1000 * length + 100 * evaluation
        diverged = i == 0
        rows.append(dict(cell=cell, env_id=spec.trials[0].config.env_id, steps=steps, final_score=-length,
                         eval_length_mean=evaluation, outcome="diverged" if diverged else "completed"))  # fmt: skip
        predicted[cell] = steps if diverged else 10_000 * length + 500 * evaluation
    return pd.DataFrame(rows), predicted


@pytest.fixture(scope="module")
def screened(tmp_path_factory):
    """Committed reports: two timed trials of run (a) (1M agent steps a second on Mountain Car), the screens of runs
    (a), (b) and (c), and what each screen predicts per cell."""
    figures = tmp_path_factory.mktemp("screened")
    predicted = {}
    for name, screen in SCREENS.items():
        spec = plan_spec(f"sweeps/{name}.yaml")
        table, predicted[name] = _screen_rows(spec, list(dict.fromkeys(t.cell for t in spec.trials)))
        (figures / screen).mkdir()
        table.to_csv(figures / screen / "trials.csv", index=False)
    spec = plan_spec("sweeps/mountain_car_paper_replacing.yaml")
    two = spec.trials[:2]
    rows = [dict(key=t.key, cell=t.cell, env_id=t.config.env_id, steps=s, seconds=s / 1e6)
            for t, s in zip(two, (3e6, 1e6), strict=True)]  # fmt: skip
    (figures / spec.name).mkdir()
    pd.DataFrame(rows).to_csv(figures / spec.name / "trials.csv", index=False)
    return figures, predicted, two


def _file_parts(parts, name):
    return [p for p in parts if p.sweep_file == f"sweeps/{name}.yaml"]


def test_a_file_with_no_timed_trial_is_timed_from_its_screen_at_its_environments_rate(screened):
    figures, predicted, two = screened
    parts, notes = remaining(figures, first=0)
    # Run (c), Mountain Car: each trial left costs its cell's predicted steps at run (a)'s 1M agent steps a second.
    bias = _file_parts(parts, "mountain_car_paper_action_bias")
    spec = plan_spec("sweeps/mountain_car_paper_action_bias.yaml")
    for p in bias:
        want = sum(predicted[spec.name][t.cell] / 1e6 for t in part_trials(p.sweep_file, p.only))
        assert p.left == p.trials and p.seconds == pytest.approx(want, rel=1e-12)
    assert f"{spec.name}: timed from {SCREENS[spec.name]}'s trials, at MountainCar-v0 1.00M agent steps/s" in "\n".join(
        notes
    )
    # Run (b), the book's Acrobot: no committed trial times that environment; --rate does.
    assert all(math.isnan(p.seconds) for p in _file_parts(parts, "acrobot_book_paper_replacing"))
    assert any("give --rate AcrobotBook-v0=STEPS_PER_SECOND" in n for n in notes)
    book = plan_spec("sweeps/acrobot_book_paper_replacing.yaml")
    parts, _ = remaining(figures, first=0, rates={"AcrobotBook-v0": 2e5})
    for p in _file_parts(parts, book.name):
        want = sum(predicted[book.name][t.cell] / 2e5 for t in part_trials(p.sweep_file, p.only))
        assert p.seconds == pytest.approx(want, rel=1e-12)
    # Run (a) is timed by its own trials (mean 2 s), and its screen only checks the model against them.
    assert all(p.seconds == pytest.approx(2.0 * p.left) for p in _file_parts(parts, "mountain_car_paper_replacing"))
    a = "mountain_car_paper_replacing"
    ratio = (predicted[a][two[0].cell] + predicted[a][two[1].cell]) / (3e6 + 1e6)
    assert f"{a}: {SCREENS[a]}'s trials predict {ratio:.2f} times the agent steps" in "\n".join(notes)


def test_rate_is_refused_unless_it_is_an_environment_and_a_positive_number(screened, capsys):
    figures, _, _ = screened
    for bad in ("AcrobotBook-v0", "AcrobotBook-v0=fast", "AcrobotBook-v0=0", "=5"):
        assert main(["--rate", bad, "--figures", str(figures)]) == 2
        assert "--rate" in capsys.readouterr().err
    assert main(["--from", "34", "--rate", "AcrobotBook-v0=2e5", "--figures", str(figures), "--workers", "2"]) == 0
    out = capsys.readouterr().out
    assert "sweeps/acrobot_book_paper_replacing.yaml: 4200 trials left, " in out and "not timed" not in out
