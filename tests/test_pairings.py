"""``python -m sweep.report.pairings``: the Atari comparison under two alpha pairings, stacked, on planted report
folders (the files ``sweep report`` writes: ``welch_games.csv`` and ``welch.csv``)."""

from __future__ import annotations

import pandas as pd
import pytest

from sweep.report.pairings import main, pairing_counts, pairing_table, row_names

ALPHAS = {
    "alpha-from-paper": {1000: (0.5, 0.01), 5000: (0.5, 0.05)},
    "alpha-from-file": {1000: (0.2, 0.001), 5000: (0.05, 0.01)},
}
# (analysis, m, game) -> (verdict, testable, p): Seaquest at m = 1,000 turns over, Freeway at m = 5,000 is untestable
# under one pairing only, and the rest agree.
VERDICTS = {
    ("alpha-from-paper", 1000, "Seaquest"): ("better", True, 0.001),
    ("alpha-from-file", 1000, "Seaquest"): ("worse", True, 0.004),
    ("alpha-from-paper", 1000, "Freeway"): ("no_difference", True, 0.4),
    ("alpha-from-file", 1000, "Freeway"): ("no_difference", True, 0.6),
    ("alpha-from-paper", 5000, "Seaquest"): ("better", True, 0.002),
    ("alpha-from-file", 5000, "Seaquest"): ("better", True, 0.003),
    ("alpha-from-paper", 5000, "Freeway"): ("no_difference", False, float("nan")),
    ("alpha-from-file", 5000, "Freeway"): ("no_difference", True, 0.9),
}
PAPER = {1000: (38, 5, 12), 5000: (41, 7, 7)}


@pytest.fixture
def reports(tmp_path):
    dirs = []
    for analysis, alphas in ALPHAS.items():
        d = tmp_path / f"comparison-{analysis}"
        d.mkdir()
        games, counts = [], []
        for m, (a_tow, a_std) in alphas.items():
            mine = {g: v for (a, mm, g), v in VERDICTS.items() if a == analysis and mm == m}
            for game, (verdict, testable, p) in mine.items():
                games.append(
                    dict(
                        method="tug_of_war",
                        baseline="standard",
                        m=m,
                        game=game,
                        method_mean=1.0,
                        baseline_mean=2.0,
                        method_n=10,
                        baseline_n=10 if testable else 1,
                        t=0.5,
                        p_value=p,
                        testable=testable,
                        verdict=verdict,
                        method_alpha=a_tow,
                        baseline_alpha=a_std,
                    )
                )
            n = {v: sum(1 for x, _, _ in mine.values() if x == v) for v in ("better", "worse", "no_difference")}
            counts.append(
                dict(
                    method="tug_of_war",
                    baseline="standard",
                    m=m,
                    **n,
                    games=len(mine),
                    paper_better=PAPER[m][0],
                    paper_worse=PAPER[m][1],
                    paper_no_difference=PAPER[m][2],
                    paper_games=55,
                )
            )
        pd.DataFrame(games).to_csv(d / "welch_games.csv", index=False)
        pd.DataFrame(counts).to_csv(d / "welch.csv", index=False)
        dirs.append(d)
    return dirs


def test_each_game_gets_each_analysis_verdict_and_the_changes_are_flagged(reports):
    table = pairing_table(reports).set_index(["analysis", "m", "game"])
    assert len(table) == 8
    for (analysis, m, game), (verdict, testable, _) in VERDICTS.items():
        row = table.loc[(f"comparison-{analysis}", m, game)]
        want = {"better": "tug_of_war better", "worse": "standard better", "no_difference": "indistinguishable"}[
            verdict
        ]
        assert row["verdict"] == (want if testable else "not tested")
        assert (row["tug_of_war_alpha"], row["standard_alpha"]) == ALPHAS[analysis][m]
    changed = {(m, g) for (_, m, g), d in table["differs"].items() if d}
    assert changed == {(1000, "Seaquest"), (5000, "Freeway")}
    counts = pairing_counts(reports).set_index(["analysis", "m"])
    assert counts.loc[("comparison-alpha-from-file", 1000), ["better", "worse", "no_difference"]].tolist() == [0, 1, 1]
    assert counts.loc[("comparison-alpha-from-paper", 5000), "paper_better"] == 41


def test_the_command_writes_the_table_counts_and_figure_and_refuses_a_folder_without_tests(reports, tmp_path, capsys):
    out, figure = tmp_path / "out" / "pairings.csv", tmp_path / "out" / "pairings.png"
    assert main([*map(str, reports), "--out", str(out), "--figure", str(figure)]) == 0
    printed = capsys.readouterr().out
    assert "2 of 4 (m, game) change verdict between analyses" in printed
    assert (
        "m=1000 Seaquest: comparison-alpha-from-paper: tug_of_war better; comparison-alpha-from-file: standard better"
        in printed
    )
    assert len(pd.read_csv(out)) == 8 and len(pd.read_csv(out.with_name("pairings_counts.csv"))) == 4
    assert figure.stat().st_size > 10_000
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main([str(reports[0]), str(empty), "--out", str(tmp_path / "x.csv")]) == 2
    assert "welch_games.csv" in capsys.readouterr().err and not (tmp_path / "x.csv").exists()


def test_the_figure_names_each_row_by_what_its_folder_adds_to_the_shared_sweep_name():
    both = ["atari_training_comparison-alpha-from-paper", "atari_training_comparison-alpha-from-file"]
    assert row_names(both) == {both[0]: "alpha from paper", both[1]: "alpha from file"}
    # Nothing shared, or a folder that is the bare sweep name: every row keeps its whole name.
    for names in (["a-alpha-from-paper", "b-alpha-from-file"], ["atari_training_comparison", both[0]]):
        assert row_names(names) == {n: n for n in names}
