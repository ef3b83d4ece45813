"""``sweep.console``: the progress line and the end-of-sweep table, from real ``SweepStats``."""

from __future__ import annotations

import io

from sweep.console import COMPILING, INTERVALS, Console, Live, progress_line, summary_text
from sweep.driver import SweepStats
from sweep.tracking import TrialRecord


def _cells(n: int) -> tuple[list[str], dict[str, list[str]]]:
    cells = [f"env_id=MountainCar-v0,hashing=standard,m={m},alpha=0.5" for m in range(1, n + 1)]
    return cells, {c: [f"{c},trial=0", f"{c},trial=1"] for c in cells}


def test_progress_says_the_workers_start_and_compile_until_the_first_step():
    st = SweepStats("s", total=4)
    assert COMPILING in progress_line(st, Live(running=2), steps_done=0, elapsed=30.0)
    line = progress_line(st, Live(running=2, steps=1000, fraction=0.5), steps_done=0, elapsed=30.0)
    assert COMPILING not in line and "0/4 done | 2 running" in line
    st.completed = 1
    assert COMPILING not in progress_line(st, Live(), steps_done=0, elapsed=30.0)


def test_an_interrupted_summary_leaves_out_the_cells_with_no_result():
    """128 cells of which one ran: the table has one row, and the totals stay on screen."""
    cells, keys = _cells(128)
    st = SweepStats("s", total=256, interrupted=True, completed=1)
    st.records[keys[cells[3]][0]] = TrialRecord(keys[cells[3]][0], "completed", metrics={"final_score": -200.0})
    text = summary_text(st, cells, keys, ["resume:  sweep run s.yaml"])
    lines = text.splitlines()
    assert len(lines) == 2 + 1 + 4  # header, rule, one row; the legend, the note, the totals, the hint
    assert lines[2].split()[:5] == ["MountainCar-v0", "standard", "4", "0.5", "1/2"]
    assert lines[3] == INTERVALS
    assert lines[4] == "(127 of 128 cells not shown: no result yet, or beyond the first 40)"
    assert lines[5].startswith("interrupted: 1/256 trials FINISHED")
    assert lines[6] == "resume:  sweep run s.yaml"


def test_a_long_complete_summary_is_cut_at_forty_rows():
    cells, keys = _cells(50)
    st = SweepStats("s", total=100, completed=100)
    for c in cells:
        for k in keys[c]:
            st.records[k] = TrialRecord(k, "completed", metrics={"final_score": -150.0, "eval_return_mean": -140.0})
    lines = summary_text(st, cells, keys, []).splitlines()
    assert len(lines) == 2 + 40 + 3
    assert "-150.0 [-150.0, -150.0]" in lines[2] and "2/2" in lines[2]
    assert lines[-2] == "(10 of 50 cells not shown: no result yet, or beyond the first 40)"


def test_a_log_gets_a_line_per_interval_and_a_terminal_a_redraw():
    out = io.StringIO()
    console = Console(out)
    console.draw(lambda: "bar 1")
    console.draw(lambda: "bar 2")  # within 10 s of the last: not drawn
    console.print("a message")
    console.draw(lambda: "bar 3", final=True)
    assert out.getvalue() == "bar 1\na message\nbar 3\n"


def test_the_summary_intervals_stay_within_the_values_range_and_are_the_reports_bootstrap():
    """Issue 23: three trials capped at -5,000 and one at -150 printed "-2057.1 ± 6226.4", a Student-t
    interval reaching +4,169 for a return that is never above 0.  The table shows the report's
    percentile bootstrap (``sweep.stats.bootstrap_ci``), which lies within the trials' own range."""
    from sweep.stats import bootstrap_ci

    cell = "env_id=MountainCar-v0,hashing=standard,m=50,alpha=0.5"
    keys = {cell: [f"{cell},trial={i}" for i in range(4)]}
    scores = [-5000.0, -5000.0, -5000.0, -150.0]
    st = SweepStats("s", total=4, completed=4)
    for k, score in zip(keys[cell], scores, strict=True):
        st.records[k] = TrialRecord(k, "completed", metrics={"final_score": score, "eval_return_mean": score})
    row = summary_text(st, [cell], keys, []).splitlines()[2]
    mean, low, high, _ = bootstrap_ci(scores)
    shown = f"{mean:.1f} [{low:.1f}, {high:.1f}]"
    assert row.count(shown) == 2, row  # final_score and eval_return
    assert -5000.0 <= low < mean < high <= -150.0
    assert "±" not in row


def test_training_share_is_the_nearer_end_episodes_or_the_step_budget():
    """Training ends at its episodes or its step budget, whichever comes first; the share is the larger."""
    from trials.episodes import training_share

    assert training_share(50, 200, 10, -1) == 0.25  # no budget: episodes alone
    assert training_share(12, 10_000, 150_000, 200_000) == 0.75  # Atari: 1M frames, 10,000 episodes at most
    assert training_share(100, 200, 10, 1_000) == 0.5
    assert training_share(3, 3, 500, 400) == 1.0 and training_share(0, 0, 0, -1) == 0.0
