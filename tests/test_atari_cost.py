"""``benchmarks.atari_cost``: the per-game cost of a long Atari sweep, predicted from a short one whose
trials are planted in a real SQLite MLflow store the way a sweep writes them."""

from __future__ import annotations

import csv
import shutil

import numpy as np
import pytest

from benchmarks.atari_cost import BACKTEST_HALF, TAIL, backtest_ratio, main, predicted_steps
from trials.config import TrialResult

SHORT = """\
name: atari-cost-short
seed: 3
env: {id: [ALE/Breakout-v5, ALE/Seaquest-v5]}
features: {kind: atari}
hashing: tug_of_war
m: 1000
alpha: 0.5
lambda: 0.0
gamma: 0.999
epsilon: 0.05
episodes: 300
max_frames: 1000000
trials: 2
"""

LONG = SHORT.replace("atari-cost-short", "atari-cost-long").replace("max_frames: 1000000\n", "").replace(
    "episodes: 300", "episodes: 1000"
).replace("trials: 2", "trials: 10")  # fmt: skip


def _lengths(game: str, trial: int) -> np.ndarray:
    """Episodes that get longer as the agent learns: 150 episodes, the last 100 of known mean length."""
    base = {"ALE/Breakout-v5": 200, "ALE/Seaquest-v5": 500}[game]
    return np.concatenate([np.full(50, base // 2), np.full(100, base + 10 * trial)]).astype(np.int64)


def test_more_episodes_run_at_the_last_episodes_length_and_a_frame_budget_stops_them():
    lengths = np.array([10, 10, 30, 30], dtype=float)
    assert predicted_steps(lengths, 3, None, False) == 50  # fewer episodes than ran: the first ones
    assert predicted_steps(lengths, 10, None, False) == 80 + 6 * lengths[-TAIL:].mean()
    assert predicted_steps(lengths, 10, 100.0, False) == 100  # max_frames / frame skip
    assert predicted_steps(lengths, 10, None, True) == 80  # a diverged trial stops where it stopped
    assert backtest_ratio(np.ones(2 * BACKTEST_HALF - 1)) is None  # too short to halve
    assert backtest_ratio(np.arange(1.0, 21.0)) == (55 + 10 * 5.5) / 210  # first 10 of 20, at their mean


# Seaquest's trial 1 in _plant(..., early_divergence=True): diverged 77 steps into its first episode, at
# 100 steps per second (the others run at 1,000).
EARLY_STEPS, EARLY_SECONDS = 77, 0.77


def _plant(make_sweep_store, label: str, early_divergence: bool = False, text: str = SHORT, longer: int = 0,
           rate: float = 1000.0):  # fmt: skip
    """The short sweep's trials (``text``), finished in a new store as a sweep logs them, their episodes ``longer``
    steps longer than ``_lengths``'s, at ``rate`` agent steps a second; returns (uri, spec)."""
    uri, tr, spec, exp, parent = make_sweep_store(label, text)
    for t in spec.trials:
        lengths = _lengths(t.config.env_id, t.index) + longer
        outcome, steps, seconds = "completed", int(lengths.sum()), lengths.sum() / rate
        if early_divergence and t.config.env_id == "ALE/Seaquest-v5" and t.index == 1:
            lengths, outcome, steps, seconds = np.zeros(0, dtype=np.int64), "diverged", EARLY_STEPS, EARLY_SECONDS
        result = TrialResult(
            config=t.config, outcome=outcome, episode_returns=np.ones(lengths.size), episode_lengths=lengths,
            eval_returns=np.zeros(0), eval_lengths=np.zeros(0, dtype=np.int64), steps=steps,
            seconds=seconds, path="atari", n_features=569_856_000, extra={"frames": 5 * steps},
        )  # fmt: skip
        run_id = tr.start_trial(exp, parent, spec.name, t, 1, spec.feature_kind)
        tr.finish_trial(run_id, spec.name, t, result, 1, spec.feature_kind, every=50)
    return uri, spec


def test_the_table_predicts_each_game_from_its_own_trials(make_sweep_store, tmp_path, capsys):
    uri, spec = _plant(make_sweep_store, "atari-cost")
    long = tmp_path / "long.yaml"
    long.write_text(LONG)
    out = tmp_path / "cost.csv"
    assert main([str(long), "--from", spec.name, "--tracking-uri", uri, "--out", str(out)]) == 0
    rows = {r["game"]: r for r in csv.DictReader(out.open())}
    total = 0.0
    for game in ("ALE/Breakout-v5", "ALE/Seaquest-v5"):
        each = [_lengths(game, i).sum() + (1000 - 150) * _lengths(game, i)[-TAIL:].mean() for i in range(2)]
        assert float(rows[game]["predicted_steps_per_trial"]) == pytest.approx(np.mean(each), rel=1e-3)
        assert rows[game]["trials"] == "10" and rows[game]["agent_steps_per_second"] == "1000"
        assert float(rows[game]["frames_per_episode"]) == pytest.approx(
            5 * np.mean([_lengths(game, i)[-TAIL:].mean() for i in range(2)]), abs=0.5
        )
        total += 10 * np.mean(each) / 1000 / 3600
        # The back-test: each trial's first 75 episodes (50 short, 25 long) predict all 150 by the same rule.
        ratios = []
        for i in range(2):
            whole = _lengths(game, i)
            first = whole[:75]
            ratios.append((first.sum() + 75 * first.mean()) / whole.sum())
        assert rows[game]["backtest_trials"] == "2"
        assert float(rows[game]["backtest_ratio_mean"]) == pytest.approx(np.mean(ratios), abs=5e-4)
        assert float(rows[game]["backtest_ratio_min"]) == pytest.approx(min(ratios), abs=5e-4)
        assert float(rows[game]["backtest_ratio_max"]) == pytest.approx(max(ratios), abs=5e-4)
        assert max(ratios) < 1  # longer episodes as the agent learns: the first half predicts too few steps
    printed = capsys.readouterr().out
    assert f"total: {total:,.1f} core-hours" in printed
    assert "on    64 cores:" in printed and "on  1024 cores:" in printed
    assert "extrapolation" not in printed  # every game of the long sweep has its prediction
    # A long sweep with a game the short one never ran: no row for it, and the total over all 3 games only as
    # an extrapolation at the 2 predicted games' mean.
    three = tmp_path / "three.yaml"
    three.write_text(LONG.replace("ALE/Seaquest-v5]", "ALE/Seaquest-v5, ALE/Pong-v5]"))
    assert main([str(three), "--from", spec.name, "--tracking-uri", uri]) == 0
    printed = capsys.readouterr().out
    assert "(1 game has no prediction)" in printed
    assert (
        f"extrapolation, not a prediction: at the 2 predicted games' mean of {total / 2:,.1f} core-hours a game, "
        f"all 3 games would take {3 * total / 2:,.0f} core-hours"
    ) in printed


def test_a_sweep_that_is_not_atari_is_refused(tmp_path, capsys):
    f = tmp_path / "mc.yaml"
    f.write_text("name: mc\nenv: {id: MountainCar-v0}\nhashing: standard\nm: 50\nalpha: 0.5\n")
    assert main([str(f), "--from", "x", "--tracking-uri", f"sqlite:///{tmp_path / 'm.db'}"]) == 2
    assert "is not an Atari sweep" in capsys.readouterr().err


def test_trials_carried_from_a_committed_report_give_the_stores_table(
    make_sweep_store, _mlflow_template, tmp_path, capsys
):
    """A short sweep whose store is gone: its committed trials.csv (with each trial's seconds) and curves.csv.gz
    give the same table as the store.  A trials.csv older than its seconds column gives no speed."""
    import pandas as pd

    from sweep.report.build import make_report

    uri, spec = _plant(make_sweep_store, "atari-cost-carried")
    short_file = tmp_path / "short.yaml"
    short_file.write_text(SHORT)
    long = tmp_path / "long.yaml"
    long.write_text(LONG)
    report = tmp_path / "report"
    make_report(spec.name, uri, report, random_episodes=0, figures=False)
    assert (report / "curves.csv.gz").is_file()
    from_store, carried = tmp_path / "store.csv", tmp_path / "carried.csv"
    assert main([str(long), "--from", spec.name, "--tracking-uri", uri, "--out", str(from_store)]) == 0
    shutil.copy(_mlflow_template, tmp_path / "empty.db")  # a store with none of the trials: a new machine's
    empty = f"sqlite:///{tmp_path / 'empty.db'}"
    argv = [str(long), "--from", str(short_file), "--trials-csv", str(report / "trials.csv")]
    assert main([*argv, "--tracking-uri", empty, "--out", str(carried)]) == 0
    assert carried.read_text() == from_store.read_text()
    # The store and the file together: the store's runs of the same keys are used, each trial once.
    both = tmp_path / "both.csv"
    assert main([*argv, "--tracking-uri", uri, "--out", str(both)]) == 0
    assert both.read_text() == from_store.read_text()
    # A trials.csv written before the seconds column: the same episodes, outcomes and frames, no speed.
    pd.read_csv(report / "trials.csv", dtype=str).drop(columns=["seconds"]).to_csv(report / "old.csv", index=False)
    old = tmp_path / "old.csv"
    capsys.readouterr()
    assert main([*argv[:3], "--trials-csv", str(report / "old.csv"), "--tracking-uri", empty, "--out", str(old)]) == 0
    a = {r["game"]: r for r in csv.DictReader(from_store.open())}
    b = {r["game"]: r for r in csv.DictReader(old.open())}
    assert a.keys() == b.keys() == {"ALE/Breakout-v5", "ALE/Seaquest-v5"}
    for game in a:
        for column in ("short_trials", "diverged_fraction", "frames_per_episode", "predicted_steps_per_trial"):
            assert a[game][column] == b[game][column], (game, column)
        assert (a[game]["timed_trials"], b[game]["timed_trials"]) == ("2", "0")
        assert b[game]["agent_steps_per_second"] == b[game]["predicted_core_hours"] == ""
    assert "2 games have no timed trial" in capsys.readouterr().out
    # A trial whose committed numbers disagree with the store's run of it is refused, as sweep report refuses it.
    edited = pd.read_csv(report / "trials.csv", dtype=str)
    edited.loc[0, "steps"] = str(int(edited.loc[0, "steps"]) + 1)
    edited.to_csv(report / "edited.csv", index=False)
    capsys.readouterr()
    assert main([*argv[:3], "--trials-csv", str(report / "edited.csv"), "--tracking-uri", uri]) == 2
    assert "recorded twice with different steps" in capsys.readouterr().err
    # With --trials-csv, --from must be the file that validates the rows.
    assert main([*argv[:2], spec.name, *argv[3:], "--tracking-uri", empty]) == 2
    assert "give the short sweep's file" in capsys.readouterr().err


def test_a_trial_that_diverged_before_its_first_episode_ended_counts_at_the_steps_it_took(
    make_sweep_store, _mlflow_template, tmp_path
):
    """Such a trial has no episode in curves.csv.gz; it was left out of the carried table, which made
    Seaquest's diverged fraction 4 of 52 instead of 12 of 60.  The rate is steps over seconds, summed."""
    from sweep.report.build import make_report

    uri, spec = _plant(make_sweep_store, "atari-cost-early", early_divergence=True)
    (tmp_path / "short.yaml").write_text(SHORT)
    (tmp_path / "long.yaml").write_text(LONG)
    make_report(spec.name, uri, tmp_path / "report", random_episodes=0, figures=False)
    shutil.copy(_mlflow_template, tmp_path / "empty.db")
    tables = {}
    for source, argv in {
        "store": ["--from", spec.name, "--tracking-uri", uri],
        "carried": ["--from", str(tmp_path / "short.yaml"), "--trials-csv", str(tmp_path / "report" / "trials.csv"),
                    "--tracking-uri", f"sqlite:///{tmp_path / 'empty.db'}"],
    }.items():  # fmt: skip
        out = tmp_path / f"{source}.csv"
        assert main([str(tmp_path / "long.yaml"), *argv, "--out", str(out)]) == 0
        tables[source] = {r["game"]: r for r in csv.DictReader(out.open())}
    assert tables["carried"] == tables["store"]
    row = tables["store"]["ALE/Seaquest-v5"]
    assert (row["short_trials"], row["diverged_fraction"]) == ("2", "0.500")
    kept = _lengths("ALE/Seaquest-v5", 0)
    each = [kept.sum() + (1000 - kept.size) * kept[-TAIL:].mean(), EARLY_STEPS]
    assert float(row["predicted_steps_per_trial"]) == pytest.approx(np.mean(each), rel=1e-3)
    rate = (kept.sum() + EARLY_STEPS) / (kept.sum() / 1000.0 + EARLY_SECONDS)  # not (1000 + 100) / 2
    assert row["agent_steps_per_second"] == f"{rate:.0f}"
    assert float(row["frames_per_episode"]) == pytest.approx(5 * kept[-TAIL:].mean(), abs=0.5)


def test_two_short_sweeps_of_the_same_games_pool_their_trials_and_their_speed(
    make_sweep_store, _mlflow_template, tmp_path, capsys
):
    """The alpha sweep and the method comparison, both 1,000,000 frames a trial, each from its committed report: every
    trial of both stands for a long trial, and a game's speed is both sweeps' steps over their seconds."""
    from sweep.report.build import make_report

    second = SHORT.replace("atari-cost-short", "atari-cost-second").replace("seed: 3", "seed: 4")
    files, reports = [], []
    planted = (("atari-cost-pool-a", SHORT, 0, 1000.0), ("atari-cost-pool-b", second, 40, 500.0))
    for label, text, longer, rate in planted:
        uri, spec = _plant(make_sweep_store, label, text=text, longer=longer, rate=rate)
        files.append(tmp_path / f"{spec.name}.yaml")
        files[-1].write_text(text)
        reports.append(tmp_path / spec.name)
        make_report(spec.name, uri, reports[-1], random_episodes=0, figures=False)
    (tmp_path / "long.yaml").write_text(LONG)
    shutil.copy(_mlflow_template, tmp_path / "empty.db")  # a new machine's store: every trial from the files
    empty = f"sqlite:///{tmp_path / 'empty.db'}"
    out = tmp_path / "pooled.csv"
    # The trials.csv files in either order: each goes to the file whose trials it holds.
    argv = [str(tmp_path / "long.yaml"), "--from", str(files[0]), "--from", str(files[1]),
            "--trials-csv", str(reports[1] / "trials.csv"), "--trials-csv", str(reports[0] / "trials.csv")]  # fmt: skip
    assert main([*argv, "--tracking-uri", empty, "--out", str(out)]) == 0
    assert "predicted from atari-cost-short + atari-cost-second" in capsys.readouterr().out
    rows = {r["game"]: r for r in csv.DictReader(out.open())}
    for game in ("ALE/Breakout-v5", "ALE/Seaquest-v5"):
        lengths = [_lengths(game, i) + longer for longer in (0, 40) for i in range(2)]
        each = [x.sum() + (1000 - x.size) * x[-TAIL:].mean() for x in lengths]
        assert (rows[game]["short_trials"], rows[game]["timed_trials"]) == ("4", "4")
        assert float(rows[game]["predicted_steps_per_trial"]) == pytest.approx(np.mean(each), rel=1e-3)
        steps = sum(x.sum() for x in lengths)
        seconds = sum(x.sum() for x in lengths[:2]) / 1000.0 + sum(x.sum() for x in lengths[2:]) / 500.0
        assert rows[game]["agent_steps_per_second"] == f"{steps / seconds:.0f}"
    # A trials.csv of neither sweep is refused, named, before anything is printed.
    stranger = tmp_path / "stranger.yaml"
    stranger.write_text(SHORT.replace("atari-cost-short", "atari-cost-stranger").replace("m: 1000", "m: 7"))
    assert main([str(tmp_path / "long.yaml"), "--from", str(stranger), "--from", str(files[1]),
                 "--trials-csv", str(reports[0] / "trials.csv"), "--tracking-uri", empty]) == 2  # fmt: skip
    captured = capsys.readouterr()
    assert f"--trials-csv {reports[0] / 'trials.csv'}: not the trials of any --from file" in captured.err
    assert captured.out == ""
