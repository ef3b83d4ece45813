"""Figure 2's readings of the value estimates and its alpha sensitivity, on a real SQLite MLflow store with
planted trials: the out-of-range reading of "diverge", alphas at the grid's edge, performance against alpha
and the start values of stalled trials, each against an independent computation."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from sweep.report.build import make_report
from tests.planted import figure2_result
from trials.config import TrialResult

SWEEP = """\
name: values-test
seed: 11
env: {id: MountainCar-v0, max_episode_steps: 1000}
features: {kind: tiles, tilings: 10, bins: 9}
layout: shared
hashing: [standard, tug_of_war]
m: [50, 200]
alpha: [0.01, 0.1, 0.5]
episodes: 20
eval_episodes: 2
trials: 4
"""
CAP = 1000.0


def _plant(c, index: int) -> dict:
    """Evaluation steps, value range and start value of one trial, chosen so that each reading differs."""
    steps = {0.01: 400.0, 0.1: 300.0, 0.5: 200.0}[c.alpha] + 10.0 * index + (50.0 if c.hashing == "standard" else 0)
    low, high, start = -1.1 * steps, -1.0, -steps
    if c.hashing == "standard" and c.alpha == 0.5 and index == 1:
        low = -3.0 * CAP  # out of range: below -2 cap
    if c.hashing == "tug_of_war" and c.m == 50 and c.alpha == 0.5 and index == 2:
        high = 1.5 * CAP  # out of range: above +cap
    if c.hashing == "tug_of_war" and c.m == 50 and c.alpha == 0.1:
        steps, start = CAP, 20.0  # stalled at the cap with a start value near zero
    if c.hashing == "standard" and c.m == 200 and c.alpha == 0.01 and index == 0:
        steps, start = CAP, -5.0 * CAP  # stalled, its start value far below what any policy costs
    if c.hashing == "tug_of_war" and c.m == 50 and c.alpha == 0.1 and index == 3:
        steps, start = CAP, 4.0 * CAP  # stalled, its start value far above any policy's (all are <= 0)
    return dict(steps=steps, q_min=min(low, start), q_max=high, q_abs_max=max(abs(low), abs(high)), q_start=start)


@pytest.fixture(scope="module")
def planted_report(make_sweep_store, tmp_path_factory):
    uri, tr, spec, exp, parent = make_sweep_store("values-store", SWEEP)
    planted = []
    for t in spec.trials:
        c = t.config
        p = _plant(c, t.index)
        result = figure2_result(c, p["steps"], extra={k: p[k] for k in ("q_min", "q_max", "q_abs_max", "q_start")})
        run_id = tr.start_trial(exp, parent, spec.name, t, 1, spec.feature_kind)
        tr.finish_trial(run_id, spec.name, t, result, 1, spec.feature_kind)
        planted.append(dict(hashing=c.hashing, m=c.m, alpha=c.alpha, trial=t.index, **p))
    tr.end_parent(parent, "FINISHED", {})
    out = tmp_path_factory.mktemp("values-out")
    return make_report(spec.name, uri, out), out, pd.DataFrame(planted)


def _best(planted: pd.DataFrame, excluded) -> dict:
    """The paper's rule by hand: per (hashing, m), the lowest mean steps among alphas with no excluded trial."""
    best = {}
    for (h, m), g in planted.groupby(["hashing", "m"]):
        means = {a: x["steps"].mean() for a, x in g.groupby("alpha") if not x.apply(excluded, axis=1).any()}
        best[(h, m)] = min(means, key=lambda a: (means[a], a))
    return best


def test_out_of_range_reading_excludes_alphas_whose_values_left_the_possible_range(planted_report):
    rep, out, planted = planted_report
    paper = _best(planted, lambda r: False)
    in_range = _best(planted, lambda r: r["q_min"] < -2 * CAP or r["q_max"] > CAP)
    assert paper != in_range  # the planted values make the two readings differ
    for readings, expected in ((rep.performance, paper), (rep.performance_out_of_range, in_range)):
        got = {(r.hashing, r.m): r.alpha for r in readings.itertuples()}
        assert got == expected
    assert (out / "performance_vs_m_out_of_range.png").stat().st_size > 0
    assert set(rep.comparison_out_of_range["m"]) == {50, 200}


def test_selected_alpha_at_an_end_of_the_grid_is_marked(planted_report):
    rep, _, _ = planted_report
    for r in rep.performance.itertuples():
        expected = {0.01: "lowest", 0.5: "highest"}.get(r.alpha, "")
        assert r.alpha_edge == expected
    assert (rep.performance["alpha_edge"] == "highest").any()


def test_performance_against_alpha_is_every_cell_of_the_sweep(planted_report):
    rep, out, planted = planted_report
    s = rep.sensitivity.set_index(["hashing", "m", "alpha"])
    expected = planted.groupby(["hashing", "m", "alpha"])["steps"].mean()
    assert len(s) == len(expected) == 12
    np.testing.assert_allclose(s.loc[expected.index, "steps_mean"].to_numpy(), expected.to_numpy())
    flagged = planted.assign(bad=(planted["q_min"] < -2 * CAP) | (planted["q_max"] > CAP))
    np.testing.assert_array_equal(
        s.loc[expected.index, "out_of_range"].to_numpy(),
        flagged.groupby(["hashing", "m", "alpha"])["bad"].sum().to_numpy(),
    )
    csv = pd.read_csv(out / "performance_vs_alpha.csv")
    pd.testing.assert_frame_equal(csv, rep.sensitivity, check_dtype=False)


