"""``sweep trial`` as a user runs it: a real subprocess, its JSON line, and its usage errors."""

import json
import subprocess
import sys

import pytest

SUMMARY_KEYS = {
    "env", "hashing", "m", "seed", "hash_seed", "episodes", "steps", "seconds", "steps_per_second", "outcome",
    "train_return_last100", "eval_return_mean", "eval_length_mean",
}


def sweep(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "sweep.cli", *args], capture_output=True, text=True, timeout=300)


def test_json_summary_is_the_last_line():
    p = sweep("trial", "--env", "MountainCar-v0", "--hashing", "tug_of_war", "--m", "200", "--alpha", "0.2",
              "--episodes", "40", "--eval-episodes", "5", "--seed", "1", "--json")
    assert p.returncode == 0, p.stderr
    summary = json.loads(p.stdout.strip().splitlines()[-1])
    assert SUMMARY_KEYS <= set(summary)
    assert summary["episodes"] == 40 and summary["hashing"] == "tug_of_war" and summary["m"] == 200
    assert summary["outcome"] == "completed" and summary["steps_per_second"] > 0


def test_readable_summary_without_json():
    p = sweep("trial", "--episodes", "10", "--eval-episodes", "2", "--m", "100")
    assert p.returncode == 0, p.stderr
    assert "steps_per_second" in p.stdout and "episodes" in p.stderr


@pytest.mark.parametrize(
    "args,flag",
    [
        (["--env", "NoSuchEnv-v9"], "--env"),
        (["--m", "0"], "--m"),
        (["--alpha", "-0.5"], "--alpha"),
        (["--env", "CartPole-v1"], "--low"),
        (["--hashing", "murmur"], "--hashing"),
        (["--low", "0,0", "--high", "1"], "--high"),
    ],
)
def test_bad_arguments_exit_2_with_one_line_naming_the_argument(args, flag):
    p = sweep("trial", *args, "--episodes", "5")
    assert p.returncode == 2
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and flag in lines[0], p.stderr
    assert p.stdout == ""
