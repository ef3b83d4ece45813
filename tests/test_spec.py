"""Sweep files: expansion, trial keys and seeds, and refusal of bad files before anything starts."""

from __future__ import annotations

import csv
import dataclasses
import os
import re
import textwrap
from pathlib import Path

import pytest

from sweep.report.atari import PAPER_ALPHAS
from sweep.spec import SpecError, load_spec, parse_spec

REPO = Path(__file__).resolve().parents[1]

MINIMAL = textwrap.dedent(
    """\
    name: mc-quick                # the MLflow experiment name, and the sweep's identity
    seed: 0
    env: {id: MountainCar-v0, max_episode_steps: 5000}
    features: {kind: tiles, tilings: 10, bins: 9}
    hashing: [standard, tug_of_war]
    m: [50, 200]
    alpha: 0.5
    lambda: 0.9
    gamma: 1.0
    epsilon: 0.0
    episodes: 200
    eval_episodes: 20
    trials: 2
    """
)


def test_minimal_file_expands_to_the_grid_times_trials():
    spec = parse_spec(MINIMAL)
    assert spec.name == "mc-quick"
    assert len(spec.trials) == 2 * 2 * 2
    assert len(spec.cells) == 4
    first = spec.trials[0]
    assert first.key == "env_id=MountainCar-v0,hashing=standard,m=50,alpha=0.5,trial=0"
    assert first.cell == "env_id=MountainCar-v0,hashing=standard,m=50,alpha=0.5"
    c = first.config
    assert (c.env_id, c.hashing, c.m, c.alpha, c.lambda_, c.gamma, c.epsilon) == (
        "MountainCar-v0",
        "standard",
        50,
        0.5,
        0.9,
        1.0,
        0.0,
    )
    assert (c.tilings, c.bins, c.episodes, c.eval_episodes, c.max_episode_steps) == (10, 9, 200, 20, 5000)
    assert [t.config.hashing for t in spec.trials] == ["standard"] * 4 + ["tug_of_war"] * 4


def test_keys_and_seeds_are_unique_and_deterministic():
    a, b = parse_spec(MINIMAL), parse_spec(MINIMAL)
    assert [t.key for t in a.trials] == [t.key for t in b.trials]
    assert [t.config for t in a.trials] == [t.config for t in b.trials]
    assert len({t.key for t in a.trials}) == len(a.trials)
    assert len({t.config.hash_seed for t in a.trials}) == len(a.trials)
    assert len({t.config.seed for t in a.trials}) == len(a.trials)
    # Another root seed gives other seeds under the same keys.
    other = parse_spec(MINIMAL.replace("seed: 0", "seed: 1"))
    assert [t.key for t in other.trials] == [t.key for t in a.trials]
    assert not {t.config.hash_seed for t in other.trials} & {t.config.hash_seed for t in a.trials}


def test_growing_a_sweep_keeps_existing_keys_and_seeds():
    small = parse_spec(MINIMAL)
    big = parse_spec(MINIMAL.replace("m: [50, 200]", "m: [50, 200, 1000]").replace("trials: 2", "trials: 3"))
    old = {t.key: t.config for t in small.trials}
    new = {t.key: t.config for t in big.trials}
    assert set(old) < set(new)
    assert all(new[k] == c for k, c in old.items())


def test_cases_pair_alpha_with_hashing_and_m_across_an_env_axis():
    spec = parse_spec(
        """
        name: atari-like
        env: {id: [MountainCar-v0, Acrobot-v1]}
        cases:
          - {hashing: standard, m: 1000, alpha: 0.01}
          - {hashing: tug_of_war, m: 1000, alpha: 0.5, lambda: 0.0}
        trials: 2
        """
    )
    assert len(spec.trials) == 2 * 2 * 2
    pairs = {(t.config.env_id, t.config.hashing, t.config.alpha, t.config.lambda_) for t in spec.trials}
    assert pairs == {
        ("MountainCar-v0", "standard", 0.01, 0.9),
        ("Acrobot-v1", "standard", 0.01, 0.9),
        ("MountainCar-v0", "tug_of_war", 0.5, 0.0),
        ("Acrobot-v1", "tug_of_war", 0.5, 0.0),
    }
    assert "lambda=0.0" in spec.trials[-1].key


def test_yaml_exponent_floats_are_numbers():
    spec = parse_spec("name: x\nenv: {id: MountainCar-v0}\nhashing: standard\nm: 10\nalpha: 1e-3\n")
    assert spec.trials[0].config.alpha == pytest.approx(0.001)


