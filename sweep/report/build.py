"""``make_report``: every analysis that applies to a sweep's runs, written to a directory and logged
on the sweep's parent run."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from envs.ale_protocols import is_atari
from sweep.report.atari import (
    alpha_from_label,
    atari_alpha_selection,
    game_name,
    normalized_scores,
    plot_alpha_selection,
    plot_score_distribution,
    score_distribution,
    welch_counts,
)
from sweep.report.carried import CURVE_COLUMNS, CURVES_FILE, CarriedError, is_carried, merge_runs
from sweep.report.classic import (
    FIGURE2_ENVS,
    figure2_comparison,
    figure2_divergence,
    figure2_performance,
    plot_divergence,
    plot_performance,
)
from sweep.report.learning import (
    RANDOM_EPISODES,
    episode_frames,
    learning_curves,
    learning_vs_random,
    plot_learning_curves,
)
from sweep.report.random_play import RANDOM_PLAY_FILE, random_play
from sweep.report.sensitivity import alpha_sensitivity, plot_alpha_sensitivity, plot_value_estimates, value_estimates
from sweep.report.summary import best_alpha, load_runs, plot_final_score, pooled_settings, summarize, trial_values
from sweep.tracking import TAG_KEY, Tracking, TrackingError

__all__ = ["Report", "make_report"]


@dataclass
class Report:
    """What ``make_report`` wrote: the tables (empty where an analysis does not apply) and the files."""

    name: str
    table: pd.DataFrame
    best: pd.DataFrame
    files: list[Path]
    parent_run_id: str | None
    performance: pd.DataFrame = field(default_factory=pd.DataFrame)
    comparison: pd.DataFrame = field(default_factory=pd.DataFrame)
    divergence: pd.DataFrame = field(default_factory=pd.DataFrame)
    performance_at_cap: pd.DataFrame = field(default_factory=pd.DataFrame)
    comparison_at_cap: pd.DataFrame = field(default_factory=pd.DataFrame)
    performance_out_of_range: pd.DataFrame = field(default_factory=pd.DataFrame)
    comparison_out_of_range: pd.DataFrame = field(default_factory=pd.DataFrame)
    sensitivity: pd.DataFrame = field(default_factory=pd.DataFrame)
    values: pd.DataFrame = field(default_factory=pd.DataFrame)
    scores: pd.DataFrame = field(default_factory=pd.DataFrame)
    alpha_selection: pd.DataFrame = field(default_factory=pd.DataFrame)
    welch: pd.DataFrame = field(default_factory=pd.DataFrame)
    welch_games: pd.DataFrame = field(default_factory=pd.DataFrame)
    learning: pd.DataFrame = field(default_factory=pd.DataFrame)
    against_random: pd.DataFrame = field(default_factory=pd.DataFrame)
    notes: list[str] = field(default_factory=list)
    figures: bool = True  # False: the tables only (``sweep report --no-figures``)

    def draw(self, plot: Callable[..., Path | list[Path]], *args: Any) -> None:
        """Draw one figure (or a figure per environment, as ``plot_final_score`` does) into ``files``,
        unless the report was asked for its tables only."""
        if self.figures:
            drawn = plot(*args)
            self.files += drawn if isinstance(drawn, list) else [drawn]


def make_report(
    name: str,
    uri: str | None,
    out_dir: str | Path,
    diverged_at_cap: bool = False,
    include_incomplete: bool = False,
    random_episodes: int = RANDOM_EPISODES,
    carried: pd.DataFrame | None = None,
    planned: int | None = None,
    carried_curves: pd.DataFrame | None = None,
    figures: bool = True,
    kept_dir: str | Path | None = None,
    alphas: dict[tuple[str, int], float] | None = None,
    alphas_source: str = "",
) -> Report:
    """Write the report of sweep ``name`` to ``out_dir`` and log every file on its parent run (``report/``).

    Always: ``summary.csv``, ``best_alpha.csv``, ``trials.csv`` and ``final_score_vs_m-ENV.png``.  For Mountain Car
    and Acrobot runs (Sec. 4.2.1, Figure 2): ``performance_vs_m.csv``, ``performance_vs_m.png``,
    ``comparison.csv``, ``divergence_vs_m.csv`` and ``divergence_vs_m.png``.  For ``ALE/...`` runs
    (Sec. 4.2.2, Figure 3): ``normalized_scores.csv``,
    ``score_distribution.csv``, ``score_distribution.png``, ``welch.csv`` and ``welch_games.csv``,
    plus ``alpha_selection.csv`` / ``.png`` when a (hashing, m) was run at several alphas; the cross-game
    analysis then uses the selected alpha of each (hashing, m).  Atari runs also get, at every alpha
    (``sweep.report.learning``): ``learning_curves.csv`` / ``.png`` and ``learning_vs_random.csv``, against
    ``random_episodes`` episodes of random play per game (0: no random play, and no test against it),
    kept in ``random_play.csv`` and reused from a previous report's when drawn alike
    (``sweep.report.random_play``): the one in ``kept_dir`` (``sweep report``'s --out, where the report
    is drawn elsewhere and moved), or else in ``out_dir``.

    ``diverged_at_cap`` adds Figure 2 under ``AT_CAP_RULE`` (every alpha admissible, a diverged
    trial scored at the episode cap), beside the paper's and under other names:
    ``performance_vs_m_diverged_at_cap.csv`` / ``.png`` and ``comparison_diverged_at_cap.csv``.

    Figure 2 runs that logged their value estimates (``q_min``, ``q_max``, ``q_start``) also get, always:
    Figure 2 under ``RANGE_RULE`` (a trial whose values left the possible range counts as diverged),
    ``performance_vs_m_out_of_range.csv`` / ``.png`` and ``comparison_out_of_range.csv``; and
    ``value_estimates.csv`` / ``.png`` (``sweep.report.sensitivity``).  With more than one alpha:
    ``performance_vs_alpha.csv`` / ``.png``, the sensitivity to alpha at every m.

    Figure 2 leaves out a cell (env, hashing, m, alpha) that holds fewer FINISHED trials than the sweep file
    asks for (its ``trials``, read from the ``sweep.yaml`` on the parent run), and says so in a note and in
    the figures' titles, unless ``include_incomplete``; trials.csv and summary.csv keep every trial.

    ``carried``: trial runs read from committed trials.csv files (``sweep.report.carried``), reported
    with the store's; the store may then hold none of the sweep (``uri`` None: no store at all).
    ``planned``: the trials per cell, when the caller has the sweep file (else read from the parent run).
    ``carried_curves``: the episodes of carried Atari trials (``sweep.report.carried.carried_curves``).
    ``figures`` False writes and logs every CSV above and none of the figures (a large sweep's report then
    takes seconds instead of a minute of drawing).
    ``alphas``: the alpha per (hashing, m) of the Atari cross-game analysis (``atari.alpha_pairing``, from
    ``alphas_source``), instead of a selection on these trials; written to ``alpha_pairing.csv``, and the
    files are logged under ``report/alpha-from-paper`` or ``report/alpha-from-file``, so that they do not
    replace the default report's.
    """
    runs, exp = _trial_runs(uri, name, carried)
    table = summarize(runs)
    if table.empty:
        raise TrackingError(f"sweep {name!r} has no trial runs in {uri}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    trials = trial_values(runs)
    best = best_alpha(table, trials)
    # trials.csv: every FINISHED trial's numbers and seeds, so that the report's statistics can be
    # recomputed from this file alone, without the store (which a paper-scale run keeps outside the checkout).
    files = _write_csvs(
        out,
        {
            "summary.csv": table,
            "best_alpha.csv": best,
            "trials.csv": trials.drop(columns=["env_kwargs"]).sort_values(["env_id", "hashing", "m", "alpha", "trial"]),
        },
    )
    rep = Report(name, table, best, files, None, figures=figures)
    if not best.empty:
        rep.draw(plot_final_score, best, trials, out, name)
    env_ids = runs.get("params.env_id", pd.Series(dtype=object)).astype(str)
    tracking = Tracking(uri) if uri is not None else None
    rep.parent_run_id = tracking.find_parent(exp) if tracking is not None and exp is not None else None
    if carried is not None and not carried.empty:
        in_store = len(trials) - int(is_carried(runs[runs["status"] == "FINISHED"]).sum())
        rep.notes.append(
            f"{len(trials)} FINISHED trials: {in_store} from the store, {len(trials) - in_store} from --trials-csv"
        )
    if planned is None:
        planned = _planned_trials(rep.parent_run_id)
    if trials["env_id"].isin(FIGURE2_ENVS).any():
        _figure2_outputs(rep, runs, env_ids, trials, out, diverged_at_cap, include_incomplete, planned)
    atari = trials[trials["env_id"].map(is_atari)]
    if not atari.empty:
        _atari_outputs(rep, runs, env_ids, atari, out, alphas, alphas_source)
        kept = Path(kept_dir) if kept_dir is not None else out
        _atari_learning(rep, runs, atari, out, kept, tracking, random_episodes, carried_curves)
    if rep.parent_run_id is not None:
        where = "report" if alphas is None else f"report/{alpha_from_label(alphas_source)}"
        for f in files:
            tracking.log_artifact(rep.parent_run_id, str(f), where)
    return rep


def _trial_runs(uri: str | None, name: str, carried: pd.DataFrame | None) -> tuple[pd.DataFrame, str | None]:
    """The store's trial runs of ``name`` with the carried ones merged in (``merge_runs``), in the order of
    their trial keys; with carried runs, a store that holds none of the sweep (or no store, ``uri`` None)
    is not an error."""
    if carried is None or carried.empty:
        runs, exp = load_runs(uri, name)
    elif uri is None:
        runs, exp = carried, None
    else:
        try:
            runs, exp = load_runs(uri, name)
            runs = merge_runs(runs, carried)
        except CarriedError:
            raise  # the files disagree with the store: not a store without the sweep
        except TrackingError:
            runs, exp = carried, None
    return _in_key_order(runs), exp


def _in_key_order(runs: pd.DataFrame) -> pd.DataFrame:
    """``runs`` sorted by trial key and start time.  A store returns runs in the order they finished, which
    parallel workers change; a float sum over a group rounds by its order, so a report that did not sort
    would differ in the last digit from one sitting to the next, or from the same trials carried in."""
    if runs.empty or f"tags.{TAG_KEY}" not in runs:
        return runs
    order = [f"tags.{TAG_KEY}"] + (["start_time"] if "start_time" in runs else [])
    return runs.sort_values(order, kind="stable").reset_index(drop=True)


def _write_csvs(out: Path, frames: dict[str, pd.DataFrame]) -> list[Path]:
    """Each table to ``out / name`` (no index); the paths, in order."""
    paths = []
    for f, df in frames.items():
        df.to_csv(out / f, index=False)
        paths.append(out / f)
    return paths


def _figure2_outputs(
    rep: Report,
    runs: pd.DataFrame,
    env_ids: pd.Series,
    trials: pd.DataFrame,
    out: Path,
    diverged_at_cap: bool,
    include_incomplete: bool,
    planned: int | None,
) -> None:
    """Figure 2 (Mountain Car, Acrobot) under the paper's rule, and the other readings that apply."""
    files, title = rep.files, rep.name
    if not include_incomplete:
        trials, left_out, planned = _complete_cells(trials, planned)
        if left_out:
            rep.notes.append(
                f"Figure 2 leaves out {left_out} cell(s) with fewer than {planned} FINISHED trials "
                "(--include-incomplete draws them)"
            )
            title = f"{rep.name} ({left_out} incomplete cells left out: fewer than {planned} trials)"
        if not trials["env_id"].isin(FIGURE2_ENVS).any():  # a sweep part way through: no cell is complete yet
            rep.notes.append("Figure 2 is not drawn: no cell is complete yet")
            return
    pooled = pooled_settings(runs, env_ids.isin(FIGURE2_ENVS))
    if pooled:
        rep.notes.append(f"Figure 2 pools runs whose {', '.join(pooled)} differ")
    rep.performance = figure2_performance(trials)
    rep.comparison = figure2_comparison(trials, rep.performance)
    rep.divergence = figure2_divergence(trials)
    files += _write_csvs(
        out,
        {
            "performance_vs_m.csv": rep.performance,
            "comparison.csv": rep.comparison,
            "divergence_vs_m.csv": rep.divergence,
        },
    )
    rep.draw(plot_performance, rep.performance, trials, out / "performance_vs_m.png", title)
    rep.draw(plot_divergence, rep.divergence, out / "divergence_vs_m.png", title)
    if diverged_at_cap:
        levels = dict(zip(rep.performance["env_id"], rep.performance["random_agent_steps"], strict=True))
        rep.performance_at_cap = figure2_performance(trials, levels, at_cap=True)
        rep.comparison_at_cap = figure2_comparison(trials, rep.performance_at_cap)
        files += _write_csvs(
            out,
            {
                "performance_vs_m_diverged_at_cap.csv": rep.performance_at_cap,
                "comparison_diverged_at_cap.csv": rep.comparison_at_cap,
            },
        )
        png = out / "performance_vs_m_diverged_at_cap.png"
        rep.draw(plot_performance, rep.performance_at_cap, trials, png, title)
    _value_readings(rep, trials, out, title)
    for r in rep.performance[rep.performance["note"] != ""].itertuples():
        rep.notes.append(f"Figure 2, {r.env_id}, {r.hashing}, m={r.m}: no point, {r.note} (alphas {r.alphas})")


