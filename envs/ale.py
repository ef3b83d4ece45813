"""The Atari 2600 emulator as the paper's agents see it (Sec. 4.2.2): protocols, ROMs, and the episode adapter.

Protocols (``TrialConfig.protocol``):

* ``paper`` (default): frame skip 5, no sticky actions, the full 18-action set, episodes capped at
  18,000 frames, as in the paper and its Atari reference [2];
* ``machado2018``: the same with sticky actions (repeat probability 0.25), as Machado et al. (2018)
  recommend.

Each agent step is one ``ale.act`` (5 frames), the screen, and the avatar (``envs.avatar.AvatarLocator``,
contingency by sparse emulator probes).
"""

from __future__ import annotations

import numpy as np

from envs.ale_protocols import PROTOCOLS, is_atari
from envs.avatar import AvatarLocator
from envs.errors import EnvError
from features import atari as fa

__all__ = ["PROTOCOLS", "is_atari", "rom_name", "make_ale", "ale_for_rom", "AtariEpisodes"]


def rom_name(env_id: str) -> str:
    """The ROM of a gymnasium ``ALE/<Game>-v5`` id, e.g. ``ALE/SpaceInvaders-v5`` -> ``space_invaders``."""
    import ale_py
    import gymnasium as gym

    gym.register_envs(ale_py)
    if env_id not in gym.envs.registry:
        raise EnvError("env_id", f"unknown Atari environment {env_id!r} (expected e.g. ALE/Pong-v5)")
    return gym.spec(env_id).kwargs["game"]


def make_ale(env_id: str, protocol: str, seed: int):
    """An ``ale_py.ALEInterface`` with the ROM of ``env_id`` loaded under ``protocol``."""
    return ale_for_rom(rom_name(env_id), protocol, seed)


def ale_for_rom(rom: str, protocol: str = "paper", seed: int = 0):
    """An ``ale_py.ALEInterface`` with ROM ``rom`` (e.g. ``breakout``) loaded under ``protocol``."""
    from ale_py import ALEInterface, LoggerMode, roms

    if protocol not in PROTOCOLS:
        raise EnvError("protocol", f"must be one of {', '.join(PROTOCOLS)}; got {protocol!r}")
    settings = PROTOCOLS[protocol]
    ALEInterface.setLoggerMode(LoggerMode.Error)
    ale = ALEInterface()
    ale.setInt("random_seed", int(seed % (2**31 - 1)))
    ale.setInt("frame_skip", settings["frame_skip"])
    ale.setFloat("repeat_action_probability", settings["repeat_action_probability"])
    ale.setInt("max_num_frames_per_episode", settings["max_episode_frames"])
    ale.loadROM(roms.get_rom_path(rom))
    return ale


class AtariEpisodes:
    """The ALE as an ``trials.episodes.EpisodeEnv``: screens and located avatars for ``AtariAgent``.

    ``start()`` begins a phase (training, then evaluation): the locator's step counter restarts at 0,
    so that its sparse probes fall on the same steps in every run of the same config.
    """

    def __init__(self, ale, actions, locator: AvatarLocator, sticky: bool, env_id: str) -> None:
        self.ale, self.actions, self.locator, self.sticky = ale, actions, locator, sticky
        rows, cols = ale.getScreenDims()[0], ale.getScreenDims()[1]
        if cols != fa.SCREEN_COLS or rows < fa.SCREEN_ROWS:
            raise RuntimeError(f"{env_id}: a {rows} x {cols} screen; the features need 210 x 160")
        # Some ROMs are taller than 210 rows; the features see the top 210 (envs.avatar.play_screen).
        self.full = np.zeros((rows, cols), dtype=np.uint8)
        self.screen = self.full[: fa.SCREEN_ROWS]
        self.k = 0
        self.last = None

    def start(self) -> AtariEpisodes:
        self.k = 0
        return self

    def reset(self) -> tuple:
        self.ale.reset_game()
        self.locator.reset()
        self.ale.getScreen(self.full)
        return self.screen, self.locator.locate(self.k, screen=self.screen)

    def act(self, action: int) -> tuple[float, bool, bool]:
        self.last = self.actions[action]
        reward = float(self.ale.act(self.last))
        self.k += 1
        return reward, self.ale.game_over(with_truncation=False), self.ale.game_truncated()

    def observe(self) -> tuple:
        self.ale.getScreen(self.full)
        last_action = self.last if self.sticky else None
        return self.screen, self.locator.locate(self.k, screen=self.screen, last_action=last_action)
