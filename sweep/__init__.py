"""The sweep service: sweep files, the Ray driver, MLflow tracking and reports."""

import os

# MLflow 3 starts a telemetry thread in every process that imports it.  Without a network (an
# air-gapped cluster, this machine) that thread fails to fetch its configuration and deletes an
# environment variable while the HTTP client of the main thread iterates ``os.environ``: the trial's
# request then fails with KeyError('_MLFLOW_TELEMETRY_SESSION_ID') (6 of 64 trials with 64 concurrent
# writers, ``benchmarks.logging_load``), and the attempt is lost and retried.  Off, before any module
# of this package imports MLflow, unless the user set it.
os.environ.setdefault("MLFLOW_DISABLE_TELEMETRY", "true")
