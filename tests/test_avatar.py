"""Tests of contingency-aware avatar location (envs/avatar.py)."""

from __future__ import annotations

import numpy as np
import pytest

from envs.avatar import AvatarLocator, bounding_box, colour_median, contingent_region, random_play

NOOP, FIRE, UP, RIGHT, LEFT, DOWN = range(6)


class BlockGame:
    """A stand-in emulator: a 6 x 8 block of colour 40 moved 3 px per frame by the joystick, and a
    static block of the same colour far away.  With ``frozen`` the joystick does nothing."""

    def __init__(self, frozen: bool = False) -> None:
        self.row, self.col, self.frame = 100, 60, 0
        self.frozen = frozen

    def getInt(self, key: str) -> int:  # noqa: N802 (ALE's API)
        assert key == "frame_skip"
        return 5

    def cloneState(self, include_rng: bool = False):  # noqa: N802
        return self.row, self.col, self.frame

    def restoreState(self, state) -> None:  # noqa: N802
        self.row, self.col, self.frame = state

    def act(self, action: int) -> int:
        if not self.frozen:
            step = 3 * 5
            self.col += step * ((action == RIGHT) - (action == LEFT))
            self.row += step * ((action == DOWN) - (action == UP))
        self.frame += 5
        return 0

    def getScreen(self) -> np.ndarray:  # noqa: N802
        s = np.zeros((210, 160), dtype=np.uint8)
        s[self.row : self.row + 6, self.col : self.col + 8] = 80
        s[20:26, 140:148] = 80  # a distractor: same colour, not controlled
        return s


def test_helpers():
    a = np.zeros((210, 160), dtype=np.uint8)
    a[10:12, 30:35] = 6
    b = a.copy()
    b[10:12, 30:35] = 7  # palette 7 and 6 are the same colour: no difference
    b[50, 60] = 9
    region = contingent_region(a, b)
    assert region.sum() == 1 and region[50, 60]
    assert bounding_box(region) == (50, 51, 60, 61)
    assert bounding_box(region, margin=100) == (0, 151, 0, 160)
    assert bounding_box(np.zeros_like(region)) is None
    s = np.zeros((210, 160), dtype=np.uint8)
    s[[3, 4, 9], [7, 8, 20]] = 2
    assert colour_median(s, 1, (0, 210, 0, 160)) == (4, 8)
    assert colour_median(s, 1, (0, 210, 0, 160), ignore=s == 2) is None
    assert colour_median(s, 5, (0, 210, 0, 160)) is None


def test_block_game_is_found_tracked_and_left_untouched():
    game = BlockGame()
    loc = AvatarLocator(game, list(range(18)), probe_every=4)
    assert loc.locate(0, game.getScreen()) == (102, 63)  # lower median of the block's pixels
    assert (game.row, game.col, game.frame) == (100, 60, 0)
    assert loc.frames_per_step == 10  # LEFT then RIGHT, one 5-frame act each
    game.act(RIGHT)
    assert loc.locate(1, game.getScreen()) == (102, 78)  # tracked, no probe
    assert loc.probes == 1
    game.act(UP)
    game.act(UP)
    assert loc.locate(2, game.getScreen()) == (72, 78)  # lost (moved 30 px), found again by a probe
    assert loc.probes == 2


def test_frozen_game_gives_none():
    game = BlockGame(frozen=True)
    loc = AvatarLocator(game, list(range(18)), probe_every=4)
    assert loc.locate(0, game.getScreen()) is None
    assert loc.locate(1, game.getScreen()) is None
    assert loc.probes == 1  # both pairs tried once, nothing to track afterwards
    assert loc.probe_frames == 40  # two acts of each pair, both pairs


def make_ale(game: str, sticky: float = 0.0, seed: int = 0):
    from envs.ale import ale_for_rom

    return ale_for_rom(game, "machado2018" if sticky else "paper", seed)


def sprite_position(screen: np.ndarray, colour: int, rows: slice, cols: slice) -> tuple[float, float] | None:
    """Median pixel of ``colour`` in a band of the screen: the checked sprite's true position."""
    r, c = np.nonzero((screen[rows, cols] >> 1) == colour)
    if r.size == 0:
        return None
    return rows.start + float(np.median(r)), cols.start + float(np.median(c))


# (game, sprite colour, band holding the sprite): Breakout's paddle (palette 70, rows 189-192,
# inside the walls at columns 8-151) and Space Invaders' cannon (palette 196, rows 185-194).
SPRITES = [
    ("breakout", 35, slice(185, 196), slice(8, 152)),
    ("space_invaders", 98, slice(180, 195), slice(0, 160)),
]


@pytest.mark.parametrize(("game", "colour", "rows", "cols"), SPRITES, ids=[s[0] for s in SPRITES])
def test_avatar_is_the_players_sprite(game, colour, rows, cols):
    ale = make_ale(game)
    actions = ale.getLegalActionSet()
    loc = AvatarLocator(ale, actions, probe_every=8)
    errors, visible, found = [], 0, 0
    for screen, pos in random_play(ale, loc, 160, np.random.default_rng(1)):
        truth = sprite_position(screen, colour, rows, cols)
        if truth is not None:
            visible += 1
            if pos is not None:
                found += 1
                errors.append((abs(pos[0] - truth[0]), abs(pos[1] - truth[1])))
    errors = np.array(errors)
    # Found on most steps where the sprite shows (it is not controllable during respawns).
    assert visible >= 80 and found >= 0.75 * visible
    # The sprite's row within 2 px (the ball, of the paddle's colour, sometimes crosses the
    # band and moves either median) and its column within 8 px, half the paddle's width.
    assert np.mean(errors[:, 0] <= 2) >= 0.95
    assert np.mean(errors[:, 1] <= 8) >= 0.9
    assert 0 < loc.frames_per_step <= 3


def trajectory(ale, steps: int, locator: AvatarLocator | None, pass_last_action: bool) -> list[tuple]:
    actions = ale.getLegalActionSet()
    rng = np.random.default_rng(3)
    trace, last = [], None
    for step in range(steps):
        screen = ale.getScreen()
        if locator is not None:
            locator.locate(step, screen, last if pass_last_action else None)
        last = actions[rng.integers(len(actions))]
        reward = ale.act(last)
        trace.append((reward, ale.lives(), ale.getFrameNumber(), ale.getRAM().tobytes(), screen.tobytes()))
    return trace


def test_probing_does_not_change_the_trajectory():
    # The protocol (repeat_action_probability = 0): probing every other step changes nothing.
    plain = trajectory(make_ale("breakout"), 50, None, False)
    ale = make_ale("breakout")
    probed = trajectory(ale, 50, AvatarLocator(ale, ale.getLegalActionSet(), probe_every=2), False)
    assert probed == plain


def test_probing_under_sticky_actions_needs_the_last_action():
    # cloneState(include_rng=True) restores the RNG but not the sticky-action memory; passing
    # the previous action restores that too.
    plain = trajectory(make_ale("breakout", sticky=0.25), 50, None, False)
    ale = make_ale("breakout", sticky=0.25)
    kept = trajectory(ale, 50, AvatarLocator(ale, ale.getLegalActionSet(), probe_every=2), True)
    assert kept == plain
    ale = make_ale("breakout", sticky=0.25)
    perturbed = trajectory(ale, 50, AvatarLocator(ale, ale.getLegalActionSet(), probe_every=2), False)
    assert perturbed != plain  # the comparison above can see a perturbation
