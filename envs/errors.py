"""The one error the environments raise."""

from __future__ import annotations

__all__ = ["EnvError"]


class EnvError(ValueError):
    """An environment cannot be made as asked; ``key`` names the setting (``env_id``, ``env_kwargs``, ``protocol``).

    ``trials`` turns it into the ``ConfigError`` of the same key, which the CLIs report with exit 2.
    """

    def __init__(self, key: str, reason: str) -> None:
        super().__init__(f"{key}: {reason}")
        self.key = key
        self.reason = reason