def test_value_estimates_count_stalled_trials_by_where_their_start_value_ended(planted_report):
    rep, _, planted = planted_report
    v = rep.values.set_index(["hashing", "m"])
    stalled = planted[planted["steps"] >= CAP]
    for h, m in planted.groupby(["hashing", "m"]).groups:
        s = stalled[(stalled["hashing"] == h) & (stalled["m"] == m)]
        assert v.loc[(h, m), "stalled"] == len(s)
        assert v.loc[(h, m), "stalled_near_zero"] == int((s["q_start"].abs() < 100).sum())
        assert v.loc[(h, m), "stalled_positive"] == int((s["q_start"] >= 100).sum())
        assert v.loc[(h, m), "stalled_below_cap"] == int((s["q_start"] < -CAP).sum())
    # +20 is near zero; +4 cap, once counted with it (the bound was one-sided), is counted apart
    assert v.loc[("tug_of_war", 50), ["stalled", "stalled_near_zero", "stalled_positive"]].tolist() == [4, 3, 1]
    assert v.loc[("standard", 200), "stalled_below_cap"] == 1


def test_a_cell_with_fewer_trials_than_the_file_asks_for_is_left_out_unless_asked(make_sweep_store, tmp_path):
    uri, tr, spec, exp, parent = make_sweep_store("values-incomplete", SWEEP.replace("name: values-test", "name: part"))
    short = ("tug_of_war", 200, 0.5)
    for t in spec.trials:
        c = t.config
        if (c.hashing, c.m, c.alpha) == short and t.index == 3:
            continue  # this cell holds 3 of its 4 trials, as in a sweep stopped part-way
        p = _plant(c, t.index)
        ev = np.full(c.eval_episodes, -p["steps"])
        result = TrialResult(c, "completed", np.full(c.episodes, -500.0), np.full(c.episodes, 500, dtype=np.int64),
                             ev, (-ev).astype(np.int64), 500 * c.episodes, 1.0, "compiled", 810)  # fmt: skip
        tr.finish_trial(
            tr.start_trial(exp, parent, spec.name, t, 1, spec.feature_kind), spec.name, t, result, 1, "tiles"
        )
    tr.end_parent(parent, "FINISHED", {})
    rep = make_report(spec.name, uri, tmp_path / "a", figures=False)
    assert any("leaves out 1 cell(s) with fewer than 4" in n for n in rep.notes)
    s = rep.sensitivity
    assert not ((s["hashing"] == "tug_of_war") & (s["m"] == 200) & (s["alpha"] == 0.5)).any()
    assert rep.performance.set_index(["hashing", "m"]).loc[("tug_of_war", 200), "alphas"] == "[0.01, 0.1]"
    everything = make_report(spec.name, uri, tmp_path / "b", include_incomplete=True, figures=False)
    assert everything.performance.set_index(["hashing", "m"]).loc[("tug_of_war", 200), "alphas"] == "[0.01, 0.1, 0.5]"
    assert len(pd.read_csv(tmp_path / "a" / "trials.csv")) == len(spec.trials) - 1  # trials.csv keeps every trial


def test_the_alpha_figure_plots_what_its_csv_holds(planted_report, tmp_path, monkeypatch):
    """The figure's own line data, read back from the drawn axes, against performance_vs_alpha.csv: one line
    per (m, method), through every alpha of the cell, at the CSV's steps_mean."""
    import matplotlib.pyplot as plt

    from sweep.report import style
    from sweep.report.sensitivity import plot_alpha_sensitivity

    rep, out, _ = planted_report
    csv = pd.read_csv(out / "performance_vs_alpha.csv")
    kept: list = []
    close = plt.close
    monkeypatch.setattr(plt, "close", kept.append)  # keep the figure open to read it back
    plot_alpha_sensitivity(rep.sensitivity, rep.performance, tmp_path / "alpha.png", "values-test")
    (fig,) = kept
    labels = {style.method_label(h): h for h in csv["hashing"].unique()}
    drawn = 0
    for ax, m in zip([a for a in fig.axes if a.get_visible()], sorted(csv["m"].unique()), strict=True):
        for line in ax.get_lines():
            if line.get_label() not in labels:
                continue  # the markers and the selection rings are unlabelled
            want = csv[(csv["m"] == m) & (csv["hashing"] == labels[line.get_label()])].sort_values("alpha")
            np.testing.assert_array_equal(line.get_xdata(), want["alpha"].to_numpy())
            np.testing.assert_allclose(line.get_ydata(), want["steps_mean"].to_numpy(), rtol=1e-12)
            drawn += 1
    close(fig)
    assert drawn == csv.groupby(["m", "hashing"]).ngroups == 4


def test_edge_notes_name_each_selected_alpha_at_an_end_and_nothing_else(capsys):
    from sweep.report_cmd import _edge_notes

    rows = pd.DataFrame(
        {
            "env_id": ["MountainCar-v0"] * 3,
            "hashing": ["standard", "tug_of_war", "standard"],
            "m": [50, 50, 200],
            "alpha": [0.01, 0.5, 0.1],
            "alpha_edge": ["lowest", "highest", ""],
        }
    )
    _edge_notes(rows, lambda r: r.env_id)
    _edge_notes(rows.iloc[:0], lambda r: "Atari")
    assert capsys.readouterr().out.splitlines() == [
        "note: MountainCar-v0, standard, m=50: the selected alpha 0.01 is the lowest run",
        "note: MountainCar-v0, tug_of_war, m=50: the selected alpha 0.5 is the highest run",
    ]