def _atari_outputs(
    rep: Report,
    runs: pd.DataFrame,
    env_ids: pd.Series,
    atari: pd.DataFrame,
    out: Path,
    alphas: dict[tuple[str, int], float] | None = None,
    alphas_source: str = "",
) -> None:
    """Figure 3 and the Welch counts (Sec. 4.2.2): at the given alpha of each (hashing, m) (``alphas``), or
    else at each (hashing, m)'s selected alpha when several ran."""
    files = rep.files
    pooled = pooled_settings(runs, env_ids.map(is_atari))
    if pooled:
        rep.notes.append(f"the Atari analysis pools runs whose {', '.join(pooled)} differ")
    if alphas is not None:
        atari = _paired(rep, atari, out, alphas, alphas_source)
        if atari.empty:
            return
    scores = normalized_scores(atari)
    if alphas is None and scores.groupby(["game", "hashing", "m"])["alpha"].nunique().max() > 1:
        rep.alpha_selection = atari_alpha_selection(scores)
        files += _write_csvs(out, {"alpha_selection.csv": rep.alpha_selection})
        rep.draw(
            plot_alpha_selection, rep.alpha_selection, scores["game"].nunique(), out / "alpha_selection.png", rep.name
        )
        chosen = rep.alpha_selection[rep.alpha_selection["selected"]][["hashing", "m", "alpha"]]
        # Right for an alpha sweep, optimistic for a comparison: the alpha is chosen on the trials it is judged on.
        rep.notes.append(
            "Atari: alpha selected on these same trials (alpha_selection.csv); to judge the methods at alphas "
            "chosen elsewhere, pass --alpha-from paper or an alpha sweep's alpha_selection.csv"
        )
        for h, m in set(map(tuple, rep.alpha_selection[["hashing", "m"]].to_numpy())) - set(
            map(tuple, chosen[["hashing", "m"]].to_numpy())
        ):
            rep.notes.append(f"Atari, {h}, m={m}: every alpha diverged on some game; left out")
        atari = atari.merge(chosen, on=["hashing", "m", "alpha"])
        scores = normalized_scores(atari)
    rep.scores = scores
    rep.welch, rep.welch_games = welch_counts(atari)
    files += _write_csvs(
        out,
        {
            "normalized_scores.csv": scores,
            "score_distribution.csv": score_distribution(scores),
            "welch.csv": rep.welch,
            "welch_games.csv": rep.welch_games,
        },
    )
    fine = score_distribution(scores, np.linspace(0.0, 1.0, 1001))  # the figure's steps within 0.001 of z
    rep.draw(plot_score_distribution, fine, scores["game"].nunique(), out / "score_distribution.png", rep.name)


