"""Sweep files: expansion, trial keys and seeds, and refusal of bad files before anything starts."""

from __future__ import annotations

import textwrap

import pytest

from sweep.spec import SpecError, parse_spec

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


def test_cli_dry_run_lists_the_trials(tmp_path, capsys):
    from sweep.cli import main

    f = tmp_path / "ok.yaml"
    f.write_text(MINIMAL)
    assert main(["run", str(f), "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert out.count("trial=") == 8
    assert not (tmp_path / "mlflow.db").exists()
