"""The ALE as a trial's configuration sees it: which ids are Atari games, the protocols, the action set.

Plain data, without the emulator, the avatar or the feature kernels (``envs.ale`` holds those), so that
``trials.config`` and ``trials.plan`` can check a setting without importing them.
"""

from __future__ import annotations

__all__ = ["PROTOCOLS", "ATARI_ACTIONS", "is_atari"]

PROTOCOLS = {
    "paper": dict(frame_skip=5, repeat_action_probability=0.0, max_episode_frames=18_000),
    "machado2018": dict(frame_skip=5, repeat_action_probability=0.25, max_episode_frames=18_000),
}
"""Each protocol's emulator settings (``envs.ale.ale_for_rom`` applies them)."""

ATARI_ACTIONS = 18
"""Both protocols give the agent the ALE's full action set (``ale.getLegalActionSet()``), as the paper does."""


def is_atari(env_id: str) -> bool:
    """True for the ALE's gymnasium ids (``ALE/<Game>-v5``)."""
    return env_id.startswith("ALE/")
