"""Experiments that measure the learner against theory (no Ray, no MLflow): ``experiments.theory``."""
