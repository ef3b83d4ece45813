"""Game-independent player-avatar location by contingency awareness.

Bellemare, Veness & Bowling, *Sketch-Based Linear Value Function Approximation*, NIPS 2012,
Sec. 4.2.2: "We used models of contingency awareness to locate the player avatar [2]", where
[2] is Bellemare, Veness & Bowling, *Investigating contingency awareness using Atari 2600
games*, AAAI 2012: the avatar is the part of the screen whose next content depends on the
agent's action.  The relative features of ``features.atari`` are laid out around its position.

Method (no per-game code, no RAM addresses).  [2] learns a model of which screen regions the
action influences; we measure that influence directly, by asking the emulator:

1. *Probe*: save the emulator state (``cloneState(include_rng=True)``), play action ``a`` for
   one ``act`` (``frame_skip`` frames) and take the screen, restore, do the same for the
   opposite action ``b``; the pixels whose colour differs between the two screens are the
   *contingent region*.  If it is empty, both branches are played one more act, up to
   ``lookahead`` frames (Breakout's paddle leaves a wall only after ~10 frames).  A region
   larger than ``max_region`` of the screen is rejected (UP/DOWN change the scrolling speed in
   River Raid and Enduro, and with it the whole screen).  Pairs are (LEFT, RIGHT), then
   (UP, DOWN), the one that worked last time first.  Finally the state is restored.
2. *Avatar colour*: the commonest colour of the region's pixels in the two probe screens,
   other than the local background (the commonest colour of the current screen around the
   region).
3. *Position*: the median (row, col) of the avatar colour's pixels in the current screen,
   within the region's bounding box widened by ``margin`` (the region is seen a few frames
   ahead; the current screen gives the position now).
4. *Tracking*: probes run every ``probe_every`` agent steps; in between the position is the
   median of the avatar colour's pixels within ``track_radius`` of the last position, ignoring
   pixels that had that colour outside the avatar's box at the last probe (walls, score
   digits).  No emulation is needed.  If nothing is found the avatar is lost and is probed for
   at once.

A step with no contingent region (intro screens, death animations, games where neither pair
moves anything) gives ``None``: the features then have no relative part.  The cost, in emulator
frames per agent step, is ``probe_frames / calls``; docs/atari_features.md reports it.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field

import numba as nb
import numpy as np

__all__ = [
    "AvatarLocator",
    "contingent_region",
    "bounding_box",
    "avatar_colour",
    "colour_median",
    "play_screen",
    "random_play",
]

SCREEN_SHAPE = (210, 160)

# ale_py.Action values (the full 18-action set): the probe pairs are opposite joystick moves.
_UP, _RIGHT, _LEFT, _DOWN = 2, 3, 4, 5  # the ALE's action codes
PROBE_PAIRS = ((_LEFT, _RIGHT), (_UP, _DOWN))

Box = tuple[int, int, int, int]  # rows [r0, r1), cols [c0, c1)


def contingent_region(screen_a: np.ndarray, screen_b: np.ndarray) -> np.ndarray:
    """Boolean mask of the pixels whose colour differs between the outcomes of two actions."""
    return (np.asarray(screen_a) >> 1) != (np.asarray(screen_b) >> 1)


def bounding_box(mask: np.ndarray, margin: int = 0) -> Box | None:
    """Bounding box (r0, r1, c0, c1) of a boolean mask, widened by ``margin`` and clipped."""
    rows = np.flatnonzero(mask.any(axis=1))
    if rows.size == 0:
        return None
    cols = np.flatnonzero(mask.any(axis=0))
    h, w = mask.shape
    return (
        max(int(rows[0]) - margin, 0),
        min(int(rows[-1]) + 1 + margin, h),
        max(int(cols[0]) - margin, 0),
        min(int(cols[-1]) + 1 + margin, w),
    )


def avatar_colour(
    screen: np.ndarray, screen_a: np.ndarray, screen_b: np.ndarray, region: np.ndarray, margin: int
) -> int | None:
    """The avatar's colour: the commonest colour of ``region`` in the two probe screens that is
    not the local background (the commonest colour of ``screen`` in the widened region box)."""
    box = bounding_box(region, margin)
    if box is None:
        return None
    r0, r1, c0, c1 = box
    local = np.bincount((screen[r0:r1, c0:c1] >> 1).ravel(), minlength=128)
    background = int(np.argmax(local))
    counts = np.bincount((screen_a[region] >> 1), minlength=128) + np.bincount((screen_b[region] >> 1), minlength=128)
    counts[background] = 0
    if counts.max() == 0:
        return None
    return int(np.argmax(counts))


@nb.njit(cache=True)
def _colour_median(screen, colour, r0, r1, c0, c1, ignore):
    """Lower-median (row, col) of the pixels of ``colour`` in rows [r0, r1), cols [c0, c1) and
    not in ``ignore``, by histograms of rows and columns; (-1, -1) if there are none."""
    row_hist = np.zeros(r1 - r0, dtype=np.int64)
    col_hist = np.zeros(c1 - c0, dtype=np.int64)
    n = 0
    for r in range(r0, r1):
        for c in range(c0, c1):
            if (screen[r, c] >> 1) == colour and not ignore[r, c]:
                row_hist[r - r0] += 1
                col_hist[c - c0] += 1
                n += 1
    if n == 0:
        return -1, -1
    k = (n - 1) // 2
    row = 0
    acc = row_hist[0]
    while acc <= k:
        row += 1
        acc += row_hist[row]
    col = 0
    acc = col_hist[0]
    while acc <= k:
        col += 1
        acc += col_hist[col]
    return r0 + row, c0 + col


_NO_IGNORE = np.zeros(SCREEN_SHAPE, dtype=np.bool_)


def colour_median(
    screen: np.ndarray, colour: int, box: Box, ignore: np.ndarray | None = None
) -> tuple[int, int] | None:
    """Lower-median (row, col) of the pixels of ``colour`` inside ``box`` and not in the boolean
    mask ``ignore``, or None if there are none.  Compiled: it runs on every tracked step."""
    r0, r1, c0, c1 = box
    row, col = _colour_median(screen, int(colour), r0, r1, c0, c1, _NO_IGNORE if ignore is None else ignore)
    if row < 0:
        return None
    return int(row), int(col)


def play_screen(ale) -> np.ndarray:
    """The ALE screen's top 210 rows: the 210 x 160 frame the features are defined on.

    Most ROMs give 210 rows.  Carnival (214), Pooyan (220) and Journey Escape (230) give more, and
    the rows past 210 are dropped, so that every game has the same feature space (Sec. 4.2.2).
    """
    return ale.getScreen()[: SCREEN_SHAPE[0]]


def _action_code(action) -> int:
    """The integer code of an ``ale_py.Action`` (which does not convert with ``int``) or an int."""
    return int(getattr(action, "value", action))


@dataclass
class AvatarLocator:
    """Locate the player avatar on the current screen of ``ale`` by contingency (module docstring).

    The real trajectory of ``ale`` is not changed by probing: states are cloned with the RNG and
    restored.  Two caveats of ale-py 0.12 that the caller must respect:

    * ``restoreState`` does not restore the frame buffer: after a probe, ``ale.getScreen()``
      returns the last *probe* frame until the next real ``act``.  Take the screen before
      calling ``locate`` and pass it in (the features must be computed from that screen).
    * The ALE state does not hold the sticky-action memory (the previous action), so with
      ``repeat_action_probability > 0`` pass ``last_action`` (the agent's previous action): it
      is replayed once before the final restore, which costs ``frame_skip`` more frames a probe.
      The paper's protocol uses ``repeat_action_probability = 0``, where neither is needed.

    :param ale: an ``ale_py.ALEInterface`` with a ROM loaded.
    :param actions: the agent's action set (e.g. ``ale.getLegalActionSet()``, the full 18); only
        the probe pairs whose both actions are in it are used.
    :param probe_every: probe on agent steps ``step_index % probe_every == 0`` and when tracking
        loses the avatar; track by colour in between.
    :param lookahead: at most this many emulator frames each probe action is played for, in
        whole ``act`` calls of the ALE's ``frame_skip`` (rounded up); the two outcomes are
        compared after every act and the probe stops at the first usable region.
    :param margin: pixels added around the contingent region when looking for the avatar.
    :param track_radius: (rows, cols) half-size of the tracking window around the last position;
        it must exceed the avatar's motion in one agent step (Breakout's paddle: up to ~25 px).
    :param max_region: largest accepted contingent region, as a fraction of the screen.
    """

    ale: object
    actions: Sequence[int]
    probe_every: int = 16
    lookahead: int = 10
    margin: int = 8
    track_radius: tuple[int, int] = (24, 24)
    max_region: float = 0.1
    position: tuple[int, int] | None = field(default=None, init=False)
    colour: int | None = field(default=None, init=False)
    calls: int = field(default=0, init=False)
    probes: int = field(default=0, init=False)
    probe_frames: int = field(default=0, init=False)

    def __post_init__(self) -> None:
        if self.probe_every < 1 or self.lookahead < 1:
            raise ValueError("probe_every and lookahead must be >= 1")
        available = {_action_code(a) for a in self.actions}
        self._pairs = [p for p in PROBE_PAIRS if p[0] in available and p[1] in available]
        self._frames_per_act = max(int(self.ale.getInt("frame_skip")), 1)
        self._acts = -(-int(self.lookahead) // self._frames_per_act)
        self._distractors = np.zeros(SCREEN_SHAPE, dtype=bool)
        self._last_pair = 0

    def reset(self) -> None:
        """Forget the tracked avatar (e.g. at a new episode); the cost counters are kept."""
        self.position = None
        self.colour = None
        self._distractors = np.zeros(SCREEN_SHAPE, dtype=bool)

    @property
    def frames_per_step(self) -> float:
        """Emulator frames spent probing per ``locate`` call so far."""
        return self.probe_frames / max(self.calls, 1)

    def locate(
        self, step_index: int, screen: np.ndarray | None = None, last_action: int | None = None
    ) -> tuple[int, int] | None:
        """The avatar's (row, col) pixel position on the current screen, or None.

        :param step_index: the agent step within the episode (0 at its start): probes run when
            it is a multiple of ``probe_every``.
        :param screen: the current screen (``ale.getScreen()`` before this call; see the class
            docstring for why it should be passed).
        :param last_action: the agent's previous action, needed only under sticky actions.
        """
        self.calls += 1
        if screen is None:
            screen = play_screen(self.ale)
        if step_index % self.probe_every == 0:
            return self.probe(screen, last_action)
        if self.position is None or self.colour is None:
            return None
        self.position = self._track(screen)
        if self.position is None:
            # Lost (moved too far, or hidden): one probe now; if it finds nothing, wait for the
            # next scheduled probe rather than probing on every step.
            return self.probe(screen, last_action)
        return self.position

    def probe(self, screen: np.ndarray | None = None, last_action: int | None = None) -> tuple[int, int] | None:
        """Probe the emulator now, update the tracked colour and position, and return the position."""
        if screen is None:
            screen = play_screen(self.ale)
        self.probes += 1
        self.position = None
        self.colour = None
        found = self._contingent(last_action)
        if found is None:
            return None
        region, screen_a, screen_b = found
        colour = avatar_colour(screen, screen_a, screen_b, region, self.margin)
        if colour is None:
            return None
        box = bounding_box(region, self.margin)
        pos = colour_median(screen, colour, box)
        if pos is None:
            # The avatar's colour shows only after the probe actions: use the region itself.
            rows, cols = np.nonzero(region)
            pos = int(np.median(rows)), int(np.median(cols))
        # Other objects of the avatar's colour outside its box (walls, score digits, bricks)
        # would pull the tracked median; tracking ignores the pixels they cover now.
        distractors = (screen >> 1) == colour
        distractors[box[0] : box[1], box[2] : box[3]] = False
        self._distractors = distractors
        self.colour = colour
        self.position = pos
        return pos

    def _contingent(self, last_action: int | None) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """(region, screen after a, screen after b) of the first probe pair with a usable region.

        The pair that worked last is tried first (Freeway's chicken only moves UP/DOWN), and
        each pair is compared after every ``act`` up to ``lookahead`` frames, stopping at the
        first usable region: one act usually shows the avatar moving, but some avatars respond
        late (Breakout's paddle leaving a wall).
        """
        ale = self.ale
        state = ale.cloneState(include_rng=True)
        limit = self.max_region * SCREEN_SHAPE[0] * SCREEN_SHAPE[1]
        found = None
        try:
            for index in self._pair_order():
                a, b = self._pairs[index]
                state_a = state_b = state
                for j in range(self._acts):
                    more = j + 1 < self._acts
                    ale.restoreState(state_a)
                    ale.act(a)
                    screen_a = play_screen(ale)
                    if more:
                        state_a = ale.cloneState(include_rng=True)
                    ale.restoreState(state_b)
                    ale.act(b)
                    screen_b = play_screen(ale)
                    self.probe_frames += 2 * self._frames_per_act
                    region = contingent_region(screen_a, screen_b)
                    n = int(region.sum())
                    if 0 < n <= limit:
                        found = region, screen_a, screen_b
                        self._last_pair = index
                        break
                    if n > limit:
                        break  # a longer look only spreads the change further
                    if more:
                        state_b = ale.cloneState(include_rng=True)
                if found is not None:
                    break
        finally:
            ale.restoreState(state)
            if last_action is not None:
                # Leave the agent's previous action in the sticky-action memory, then rewind.
                ale.act(last_action)
                self.probe_frames += self._frames_per_act
                ale.restoreState(state)
        return found

    def _pair_order(self) -> list[int]:
        order = list(range(len(self._pairs)))
        if self._last_pair in order:
            order.remove(self._last_pair)
            order.insert(0, self._last_pair)
        return order

    def _track(self, screen: np.ndarray) -> tuple[int, int] | None:
        row, col = self.position
        dr, dc = self.track_radius
        h, w = SCREEN_SHAPE
        box = (max(row - dr, 0), min(row + dr + 1, h), max(col - dc, 0), min(col + dc + 1, w))
        return colour_median(screen, self.colour, box, self._distractors)


def random_play(
    ale, locator: AvatarLocator, steps: int, rng: np.random.Generator
) -> Iterator[tuple[np.ndarray, tuple[int, int] | None]]:
    """Play ``steps`` uniformly random actions with ``locator`` running, to inspect or test it.

    Yields ``(screen, avatar)`` before each action: the play screen (``play_screen``) and the
    located avatar or None. A lost game is reset, and so is the locator.
    """
    actions = locator.actions
    k = 0
    for _ in range(steps):
        screen = play_screen(ale)
        yield screen, locator.locate(k, screen)
        ale.act(actions[rng.integers(len(actions))])
        k += 1
        if ale.game_over():
            ale.reset_game()
            locator.reset()
            k = 0
