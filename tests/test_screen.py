"""The Figure 2 screen's presets (sweeps/screen/): one file per factor level, all on the same trial keys and seeds."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pandas as pd
import pytest

from sweep.report.screen import READINGS, VERDICT_COLOURS, screen_cells, screen_table
from sweep.report.screen import main as screen_main
from sweep.spec import load_spec

SCREEN = Path(__file__).resolve().parents[1] / "sweeps" / "screen"
FILES = sorted(SCREEN.glob("*.yaml"))


@pytest.mark.parametrize("path", FILES, ids=lambda p: p.stem)
def test_every_screen_file_validates_under_its_own_name(path):
    spec = load_spec(path)
    assert spec.name == path.stem and spec.trials_per_cell == 10
    assert {t.config.hashing for t in spec.trials} == {"standard", "tug_of_war"}
    assert sorted({t.config.alpha for t in spec.trials}) == [0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5]


@pytest.mark.parametrize("task", ["mountain_car", "acrobot"])
def test_the_levels_of_a_factor_share_trial_keys_and_seeds(task):
    """So that a level differs from another only in its factor: the same hash function per trial, paired."""
    specs = [load_spec(p) for p in FILES if p.stem.startswith(f"screen_{task}_")]
    assert len(specs) >= 3
    base = [
        (t.key.replace(t.config.env_id, "ENV"), t.config.seed, t.config.resolved_hash_seed) for t in specs[0].trials
    ]
    for spec in specs[1:]:
        other = [
            (t.key.replace(t.config.env_id, "ENV"), t.config.seed, t.config.resolved_hash_seed) for t in spec.trials
        ]
        if {t.config.env_id for t in spec.trials} == {t.config.env_id for t in specs[0].trials}:
            assert other == base
        else:  # Acrobot's two systems: the env id is part of the key, so only the rest of the key matches
            assert [k for k, _, _ in other] == [k for k, _, _ in base]
    levels = {(t.config.env_id, t.config.traces, t.config.action_bias) for s in specs for t in s.trials[:1]}
    assert len(levels) == len(specs)  # each file is a different level


def test_the_paper_budget_runs_use_the_book_acrobot_replacing_traces_and_the_extended_grid():
    root = SCREEN.parent
    for name, env in (
        ("mountain_car_paper_replacing", "MountainCar-v0"),
        ("acrobot_book_paper_replacing", "AcrobotBook-v0"),
    ):
        spec = load_spec(root / f"{name}.yaml")
        c = spec.trials[0].config
        assert (c.env_id, c.traces, c.episodes, c.eval_episodes, spec.trials_per_cell) == (
            env,
            "replacing",
            10_000,
            500,
            100,
        )
        assert len({t.config.alpha for t in spec.trials}) == 7


def test_run_c_is_the_screened_bias_ablation_at_the_paper_budget_on_the_same_keys_and_seeds():
    """Run (c) of issue 20: the screened variant that moved verdicts, with only the budget changed."""
    root = SCREEN.parent
    screened = load_spec(SCREEN / "screen_mountain_car_action_bias.yaml")
    paper = load_spec(root / "mountain_car_paper_action_bias.yaml")
    budget = dict(episodes=10_000, eval_episodes=500)
    first = {t.key: t.config for t in screened.trials}
    assert paper.trials_per_cell == 100 and len(paper.trials) == 10 * len(screened.trials)
    for t in paper.trials:
        c = t.config
        assert (c.traces, c.action_bias, c.episodes, c.eval_episodes) == ("accumulating", "unhashed", 10_000, 500)
        if t.key in first:  # trials 0-9: the screen's trial, hash function and streams, at the paper's budget
            assert c == dataclasses.replace(first[t.key], **budget)


# ------------------------------------------------------------------- the screen's table and verdict map

FIGURES = Path(__file__).resolve().parents[1] / "docs" / "figures"
REPORTS = sorted(FIGURES.glob("screen_*"))


@pytest.mark.parametrize(
    ("table", "folders"),
    [("screen.csv", REPORTS), ("verdicts.csv", [*REPORTS, FIGURES / "mountain_car_paper_replacing"])],
    ids=["screen", "both budgets"],
)
def test_the_committed_verdict_tables_are_what_the_committed_reports_stack_to(table, folders):
    """docs/figures/screen.csv (the quick budget) and verdicts.csv (with the paper-budget run) are rebuilt
    from the committed report folders, not kept by hand: a report committed without its table fails here."""
    committed = pd.read_csv(FIGURES / table)
    pd.testing.assert_frame_equal(screen_table(folders), committed, rtol=1e-9, check_dtype=False)


def test_the_screen_table_counts_each_methods_trials_from_the_trials_themselves():
    """Each row's trial and divergence counts against the report's trials.csv, its verdict and p against
    the comparison file of its reading."""
    table = screen_table(REPORTS)
    assert len(table) == len(REPORTS) * len(READINGS) * 8  # 8 m per file
    for d in REPORTS:
        trials = pd.read_csv(d / "trials.csv")
        mine = table[table["sweep"] == d.name]
        for reading, file in READINGS.items():
            comparison = pd.read_csv(d / file).set_index("m")
            for r in mine[mine["reading"] == reading].itertuples():
                assert r.verdict == comparison.loc[r.m, "verdict"]
                assert r.p_value == pytest.approx(comparison.loc[r.m, "p_value"], nan_ok=True)
                for h in ("standard", "tug_of_war"):
                    t = trials[(trials["hashing"] == h) & (trials["m"] == r.m)]
                    assert getattr(r, f"{h}_trials") == len(t)
                    assert getattr(r, f"{h}_diverged") == (t["outcome"] == "diverged").sum()


def test_the_verdict_map_draws_one_cell_per_row_coloured_by_its_verdict(tmp_path):
    table = screen_table(REPORTS)
    cells = screen_cells(table)
    assert len(cells) == len(table)
    assert (cells["colour"] == table["verdict"].map(VERDICT_COLOURS)).all()
    tested = table["verdict"] != "not tested"
    assert (cells.loc[~tested, "label"] == "n/t").all()
    p_values = table.loc[tested, "p_value"].tolist()
    assert [float(x) for x in cells.loc[tested, "label"]] == pytest.approx(p_values, rel=0.05)  # 2 figures
    with pytest.raises(ValueError, match="no colour"):
        screen_cells(table.assign(verdict="better, somehow"))
    # Drawn from the command line, on two files of one environment (drawing all of them costs seconds).
    png, two = tmp_path / "screen.png", REPORTS[:2]
    assert screen_main([str(d) for d in two] + ["--out", str(tmp_path / "s.csv"), "--figure", str(png)]) == 0
    assert png.stat().st_size > 20_000
    written = pd.read_csv(tmp_path / "s.csv")
    pd.testing.assert_frame_equal(written, screen_table(two), rtol=1e-12, check_dtype=False)


def test_the_screen_table_refuses_a_folder_with_no_report(tmp_path, capsys):
    assert screen_main([str(tmp_path), "--out", str(tmp_path / "s.csv")]) == 2
    assert "no comparison.csv" in capsys.readouterr().err and not (tmp_path / "s.csv").exists()
