"""The sweep service: sweep files, the Ray driver, MLflow tracking and reports."""