def _paired(
    rep: Report, atari: pd.DataFrame, out: Path, alphas: dict[tuple[str, int], float], source: str
) -> pd.DataFrame:
    """The Atari trials at the given alpha of each (hashing, m); ``alpha_pairing.csv`` says what was used."""
    rows = []
    ran = atari.groupby(["hashing", "m"])["alpha"].apply(set).to_dict()
    for (h, m), tried in sorted(ran.items()):
        a = alphas.get((h, int(m)))
        if a is None:
            rep.notes.append(f"Atari, {h}, m={m}: --alpha-from {source} gives no alpha; left out")
        elif a not in tried:
            rep.notes.append(f"Atari, {h}, m={m}: alpha {a:g} (--alpha-from {source}) was not run; left out")
        else:
            trials = int(((atari["hashing"] == h) & (atari["m"] == m) & (atari["alpha"] == a)).sum())
            rows.append({"hashing": h, "m": int(m), "alpha": a, "source": source, "trials": trials})
    pairing = pd.DataFrame(rows, columns=["hashing", "m", "alpha", "source", "trials"])
    rep.files += _write_csvs(out, {"alpha_pairing.csv": pairing})
    if pairing.empty:
        rep.notes.append(f"Atari: no (hashing, m) was run at the alpha --alpha-from {source} gives; no Figure 3")
        return atari.iloc[0:0]
    return atari.merge(pairing[["hashing", "m", "alpha"]], on=["hashing", "m", "alpha"])