def _mutate(**changes) -> str:
    lines = [ln for ln in MINIMAL.splitlines() if ln.split(":")[0] not in changes]
    lines += [f"{k}: {v}" for k, v in changes.items()]
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize(
    ("text", "key", "reason"),
    [
        (MINIMAL + "bogus: 1\n", "bogus", "unknown key"),
        (_mutate(env="{{id: MountainCar-v0}}"), "line 13", "a mapping is used as a key"),
        (MINIMAL + "lambda_: 0.9\n", "lambda_", "did you mean lambda"),
        (_mutate(m="abc"), "m", "must be an integer"),
        (_mutate(m="[50, 0]"), "m[1]", "must be >= 1"),
        (_mutate(m=0), "m", "must be >= 1"),
        (_mutate(m="[]"), "m", "empty grid"),
        (_mutate(alpha="fast"), "alpha", "must be a number"),
        (_mutate(alpha=-0.1), "alpha", ">= 0"),
        (_mutate(**{"lambda": 1.5}), "lambda", "in [0.0, 1.0]"),
        (_mutate(hashing="[standard, murmur]"), "hashing[1]", "must be one of"),
        (_mutate(env="{id: MountainCar-v9}"), "env.id", "unknown environment id"),
        (_mutate(env="{id: [MountainCar-v0, NoSuchEnv-v0]}"), "env.id[1]", "unknown environment id"),
        (_mutate(env="{id: MountainCar-v0, max_steps: 3}"), "env.max_steps", "unknown key"),
        (_mutate(env="{id: CartPole-v1}", features="{kind: tiles}"), "features.low", "unbounded"),
        (_mutate(env="{id: MountainCar-v0, kwargs: {bogus: 1}}"), "env.kwargs", "bogus"),
        (_mutate(env="{id: [MountainCar-v0, Pendulum-v1]}"), "env.id[1]", "Discrete"),
        (_mutate(features="{kind: tiles, tilings: 0}"), "features.tilings", "must be >= 1"),
        (_mutate(features="{kind: pixels}"), "features.kind", "must be one of"),
        (_mutate(epsilon="[0.0, 0.1]"), "epsilon", "use cases"),
        (_mutate(trials=0), "trials", "must be >= 1"),
        (_mutate(episodes="ten"), "episodes", "must be an integer"),
        (_mutate(cases="[]"), "cases", "empty grid"),
        (_mutate(cases="[{hashing: standard, m: 10}, {hashing: standard, m: 10}]"), "cases[1]", "again"),
        (_mutate(cases="[{hashing: standard, gamma: 2}]"), "cases[0].gamma", "in [0.0, 1.0]"),
        (MINIMAL + "m: 7\n", "m", "duplicate key"),
        ("name: x\n", "env", "required"),
        ("env: {id: MountainCar-v0}\nhashing: standard\nm: 5\nalpha: 0.1\n", "name", "required"),
        ("[1, 2]\n", "<top>", "mapping"),
        ("name: [unclosed\n", "<yaml>", "not valid YAML"),
        # issue 23: YAML 1.1 reads 1:10 as the base-60 number 70; here it is text, which m refuses.
        (_mutate(m="1:10"), "m", "must be an integer; got '1:10'"),
        (_mutate(m="[50, 1:10]"), "m[1]", "must be an integer; got '1:10'"),
        (_mutate(alpha="0:30.5"), "alpha", "must be a number"),
        (_mutate(trials="1:10"), "trials", "must be an integer"),
        # issue 23: ids beyond int64 wrapped round (negative at 1e9, an empty space at 2^32).
        (_mutate(features="{kind: tiles, tilings: 10, bins: 1000000000}"), "features.bins", "feature ids"),
        (_mutate(features="{kind: tiles, tilings: 10, bins: 4294967296}"), "features.bins", "feature ids"),
        (_mutate(features="{kind: tiles, tilings: 10, bins: 3037000500}"), "features.bins", "feature ids"),
        (_mutate(features="{kind: tiles, tilings: 10000000000000000, bins: 9}"), "features.tilings", "ids"),
        (
            _mutate(env="{id: MountainCar-v0, max_episode_steps: 1000000000000000000000}"),
            "env.max_episode_steps",
            "64-bit",
        ),
        (_mutate(max_steps=2**63), "max_steps", "64-bit"),
        # issue 23: a name that looks like another sweep's but is not.
        (MINIMAL.replace("name: mc-quick", 'name: "tiny\\u200b"'), "name", "ZERO WIDTH SPACE"),
        (MINIMAL.replace("name: mc-quick", 'name: "tiny\\u202egnp"'), "name", "RIGHT-TO-LEFT OVERRIDE"),
        (MINIMAL.replace("name: mc-quick", 'name: "a\\u2066b"'), "name", "LEFT-TO-RIGHT ISOLATE"),
        (MINIMAL.replace("name: mc-quick", 'name: "a\\u2028b"'), "name", "LINE SEPARATOR"),
        (MINIMAL.replace("name: mc-quick", 'name: "a\\x07b"'), "name", "U+0007"),
    ],
    ids=lambda v: v if isinstance(v, str) and len(v) < 30 else "",
)
def test_bad_files_name_the_key_and_the_reason(text, key, reason):
    with pytest.raises(SpecError) as info:
        parse_spec(text)
    assert info.value.key == key
    assert reason in info.value.reason


