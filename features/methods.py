"""The hash methods by name, and the bound on their keys, without the kernels (``features.hashing``).

Plain data, so that ``trials.config`` can check a ``hashing`` setting without importing numba.
"""

from __future__ import annotations

__all__ = ["METHODS", "MERSENNE_P"]

METHODS = ("none", "standard", "tug_of_war", "dependent_sign")
"""In the order of their codes in the compiled kernels (``features.hashing.METHOD_CODES``)."""
MERSENNE_P = (1 << 61) - 1
"""The prime of the hash families' field, GF(2^61 - 1): every key must be below it."""