def _atari_learning(
    rep: Report,
    runs: pd.DataFrame,
    atari: pd.DataFrame,
    out: Path,
    kept: Path,
    tracking: Tracking | None,
    random_episodes: int,
    carried_curves: pd.DataFrame | None,
) -> None:
    """The learning curves and the test against random play, at every alpha, from each trial's episodes:
    its curve.csv in the store, or, for a trial carried from a trials.csv, the curves.csv.gz beside it.
    Writes curves.csv.gz (every episode of every trial drawn) so that a later report can carry them."""
    fin = runs[(runs["status"] == "FINISHED") & runs["params.env_id"].astype(str).map(is_atari)]
    carried = set(fin.loc[is_carried(fin), f"tags.{TAG_KEY}"])
    have = set() if carried_curves is None or carried_curves.empty else set(carried_curves["key"])
    lacking = carried - have
    if lacking:
        rep.notes.append(
            f"the Atari learning curves leave out {len(lacking)} trials from --trials-csv (no curves.csv.gz)"
        )
        atari = atari[~atari["key"].isin(lacking)]
        fin = fin[~fin[f"tags.{TAG_KEY}"].isin(lacking)]
    if atari.empty:
        return
    run_of = dict(zip(fin[f"tags.{TAG_KEY}"], fin["run_id"], strict=True))
    # Where each store run keeps its artifacts, for read_curve to read a local curve.csv in place.
    uri_of = dict(zip(fin[f"tags.{TAG_KEY}"], fin.get("artifact_uri", pd.Series(None, index=fin.index)), strict=True))
    frames_of = pd.to_numeric(fin.get("params.max_frames", pd.Series(dtype=object)), errors="coerce")
    protocols = set(fin.get("params.protocol", pd.Series(["paper"])).fillna("paper").astype(str))
    if len(protocols) > 1:
        rep.notes.append(f"the Atari learning curves pool runs of protocols {', '.join(sorted(protocols))}")
    protocol = sorted(protocols)[0]
    by_key = dict(tuple(carried_curves.groupby("key"))) if have else {}

    def episodes(key: str) -> pd.DataFrame:
        if key in carried:
            return by_key[key][list(CURVE_COLUMNS)].reset_index(drop=True)
        curve = tracking.read_curve(run_of[key], uri_of[key])
        return pd.DataFrame(curve).assign(key=key)[list(CURVE_COLUMNS)]

    parts = [
        episodes(t.key).assign(env_id=t.env_id, game=game_name(t.env_id), hashing=t.hashing, m=t.m, alpha=t.alpha)
        for t in atari.itertuples(index=False)
    ]
    raw = pd.concat(parts, ignore_index=True)
    curves = episode_frames(raw, protocol)
    max_frames = float(frames_of.max()) if frames_of.notna().any() else float(curves["frames"].max())
    rep.learning = learning_curves(curves, max_frames)
    files = {"learning_curves.csv": rep.learning, CURVES_FILE: raw[list(CURVE_COLUMNS)].sort_values(["key", "episode"])}
    random_scores: dict[str, np.ndarray] = {}
    if random_episodes > 0:
        games = list(atari["env_id"].unique())
        random_scores, files[RANDOM_PLAY_FILE], reused = random_play(games, random_episodes, protocol, kept)
        if reused:
            source = kept / RANDOM_PLAY_FILE
            rep.notes.append(f"random play reused for {len(reused)} of {len(games)} games from {source}")
    if random_scores:
        rep.against_random = learning_vs_random(
            curves, random_scores, trials=atari.assign(game=atari["env_id"].map(game_name))
        )
        files["learning_vs_random.csv"] = rep.against_random
    rep.files += _write_csvs(out, files)
    rep.draw(plot_learning_curves, rep.learning, random_scores, out / "learning_curves.png", rep.name)


