"""MLflow's telemetry thread is off in every process of the sweep (driver, actors, report), unless the user
turns it on: without a network it raced the HTTP client over ``os.environ`` and lost trials (sweep/__init__)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
# Names MLflow reads as "a CI or a test run" and then disables telemetry by itself; a user's shell has none.
CI_MARKERS = ("PYTEST_CURRENT_TEST", "GITHUB_ACTIONS", "CI", "CIRCLECI", "GITLAB_CI", "JENKINS_URL", "TRAVIS",
              "TF_BUILD", "BITBUCKET_BUILD_NUMBER", "CODEBUILD_BUILD_ARN", "BUILDKITE", "TEAMCITY_VERSION")  # fmt: skip
PROBE = (
    "import sweep.tracking, os\n"
    "from mlflow.telemetry.client import get_telemetry_client\n"
    "print(os.environ.get('MLFLOW_DISABLE_TELEMETRY'), get_telemetry_client() is None)\n"
)


def _probe(**extra: str) -> str:
    env = {
        k: v
        for k, v in os.environ.items()
        if k not in CI_MARKERS and k not in ("MLFLOW_DISABLE_TELEMETRY", "DO_NOT_TRACK")
    }
    env.update(PYTHONPATH=str(REPO) + os.pathsep + env.get("PYTHONPATH", ""), **extra)
    p = subprocess.run([sys.executable, "-c", PROBE], env=env, capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    return p.stdout.split()


def test_a_process_of_the_sweep_runs_no_telemetry_client():
    assert _probe() == ["true", "True"]


@pytest.mark.parametrize("value", ["false", "true"])
def test_the_users_own_setting_is_kept(value):
    assert _probe(MLFLOW_DISABLE_TELEMETRY=value)[0] == value
