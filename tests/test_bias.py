"""Figure 1's experiment: the full-vector replay is the agent's own, and tug-of-war's bias is far smaller."""

import json
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from agents.bias import BIAS_METHODS, chunk_params, full_vector_values, generate_trajectory, run_chunk


@pytest.fixture(scope="module")
def mountain_car_trajectory():
    return generate_trajectory("MountainCar-v0", 400, alpha=0.01, epsilon=0.1, seed=0)


def test_full_vector_replay_is_exactly_what_the_agent_computed(mountain_car_trajectory):
    traj = mountain_car_trajectory
    q = full_vector_values(traj, 0.01, 1.0)
    np.testing.assert_array_equal(q, traj.q)
    assert q.min() < -0.05  # the agent did learn something along the way


def test_tug_of_war_bias_is_at_least_ten_times_smaller(mountain_car_trajectory):
    traj = mountain_car_trajectory
    q = full_vector_values(traj, 0.01, 1.0)
    n = 3000
    sums = run_chunk(traj, 0, 0, n, 100, 0.01, 1.0, q)
    bias = np.abs(sums[:, 0] / n)  # [method, step]
    standard, tug = bias[BIAS_METHODS.index("standard")], bias[BIAS_METHODS.index("tug_of_war")]
    assert standard.mean() >= 10 * tug.mean(), (standard.mean(), tug.mean())
    # tug-of-war's |mean| is within noise of zero: below 4.5 standard errors at nearly every step
    mse = sums[BIAS_METHODS.index("tug_of_war"), 1] / n
    se = np.sqrt(np.maximum(mse - tug**2, 0) / n)
    assert np.mean(tug[1:] <= 4.5 * se[1:] + 1e-15) > 0.95


def test_chunks_are_deterministic_and_distinct():
    a, b = chunk_params(0, 3, 100), chunk_params(0, 3, 100)
    assert np.array_equal(a, b) and not np.array_equal(a, chunk_params(0, 4, 100))
    assert a[:, 0].min() >= 1


def test_cli_writes_csv_and_figure(tmp_path):
    out = tmp_path / "bias"
    p = subprocess.run([sys.executable, "-m", "sweep.cli", "bias", "--env", "Acrobot-v1", "--hash-functions", "500",
                        "--steps", "150", "--out", str(out)], capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    frame = pd.read_csv(out / "bias.csv")
    assert list(frame.columns) == ["step", "method", "bias", "mse", "n"]
    assert set(frame["method"]) == set(BIAS_METHODS) and len(frame) == 2 * 150 and (frame["n"] == 500).all()
    assert (out / "bias.png").stat().st_size > 10_000
    summary = json.loads(p.stdout.strip().splitlines()[-1])
    assert summary["bias_ratio_standard_over_tug_of_war"] > 10


def test_cli_refuses_bad_arguments():
    p = subprocess.run([sys.executable, "-m", "sweep.cli", "bias", "--m", "0"], capture_output=True, text=True)
    assert p.returncode == 2 and "--m" in p.stderr


def test_ray_chunks_give_the_same_sums_as_local_chunks(ray_local, mountain_car_trajectory):
    """On Ray each chunk is a task; chunk seeds make the result independent of where chunks run."""
    import argparse

    from sweep.bias_cmd import compute

    traj = mountain_car_trajectory
    q = full_vector_values(traj, 0.01, 1.0)
    args = argparse.Namespace(hash_functions=25_000, m=100, alpha=0.01, gamma=1.0, seed=0, layout="per_action",
                              address=None)
    local = compute(traj, q, args)
    args.address = "auto"  # already connected: the session's local Ray
    remote = compute(traj, q, args)
    np.testing.assert_allclose(remote, local, rtol=1e-12, atol=1e-12)
    assert np.abs(local).sum() > 0