def _value_readings(rep: Report, trials: pd.DataFrame, out: Path, name: str) -> None:
    """The Figure 2 files that read the value estimates and the alpha sweep (``make_report``'s docstring)."""
    fig2 = trials[trials["env_id"].isin(FIGURE2_ENVS)]
    if fig2["alpha"].nunique() > 1:
        rep.sensitivity = alpha_sensitivity(trials)
        rep.sensitivity.to_csv(out / "performance_vs_alpha.csv", index=False)
        rep.files.append(out / "performance_vs_alpha.csv")
        png = out / "performance_vs_alpha.png"
        rep.draw(plot_alpha_sensitivity, rep.sensitivity, rep.performance, png, name)
    if not (fig2["q_min"].notna().any() and fig2["q_start"].notna().any()):
        return  # runs recorded before the value estimates were logged
    if fig2["q_min"].isna().any():
        rep.notes.append("some Figure 2 runs have no value estimates: the out-of-range reading counts them as in range")
    levels = dict(zip(rep.performance["env_id"], rep.performance["random_agent_steps"], strict=True))
    rep.performance_out_of_range = figure2_performance(trials, levels, out_of_range=True)
    rep.comparison_out_of_range = figure2_comparison(trials, rep.performance_out_of_range)
    rep.values = value_estimates(trials)
    for f, df in (
        ("performance_vs_m_out_of_range.csv", rep.performance_out_of_range),
        ("comparison_out_of_range.csv", rep.comparison_out_of_range),
        ("value_estimates.csv", rep.values),
    ):
        df.to_csv(out / f, index=False)
        rep.files.append(out / f)
    png = out / "performance_vs_m_out_of_range.png"
    rep.draw(plot_performance, rep.performance_out_of_range, trials, png, name)
    rep.draw(plot_value_estimates, trials, out / "value_estimates.png", name)


def _planned_trials(parent_run_id: str | None) -> int | None:
    """The sweep file's ``trials`` (per cell), from the ``sweep.yaml`` its parent run holds; None if unknown."""
    if parent_run_id is None:
        return None
    import mlflow

    from sweep.spec import SpecError, parse_spec

    try:
        text = mlflow.artifacts.load_text(f"runs:/{parent_run_id}/sweep.yaml")
        return parse_spec(text).trials_per_cell
    except (OSError, SpecError, mlflow.exceptions.MlflowException):
        return None


def _complete_cells(trials: pd.DataFrame, planned: int | None) -> tuple[pd.DataFrame, int, int | None]:
    """``trials`` without the Figure 2 cells that hold fewer than ``planned`` trials; and how many cells went."""
    if planned is None:
        return trials, 0, None
    cell = ["env_id", "hashing", "m", "alpha"]
    fig2 = trials["env_id"].isin(FIGURE2_ENVS)
    counts = trials[fig2].groupby(cell)["key"].transform("size")
    short = pd.Series(False, index=trials.index)
    short[counts.index] = counts < planned
    left_out = int(trials[short].groupby(cell).ngroups) if short.any() else 0
    return trials[~short].reset_index(drop=True), left_out, planned