def test_cli_refuses_a_bad_file_before_starting_anything(tmp_path, monkeypatch, capsys):
    """Exit code 2 and the key in the message; no MLflow database appears and Ray is never started."""
    import ray

    from sweep.cli import main

    def no_ray(*args, **kwargs):
        raise AssertionError("ray.init was called for a bad sweep file")

    monkeypatch.setattr(ray, "init", no_ray)
    monkeypatch.chdir(tmp_path)
    bad = tmp_path / "bad.yaml"
    bad.write_text(_mutate(m="[50, 0]"))
    db = tmp_path / "store.db"
    code = main(["run", str(bad), "--tracking-uri", f"sqlite:///{db}"])
    err = capsys.readouterr().err
    assert code == 2
    assert "m[1]" in err and "must be >= 1" in err
    assert not db.exists()
    assert not (tmp_path / "mlflow.db").exists()
    assert not (tmp_path / "mlruns").exists()


def test_dry_run_into_a_closed_pipe_stops_quietly(tmp_path):
    """``sweep run FILE --dry-run | head -1``: no traceback, and the SIGPIPE exit status 141."""
    import subprocess
    import sys

    f = tmp_path / "big.yaml"
    f.write_text(_mutate(trials=2000))  # 8,000 lines, far more than a pipe buffer holds
    p = subprocess.Popen(
        [sys.executable, "-m", "sweep.cli", "run", str(f), "--dry-run"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    assert p.stdout.readline().startswith(b"env_id=MountainCar-v0")
    p.stdout.close()
    err = p.stderr.read().decode()
    assert p.wait(timeout=60) == 141
    assert "Traceback" not in err and "BrokenPipe" not in err


@pytest.mark.parametrize("command", ["run", "report"])
@pytest.mark.parametrize(
    "uri", ["ftp://host/store", "mlflow.db", "sqlite:///:memory:", "sqlite://", "sqlite:///file::memory:?cache=shared"]
)
def test_cli_refuses_a_tracking_uri_mlflow_cannot_open(tmp_path, monkeypatch, capsys, command, uri):
    """A store MLflow has no backend for is a usage error (exit 2, naming --tracking-uri), not a traceback."""
    from sweep.cli import main

    monkeypatch.chdir(tmp_path)
    f = tmp_path / "ok.yaml"
    f.write_text(MINIMAL)
    code = main([command, str(f), "--tracking-uri", uri])
    err = capsys.readouterr().err
    assert code == 2
    assert err.startswith(f"sweep {command}: --tracking-uri: ") and repr(uri) in err
    assert list(tmp_path.iterdir()) == [f]


def test_cli_dry_run_lists_the_trials(tmp_path, capsys):
    from sweep.cli import main

    f = tmp_path / "ok.yaml"
    f.write_text(MINIMAL)
    assert main(["run", str(f), "--dry-run", "--tracking-uri", f"sqlite:///{tmp_path / 'mlflow.db'}"]) == 0
    out = capsys.readouterr().out
    assert out.count("trial=") == 8
    assert f"no store at {tmp_path / 'mlflow.db'} yet: sweep run would run all 8" in out
    assert not (tmp_path / "mlflow.db").exists()  # a dry run creates no store


def test_a_dry_run_says_what_the_store_holds_and_what_sweep_run_would_do(make_sweep_store, tmp_path, capsys):
    """``--dry-run`` against a store: each trial's FINISHED or RUNNING run, how many would run, and, while a
    live driver holds the sweep, that sweep run would be refused.  It writes nothing to the store."""
    import socket
    import subprocess
    import sys
    import time

    from sweep.claims import TAG_DRIVER, TAG_DRIVER_PROCESS, TAG_HEARTBEAT
    from sweep.cli import main
    from sweep.processes import process_identity
    from tests.planted import figure2_result

    uri, tr, spec, exp, parent = make_sweep_store("dry-run-stock", MINIMAL)
    f = tmp_path / "ok.yaml"
    f.write_text(MINIMAL)
    small = [t for t in spec.trials if t.config.m == 50]  # 4 of the 8; m = 200 keeps none
    done, left_running = small[:3], small[3]
    for t in done:
        run_id = tr.start_trial(exp, parent, spec.name, t, 1, spec.feature_kind)
        tr.finish_trial(run_id, spec.name, t, figure2_result(t.config, 150.0), 1, spec.feature_kind)
    tr.start_trial(exp, parent, spec.name, left_running, 1, spec.feature_kind)  # a killed driver's: never closed
    before = [(r.info.run_id, r.info.status, dict(r.data.tags)) for r in tr.trial_runs(exp)]

    assert main(["run", str(f), "--dry-run", "--tracking-uri", uri]) == 0
    out = capsys.readouterr().out
    lines = {line.split()[0]: line for line in out.splitlines() if "trial=" in line}
    assert all(lines[t.key].endswith("  FINISHED") for t in done)
    assert lines[left_running.key].endswith("  RUNNING")
    assert sum(line.endswith(("FINISHED", "RUNNING")) for line in lines.values()) == 4
    stock = "3 of them FINISHED, 1 RUNNING from a driver that has stopped; sweep run would run 5"
    assert f"in the store {uri}: {stock}" in out
    assert main(["run", str(f), "--dry-run", "--tracking-uri", uri, "--only", "m=200"]) == 0  # none of them done
    assert f"in the store {uri}: 0 of them FINISHED; sweep run would run 4" in capsys.readouterr().out

    # A live driver (a process this test starts, with a fresh heartbeat) holds the sweep: sweep run would be
    # refused.  (This process itself would not do: a driver's own pid is an earlier Driver of the same process.)
    live = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(120)"])
    try:
        claim = {
            TAG_DRIVER: f"{socket.gethostname()}:{live.pid}",
            TAG_DRIVER_PROCESS: process_identity(live.pid),
            TAG_HEARTBEAT: f"{time.time():.0f}",
        }
        for k, v in claim.items():
            tr.client.set_tag(parent, k, v)
        assert main(["run", str(f), "--dry-run", "--tracking-uri", uri]) == 0
        out = capsys.readouterr().out
    finally:
        live.kill()
        live.wait()
    assert f"1 RUNNING; sweep run would be refused: another driver ({claim[TAG_DRIVER]}) is running sweep" in out
    after = [(r.info.run_id, r.info.status, dict(r.data.tags)) for r in tr.trial_runs(exp)]
    assert after == before  # nothing written: no run marked FAILED, none started

    # A store with no sweep of this name.
    other = tmp_path / "other.yaml"
    other.write_text(MINIMAL.replace("name: mc-quick", "name: never-run"))
    assert main(["run", str(other), "--dry-run", "--tracking-uri", uri]) == 0
    assert f"the store {uri} has no sweep named 'never-run': sweep run would run all 8" in capsys.readouterr().out
    # A store that cannot be read (nothing listens at the server's port): said in the line, not waited for.
    from benchmarks.servers import free_port

    assert main(["run", str(f), "--dry-run", "--tracking-uri", f"http://127.0.0.1:{free_port()}"]) == 0
    assert "could not be read" in (last := capsys.readouterr().out.splitlines()[-1]), last
    assert last.endswith(": what sweep run would do is not known")


def test_only_selects_part_of_the_grid_with_the_sweeps_own_keys_and_seeds():
    """``--only``: one of the values at each key, every key; numbers compare as numbers."""
    from sweep.spec import select_trials

    spec = parse_spec(MINIMAL.replace("alpha: 0.5", "alpha: [0.1, 0.5]"))
    whole = {t.key: t for t in spec.trials}
    assert select_trials(spec, []) == spec.trials
    part = select_trials(spec, ["m=50.0", "alpha=.5"])
    assert {(t.config.m, t.config.alpha) for t in part} == {(50, 0.5)}
    assert len(part) == 2 * 2  # both hashing methods, both trials
    assert all(whole[t.key] == t for t in part)  # the same trials, seeds and all, as in the whole grid
    both = select_trials(spec, ["m=50,200", "hashing=tug_of_war"])
    assert len(both) == 2 * 2 * 2 and {t.config.hashing for t in both} == {"tug_of_war"}
    assert select_trials(spec, ["env.id=MountainCar-v0"]) == spec.trials  # the YAML name works too
    first = select_trials(spec, ["trial=0", "m=200"])  # the first trial of each cell: a trimmed sweep's part
    assert [t.index for t in first] == [0] * 4 and all(whole[t.key] == t and t.key.endswith(",trial=0") for t in first)
    refused = {
        "x=1": "unknown key 'x' (the trials of this file are named by env_id, hashing, m, alpha, trial)",
        "trial=2": "trial=2 matches no cell of this file (trial: 0, 1)",
        "m=51": "m=51 matches no cell of this file (m: 50, 200)",
        "m": "expected KEY=VALUE[,VALUE...]",
        "m=": "expected KEY=VALUE[,VALUE...]",
    }
    for item, reason in refused.items():
        with pytest.raises(SpecError, match="^--only: " + re.escape(reason)):
            select_trials(spec, [item])


def test_cli_only_with_a_bad_key_exits_2_before_anything_starts(tmp_path, capsys, monkeypatch):
    from sweep.cli import main

    monkeypatch.chdir(tmp_path)
    f = tmp_path / "ok.yaml"
    f.write_text(MINIMAL)
    assert main(["run", str(f), "--only", "m=51"]) == 2
    assert capsys.readouterr().err == "sweep run: --only: m=51 matches no cell of this file (m: 50, 200)\n"
    assert list(tmp_path.iterdir()) == [f]  # no store
    assert main(["run", str(f), "--dry-run", "--only", "m=200"]) == 0
    out = capsys.readouterr().out
    assert out.count("trial=") == 4 and out.count(",m=200,") == 4
    assert "4 trials in 2 cells (of 8, selected by --only)" in out


# ------------------------------------------------------------------------------ features.kind: atari

ATARI = textwrap.dedent(
    """\
    name: atari-mini
    env: {id: [ALE/Pong-v5, ALE/Breakout-v5]}
    features: {kind: atari}
    cases:
      - {hashing: standard, m: 1000, alpha: 0.01}
      - {hashing: tug_of_war, m: 1000, alpha: 0.5}
    lambda: 0.0
    gamma: 0.999
    epsilon: 0.05
    episodes: 100
    max_frames: 50000
    """
)

# The paper's 55 games (issue 5, Sec. 4.2.2), as ALE ROM names.
TRAINING_GAMES = ["asterix", "beam_rider", "freeway", "seaquest", "space_invaders"]
TEST_GAMES = (
    "alien amidar assault asteroids atlantis bank_heist battle_zone berzerk bowling boxing breakout carnival "
    "centipede chopper_command crazy_climber demon_attack double_dunk elevator_action enduro fishing_derby "
    "frostbite gopher gravitar hero ice_hockey jamesbond journey_escape kangaroo krull kung_fu_master "
    "montezuma_revenge ms_pacman name_this_game pong pooyan private_eye qbert riverraid road_runner robotank "
    "skiing star_gunner tennis time_pilot tutankham up_n_down venture video_pinball wizard_of_wor zaxxon"
).split()
# The paper's 6 configurations, from the report's table of them, so that the presets and the alpha
# selection's paper_alpha column are held to one list.
PAPER_CASES = {(hashing, m, alpha) for (hashing, m), alpha in PAPER_ALPHAS.items()}


def test_atari_kind_takes_ale_ids_and_scores_on_training():
    spec = parse_spec(ATARI)
    assert spec.feature_kind == "atari"
    assert len(spec.trials) == 4
    c = spec.trials[0].config
    assert (c.env_id, c.eval_episodes, c.max_frames, c.protocol, c.tilings) == ("ALE/Pong-v5", 0, 50000, "paper", None)
    # An explicit eval_episodes is kept; kind is inferred from the ids when features is left out.
    assert parse_spec(ATARI + "eval_episodes: 3\n").trials[0].config.eval_episodes == 3
    inferred = parse_spec(ATARI.replace("features: {kind: atari}\n", ""))
    assert inferred.feature_kind == "atari" and inferred.trials[0].config.eval_episodes == 0
    assert parse_spec(MINIMAL.replace("features: {kind: tiles, tilings: 10, bins: 9}\n", "")).feature_kind == "tiles"
    assert parse_spec(MINIMAL).trials[0].config.eval_episodes == 20


def _atari(**changes) -> str:
    lines = [ln for ln in ATARI.splitlines() if ln.split(":")[0] not in changes]
    return "\n".join(lines + [f"{k}: {v}" for k, v in changes.items()]) + "\n"


@pytest.mark.parametrize(
    ("text", "key", "reason"),
    [
        (_atari(features="{kind: tiles}"), "features.kind", "cannot be used with the Atari game ALE/Pong-v5"),
        (_atari(features="{kind: atari, tilings: 10}"), "features.tilings", "no other feature settings"),
        (_atari(env="{id: [ALE/Pong-v5, MountainCar-v0]}"), "features.kind", "MountainCar-v0 (env.id[1]) is not one"),
        (
            _atari(env="{id: [ALE/Pong-v5, MountainCar-v0]}", features="{}"),
            "features.kind",
            "mixes Atari games (ALE/Pong-v5 at env.id[0]) and other environments (MountainCar-v0 at env.id[1])",
        ),
        (
            ATARI.replace("- {hashing: standard, m: 1000", "- {env: {id: Acrobot-v1}, hashing: standard, m: 1000"),
            "features.kind",
            "Acrobot-v1 (cases[0].env.id)",
        ),
        (_atari(env="{id: ALE/Pong-v5, max_episode_steps: 5000}"), "env.max_episode_steps", "18,000 frames"),
        (_atari(env="{id: ALE/Pong-v5, kwargs: {mode: 1}}"), "env.kwargs", "does not apply to Atari"),
        (_atari(max_steps=1000), "max_steps", "max_frames"),
        (_atari(env="{id: ALE/NoSuchGame-v5}"), "env.id", "unknown environment id"),
        (_mutate(features="{kind: atari}"), "features.kind", "needs ALE/... environment ids"),
        (_mutate(max_frames=1000), "max_frames", "Atari games only"),
        (_mutate(protocol="paper"), "protocol", "Atari games only"),
    ],
    ids=lambda v: v if isinstance(v, str) and len(v) < 30 else "",
)
def test_bad_atari_files_name_the_key_and_the_reason(text, key, reason):
    with pytest.raises(SpecError) as info:
        parse_spec(text)
    assert info.value.key == key
    assert reason in info.value.reason


def test_the_55_game_ids_of_the_presets_are_in_the_ale_registry():
    import ale_py
    import gymnasium

    gymnasium.register_envs(ale_py)
    for preset in ("atari_paper", "atari_quick"):
        spec = load_spec(REPO / "sweeps" / f"{preset}.yaml")
        ids = list(dict.fromkeys(t.config.env_id for t in spec.trials))
        assert len(ids) == 55
        assert all(i in gymnasium.registry for i in ids)
        assert [gymnasium.spec(i).kwargs["game"] for i in ids] == TRAINING_GAMES + TEST_GAMES
    alpha = load_spec(REPO / "sweeps" / "atari_alpha_sweep.yaml")
    assert [gymnasium.spec(i).kwargs["game"] for i in dict.fromkeys(t.config.env_id for t in alpha.trials)] == (
        TRAINING_GAMES
    )


def test_atari_presets_follow_the_paper_and_fit_their_budgets():
    from sweep.spec import select_trials

    paper = load_spec(REPO / "sweeps" / "atari_paper.yaml")
    assert paper.feature_kind == "atari" and paper.trials_per_cell == 10
    assert {(t.config.hashing, t.config.m, t.config.alpha) for t in paper.trials} == PAPER_CASES
    for t in paper.trials:
        c = t.config
        assert (c.lambda_, c.gamma, c.epsilon, c.episodes, c.eval_episodes, c.protocol) == (
            0.0,
            0.999,
            0.05,
            10000,
            0,
            "paper",
        )
        assert c.max_frames is None
    assert len(paper.trials) == 55 * 6 * 10

    alpha = load_spec(REPO / "sweeps" / "atari_alpha_sweep.yaml")
    alphas = sorted({t.config.alpha for t in alpha.trials})
    assert {a for _, _, a in PAPER_CASES} <= set(alphas) and alphas[0] <= 0.01 and alphas[-1] >= 1.0
    assert {(t.config.hashing, t.config.m) for t in alpha.trials} == {(h, m) for h, m, _ in PAPER_CASES}

    # Its documented first part for 2 cores: the paper's alphas and the top, the first 2 of 3 trials.
    part = select_trials(alpha, ["alpha=0.01,0.05,0.2,0.5,1.0", "trial=0,1"])
    assert len(part) == 300 and {t.index for t in part} == {0, 1}
    # The grid's extension below standard hashing's edge selections (part 9 of sweeps/long_runs.sh).
    low = select_trials(alpha, ["hashing=standard", "m=1000,5000", "alpha=0.002,0.005", "trial=0,1"])
    assert len(low) == 40 and {t.config.env_id for t in low} == {t.config.env_id for t in part}
    assert not {t.key for t in low} & {t.key for t in part}
    # Its second step, at m = 1,000 only (part 10).
    lower = select_trials(alpha, ["hashing=standard", "m=1000", "alpha=0.0005,0.001", "trial=0,1"])
    assert len(lower) == 20 and {t.config.env_id for t in lower} == {t.config.env_id for t in part}
    assert not {t.key for t in lower} & ({t.key for t in part} | {t.key for t in low})

    # The method comparison on the training games: the paper's cases and every alpha the committed alpha
    # sweep selects (issue 21: "run the selected 6 as well"), on new seeds, 10 trials of 1M frames.
    comparison = load_spec(REPO / "sweeps" / "atari_training_comparison.yaml")
    with open(REPO / "docs" / "figures" / "atari_alpha_sweep" / "alpha_selection.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    selected = {(r["hashing"], int(r["m"]), float(r["alpha"])) for r in rows if r["selected"] == "True"}
    assert len(selected) == 6 and not any(r["alpha_edge"] for r in rows if r["selected"] == "True")
    cases = {(t.config.hashing, t.config.m, t.config.alpha) for t in comparison.trials}
    assert PAPER_CASES | selected <= cases
    # Nothing else: a case is the paper's or was selected at some point, so it is on the alpha sweep's grid.
    assert cases <= {(t.config.hashing, t.config.m, t.config.alpha) for t in alpha.trials}
    assert {t.config.env_id for t in comparison.trials} == {t.config.env_id for t in alpha.trials}
    assert comparison.trials_per_cell == 10 and {t.config.max_frames for t in comparison.trials} == {1_000_000}
    shared = {t.key for t in comparison.trials} & {t.key for t in alpha.trials}
    seeds = {t.key: t.config.seed for t in alpha.trials}
    assert shared and all(seeds[t.key] != t.config.seed for t in comparison.trials if t.key in shared)

    quick = load_spec(REPO / "sweeps" / "atari_quick.yaml")
    assert {(t.config.hashing, t.config.m, t.config.alpha) for t in quick.trials} == PAPER_CASES
    assert quick.trials_per_cell == 2 and len(quick.trials) == 55 * 6 * 2
    c = quick.trials[0].config
    # More than one 18,000-frame episode fits, so every trial records at least one whole episode; each
    # episode is at least one agent step (5 frames), so with these episodes the frame budget ends the trial.
    assert 18_000 < c.max_frames and c.episodes * 5 >= c.max_frames
    # The documented cost model: ~1.5 s start-up per trial plus max_frames / 5 frames per step at
    # 1,200 agent steps/s on each of the 2 cores, within 45 minutes (the target is 1 hour).
    assert len(quick.trials) * (1.5 + c.max_frames / 5 / 1200) / 2 < 45 * 60


@pytest.mark.parametrize("path", sorted((REPO / "sweeps").glob("*.yaml")), ids=lambda p: p.stem)
def test_every_preset_validates(path):
    spec = load_spec(path)
    assert spec.name == path.stem and len(spec.trials) > 0


def test_the_epsilon_probe_pairs_with_the_shared_table_probe():
    """Its header says: the same trial keys, seeds and hash seeds, and only epsilon changed."""
    base = load_spec(REPO / "sweeps" / "mountain_car_shared_quick.yaml")
    probe = load_spec(REPO / "sweeps" / "mountain_car_shared_eps_quick.yaml")
    assert [t.key for t in base.trials] == [t.key for t in probe.trials]
    for a, b in zip(base.trials, probe.trials, strict=True):
        assert (a.config.seed, a.config.resolved_hash_seed) == (b.config.seed, b.config.resolved_hash_seed)
        assert (a.config.epsilon, b.config.epsilon) == (0.0, 0.05)
        assert a.config == dataclasses.replace(b.config, epsilon=0.0)


# ------------------------------------------------------------------------- one table of settings


def test_every_setting_has_one_name_per_place_and_the_places_agree():
    """trials.config.SETTINGS is the only table: the sweep keys, CLI flags and MLflow params derive from it."""
    from sweep.cli import build_parser
    from sweep.spec import CASE_KEYS, TOP_KEYS
    from sweep.tracking import trial_params
    from trials.config import SETTINGS, TrialConfig

    params = trial_params(TrialConfig())
    assert [s.param for s in SETTINGS] == [p for p in params if p not in ("features", "version")]
    trial = build_parser()._subparsers._group_actions[0].choices["trial"]
    flags = {opt for action in trial._actions for opt in action.option_strings}
    assert {s.flag for s in SETTINGS} <= flags
    tops = {s.key.split(".")[0] for s in SETTINGS if s.key is not None}
    assert tops <= set(TOP_KEYS)
    assert CASE_KEYS[:4] == ("env.id", "hashing", "m", "alpha")


def test_trace_threshold_is_a_setting_under_one_name_everywhere():
    spec = parse_spec(MINIMAL + "trace_threshold: 0.01\n")
    assert {t.config.trace_threshold for t in spec.trials} == {0.01}
    # A scalar is not in the key: the same keys as the file without it.
    assert [t.key for t in spec.trials] == [t.key for t in parse_spec(MINIMAL).trials]
    assert parse_spec(MINIMAL).trials[0].config.trace_threshold == 0.0
    # The ablation: a case may pin it, and then it is part of the key.
    ablation = parse_spec(_mutate(cases="[{trace_threshold: 0.0}, {trace_threshold: 0.01}]"))
    assert ablation.trials[0].key == "env_id=MountainCar-v0,hashing=standard,m=50,alpha=0.5,trace_threshold=0.0,trial=0"
    with pytest.raises(SpecError) as info:
        parse_spec(_mutate(trace_threshold=2))
    assert info.value.key == "trace_threshold"


def test_trial_keys_that_pin_case_settings_are_unchanged():
    """Resume finds trials by key: these keys were made before trace_threshold existed, and must not move."""
    spec = parse_spec(
        _mutate(cases="[{hashing: standard, lambda: 0.0, traces: replacing, layout: shared, epsilon: 0.1}]")
    )
    assert spec.trials[0].key == (
        "env_id=MountainCar-v0,hashing=standard,m=50,alpha=0.5,lambda=0.0,epsilon=0.1,traces=replacing,"
        "layout=shared,trial=0"
    )


# ------------------------------------------------------------------------- hostile or huge files

# 584 bytes that expand to 9^9 (387 million) values: each level lists the previous one 9 times.
_BOMB = "".join(
    f"{a}: &{a} [{', '.join(['*' + p] * 9 if p else ['x'] * 9)}]\n"
    for p, a in zip(["", *"abcdefgh"], "abcdefghi", strict=True)
)
_HOSTILE = {
    "alias-bomb": ("name: x\n" + _BOMB, "line", "expands to more than 100,000 values"),
    "alias-bomb-in-bins": (
        MINIMAL.replace("features: {kind: tiles, tilings: 10, bins: 9}\n", "") + _BOMB + "features: {bins: *i}\n",
        "line",
        "expands to more than",
    ),
    "recursive-alias": (MINIMAL + "description: &r [*r]\n", "line", "refers to the value that contains it"),
    "ten-million-trials": (_mutate(trials=10_000_000), "trials", "10,000,000 trials"),
    "grid-of-millions": (
        _mutate(
            m="[" + ",".join(map(str, range(1, 3001))) + "]",
            alpha="[" + ",".join(str(i / 1e4) for i in range(1, 3001)) + "]",
        ),
        "trials",
        "36,000,000 trials",
    ),
    "m-2-to-the-40": (_mutate(m=2**40), "m", "48 bytes a weight"),
    "hashing-none-1e12-features": (
        _mutate(hashing="none", features="{kind: tiles, tilings: 1000, bins: 1000000}"),
        "hashing",
        "full feature",
    ),
    "a-trillion-tilings": (_mutate(features="{tilings: 1000000000000}"), "features.tilings", "tilings need"),
    # issue 23, bad input 2, 6 and 7, end to end: exit 2, one line, no store.
    "bins-2-to-the-32": (_mutate(features="{bins: 4294967296}"), "features.bins", "feature ids up to"),
    "m-base-60": (_mutate(m="1:10"), "m", "must be an integer; got '1:10'"),
    "name-zero-width-space": (MINIMAL.replace("name: mc-quick", 'name: "tiny\\u200b"'), "name", "U+200B"),
    "deep-nesting": ("name: " + "[" * 20000 + "]" * 20000 + "\n", "<yaml>", "nested too deeply"),
    "5000-digit-integer": (MINIMAL.replace("seed: 0", "seed: " + "9" * 5000), "<yaml>", "digits"),
    "nul-character": (MINIMAL + "description: a\x00b\n", "<yaml>", "not valid YAML"),
}


def _run_limited(args: list[str], tmp_path: Path):
    """``sweep ...`` in a real process capped at 3 GB of address space, so that a regression fails, not swaps."""
    import resource
    import subprocess
    import sys

    def cap() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (3 << 30, 3 << 30))

    env = {**os.environ, "PYTHONPATH": str(REPO)}  # this checkout, from a working directory outside it
    return subprocess.run(
        [sys.executable, "-m", "sweep.cli", *args],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=tmp_path,
        env=env,
        preexec_fn=cap,
    )


@pytest.mark.parametrize("case", list(_HOSTILE))
def test_hostile_files_exit_2_at_once_with_bounded_memory_and_no_store(tmp_path, case):
    text, key, reason = _HOSTILE[case]
    f = tmp_path / "hostile.yaml"
    f.write_text(text)
    p = _run_limited(["run", str(f), "--tracking-uri", f"sqlite:///{tmp_path / 'store.db'}"], tmp_path)
    assert p.returncode == 2, p.stderr[-2000:]
    (line,) = p.stderr.strip().splitlines()
    assert line.startswith(f"sweep run: {f}: {key}") and reason in line and len(line) < 600, line
    assert sorted(x.name for x in tmp_path.iterdir()) == ["hostile.yaml"]


@pytest.mark.parametrize(
    ("data", "reason"),
    [
        (MINIMAL.encode("utf-16"), "UTF-16 byte-order mark"),
        ((MINIMAL + "description: caf\xe9\n").encode("latin-1"), "byte 0xe9"),
        (b"name: x\n" + b"#" * (2 << 20), "larger than"),
    ],
    ids=["utf-16", "latin-1", "3-MB"],
)
def test_files_that_are_not_small_utf8_text_are_refused(tmp_path, data, reason):
    f = tmp_path / "f.yaml"
    f.write_bytes(data)
    with pytest.raises(SpecError) as info:
        load_spec(f)
    assert info.value.key == "<file>" and reason in info.value.reason
    f.write_bytes(b"\xef\xbb\xbf" + MINIMAL.encode())  # a UTF-8 byte-order mark is fine
    assert load_spec(f).name == "mc-quick"


def test_the_memory_check_counts_actions_layout_and_the_full_vector():
    """The estimate follows the learner's table: m x actions (per_action), m (shared), features x actions (none)."""
    from sweep.spec import check_memory, trial_memory
    from trials.config import BYTES_PER_WEIGHT, ConfigError, TrialConfig
    from trials.plan import plan_trial

    per_action = trial_memory(plan_trial(TrialConfig(m=1000)))["m"]
    assert per_action == 1000 * 3 * BYTES_PER_WEIGHT  # Mountain Car has 3 actions
    assert trial_memory(plan_trial(TrialConfig(m=1000, layout="shared")))["m"] == 1000 * BYTES_PER_WEIGHT
    assert trial_memory(plan_trial(TrialConfig(hashing="none")))["hashing"] == 10 * 9 * 9 * 3 * BYTES_PER_WEIGHT
    check_memory(plan_trial(TrialConfig(m=1000)), available=per_action + 10**6)
    with pytest.raises(ConfigError) as info:
        check_memory(plan_trial(TrialConfig(m=1000)), available=per_action - 1)
    assert info.value.key == "m"
