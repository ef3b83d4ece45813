"""Environments: compiled Mountain Car and Acrobot dynamics, the gymnasium registry, the ALE and its avatar."""
