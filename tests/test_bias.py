"""Figure 1's experiment: the full-vector replay is the agent's own, each hashed replay is plain SARSA(0) on
the library's h and xi, and tug-of-war's bias is far smaller."""

import json
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from experiments.bias import (
    BIAS_METHODS,
    chunk_params,
    full_vector_values,
    generate_trajectory,
    replay_plan,
    run_chunk,
)
from features.hashing import METHOD_CODES, buckets_array, signs_array, with_modulus


@pytest.fixture(scope="module")
def mountain_car_trajectory():
    return generate_trajectory("MountainCar-v0", 400, alpha=0.01, epsilon=0.1, seed=0)


def test_full_vector_replay_is_exactly_what_the_agent_computed(mountain_car_trajectory):
    traj = mountain_car_trajectory
    q = full_vector_values(traj, replay_plan(traj, "per_action", 0.01, 1.0))
    np.testing.assert_array_equal(q, traj.q)
    assert q.min() < -0.05  # the agent did learn something along the way


def test_tug_of_war_bias_is_at_least_ten_times_smaller(mountain_car_trajectory):
    traj = mountain_car_trajectory
    q = full_vector_values(traj, replay_plan(traj, "per_action", 0.01, 1.0))
    n = 3000
    sums = run_chunk(traj, replay_plan(traj, "per_action", 0.01, 1.0, m=100), 0, 0, n, q)
    bias = np.abs(sums[:, 0] / n)  # [method, step]
    standard, tug = bias[BIAS_METHODS.index("standard")], bias[BIAS_METHODS.index("tug_of_war")]
    assert standard.mean() >= 10 * tug.mean(), (standard.mean(), tug.mean())
    # tug-of-war's |mean| is within noise of zero: below 4.5 standard errors at nearly every step
    mse = sums[BIAS_METHODS.index("tug_of_war"), 1] / n
    se = np.sqrt(np.maximum(mse - tug**2, 0) / n)
    assert np.mean(tug[1:] <= 4.5 * se[1:] + 1e-15) > 0.95


def _plain_sarsa0_errors(traj, params, m, method, per_action, alpha, gamma, q_full):
    """Q^(s_t, a_t) - Q(s_t, a_t) of one hash function, by a dense SARSA(0) written from eq. (2) with lambda = 0."""
    nA = traj.n_actions
    theta = np.zeros(m * nA if per_action else m)

    def features(t):
        a = int(traj.actions[t])
        keys = traj.ids[t] if per_action else traj.ids[t] * nA + a
        b = buckets_array(METHOD_CODES["standard"], params, m, keys)
        phi = np.zeros_like(theta)
        np.add.at(phi, b * nA + a if per_action else b, signs_array(METHOD_CODES[method], params, keys))
        return phi

    k = traj.ids.shape[1]
    out = np.empty(traj.steps)
    for t in range(traj.steps):
        phi = features(t)
        q = theta @ phi
        out[t] = q - q_full[t]
        target = traj.rewards[t] + (0.0 if traj.terminal[t] else gamma * (theta @ features(t + 1)))
        theta += alpha / k * (target - q) * phi
    return out


@pytest.mark.parametrize("per_action", [False, True])
def test_each_method_replays_plain_sarsa0_on_its_own_signs(mountain_car_trajectory, per_action):
    """One hash function (chunk 0, row 0): the kernel's per-step error of every method is a dense SARSA(0)'s."""
    traj, m, alpha = mountain_car_trajectory, 20, 0.5  # a large step so the hashed values move far from 0
    layout = "per_action" if per_action else "shared"
    q = full_vector_values(traj, replay_plan(traj, layout, alpha, 1.0))
    sums = run_chunk(traj, replay_plan(traj, layout, alpha, 1.0, m=m), 0, 0, 1, q)  # a single function: its errors
    params = with_modulus(chunk_params(0, 0, 1), m)[0]
    for i, method in enumerate(BIAS_METHODS):
        expected = _plain_sarsa0_errors(traj, params, m, method, per_action, alpha, 1.0, q)
        # different summation order only: |Q| < 100 here, so 1e-9 is ~1e5 ulps of slack over 400 steps
        np.testing.assert_allclose(sums[i, 0], expected, rtol=0, atol=1e-9, err_msg=method)
        np.testing.assert_allclose(sums[i, 1], expected**2, rtol=1e-9, atol=1e-12, err_msg=method)
    # the three sign rules differ, so the three error sequences do
    assert len({tuple(np.round(sums[i, 0], 9)) for i in range(3)}) == 3


def test_chunks_are_deterministic_and_distinct():
    a, b = chunk_params(0, 3, 100), chunk_params(0, 3, 100)
    assert np.array_equal(a, b) and not np.array_equal(a, chunk_params(0, 4, 100))
    assert a[:, 0].min() >= 1


def test_cli_writes_csv_and_figure(tmp_path, capsys, monkeypatch):
    """``sweep bias`` on Acrobot through the CLI's entry point, in this process (``_bias_cli``)."""
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)  # log nothing
    from sweep.cli import main

    out = tmp_path / "bias"
    assert main(["bias", "--env", "Acrobot-v1", "--hash-functions", "500", "--steps", "150", "--out", str(out)]) == 0
    frame = pd.read_csv(out / "bias.csv")
    assert list(frame.columns) == ["step", "method", "bias", "mse", "n"]
    assert set(frame["method"]) == set(BIAS_METHODS) and len(frame) == 3 * 150 and (frame["n"] == 500).all()
    assert (out / "bias.png").stat().st_size > 10_000
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["bias_ratio_standard_over_tug_of_war"] > 10
    assert summary["layout"] == "shared" and summary["weights"] == 100  # the default: one table of m


def _bias_cli(tmp_path, capsys, name, *extra):
    """``sweep bias`` through the CLI's own entry point, in this process (the interpreter start-up and
    imports of a subprocess would cost more than the command; its exit codes are tested below)."""
    from sweep.cli import main

    out = tmp_path / name
    capsys.readouterr()
    assert main(["bias", "--hash-functions", "200", "--steps", "300", "--out", str(out), *extra]) == 0
    return json.loads(capsys.readouterr().out.strip().splitlines()[-1]), pd.read_csv(out / "bias.csv")


def test_replay_alpha_replays_the_same_trajectory_at_another_step_size(tmp_path, capsys, monkeypatch):
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)  # log nothing
    base, base_csv = _bias_cli(tmp_path, capsys, "base")
    same, same_csv = _bias_cli(tmp_path, capsys, "same", "--replay-alpha", "0.01")
    pd.testing.assert_frame_equal(base_csv, same_csv)  # --replay-alpha = --alpha changes nothing
    other, _ = _bias_cli(tmp_path, capsys, "other", "--replay-alpha", "0.1")
    # the trajectory is the one generated at alpha = 0.01, not a new one generated at 0.1
    traj = generate_trajectory("MountainCar-v0", 300, alpha=0.01, epsilon=0.1, seed=0)
    full = full_vector_values(traj, replay_plan(traj, "shared", 0.1, 1.0))
    assert other["final_full_value"] == pytest.approx(full[-1], abs=1e-12)
    assert other["final_full_value"] != pytest.approx(base["final_full_value"], rel=0.01)
    assert other["replay_alpha"] == 0.1 and base["replay_alpha"] == 0.01


@pytest.mark.parametrize("flag,value", [("--m", "0"), ("--replay-alpha", "-1"), ("--layout", "per-action")])
def test_cli_refuses_bad_arguments(flag, value):
    p = subprocess.run([sys.executable, "-m", "sweep.cli", "bias", flag, value], capture_output=True, text=True)
    assert p.returncode == 2 and flag in p.stderr


def test_ray_chunks_give_the_same_sums_as_local_chunks(ray_local):
    """On Ray each chunk is a task; chunk seeds make the result independent of where chunks run."""
    import argparse

    from sweep.bias_cmd import compute

    # 40 steps, not the module's 400: what is tested is where the chunks run, and 15,000 hash functions
    # over 400 steps cost minutes on 2 cores
    traj = generate_trajectory("MountainCar-v0", 40, alpha=0.01, epsilon=0.1, seed=0)
    q = full_vector_values(traj, replay_plan(traj, "per_action", 0.01, 1.0))
    plan = replay_plan(traj, "per_action", 0.01, 1.0, m=100)
    # two chunks (10,000 and a short one of 5,000; CHUNK = 10,000), one per CPU of the session Ray
    args = argparse.Namespace(hash_functions=15_000, seed=0, address=None)
    local = compute(traj, plan, q, args)
    args.address = "auto"  # already connected: the session's local Ray
    remote = compute(traj, plan, q, args)
    np.testing.assert_allclose(remote, local, rtol=1e-12, atol=1e-12)
    assert np.abs(local).sum() > 0
