"""Measure the Atari colour-pattern features and the avatar locator on real game frames.

Run ``python -m benchmarks.atari_features [--games breakout,pong] [--steps 300]``.

For each game a uniformly random policy plays ``--steps`` agent steps under the paper-era protocol
(frame skip 5, ``repeat_action_probability`` 0, the full 18 actions) while an ``AvatarLocator``
runs.  Reported per game:

* active features per step (Sec. 4.2.2 says 5,000 to 15,000): absolute only; with relative
  features on the steps where the avatar was found (as an agent would see them); with relative
  features on every step (twice the absolute count); and the same for the alternative ANCHORED
  window placement (NumPy reference, on every 10th frame);
* extraction cost per frame in microseconds (best of several passes over the frames, compiled
  calls with preallocated buffers): plain ``extract_into`` and incremental ``update_tiles`` +
  ``emit_ids`` (frames in play order), both with relative features, and tiles recomputed per
  frame; the two are checked to give identical ids on every frame;
* the avatar: fraction of steps found, emulator frames spent probing per agent step, wall time
  per ``locate`` call, and for Breakout and Space Invaders the error against the sprite found by
  its colour;
* the bare emulator's time per 5-frame agent step, for scale.

A table is printed, then one JSON line with every number.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from envs.avatar import AvatarLocator, colour_median
from features import atari

DEFAULT_GAMES = (
    "breakout",
    "space_invaders",
    "pong",
    "freeway",
    "seaquest",
    "asterix",
    "beam_rider",
    "ms_pacman",
    "enduro",
    "riverraid",
    "boxing",
    "qbert",
)

# Checkable sprites (colour = palette >> 1, rows, cols): Breakout's paddle, Space Invaders' cannon.
SPRITES = {
    "breakout": (35, slice(185, 196), slice(8, 152)),
    "space_invaders": (98, slice(180, 195), slice(0, 160)),
}


def make_ale(game: str, seed: int):
    from envs.ale import ale_for_rom

    return ale_for_rom(game, "paper", seed)


def sprite_position(screen: np.ndarray, game: str) -> tuple[float, float] | None:
    colour, rows, cols = SPRITES[game]
    r, c = np.nonzero((screen[rows, cols] >> 1) == colour)
    if r.size == 0:
        return None
    return rows.start + float(np.median(r)), cols.start + float(np.median(c))


def play(game: str, steps: int, seed: int, probe_every: int) -> dict:
    """Frames, avatar positions and costs of one random-policy run."""
    ale = make_ale(game, seed)
    actions = ale.getLegalActionSet()
    loc = AvatarLocator(ale, actions, probe_every=probe_every)
    rng = np.random.default_rng(seed)
    frames, avatars, errors = [], [], []
    t_locate = t_act = 0.0
    k = 0
    for _ in range(steps):
        screen = ale.getScreen()
        t0 = time.perf_counter()
        pos = loc.locate(k, screen)
        t1 = time.perf_counter()
        ale.act(actions[rng.integers(len(actions))])
        t2 = time.perf_counter()
        t_locate += t1 - t0
        t_act += t2 - t1
        frames.append(screen)
        avatars.append(pos)
        if game in SPRITES and pos is not None:
            truth = sprite_position(screen, game)
            if truth is not None:
                errors.append((abs(pos[0] - truth[0]), abs(pos[1] - truth[1])))
        k += 1
        if ale.game_over():
            ale.reset_game()
            loc.reset()
            k = 0
    return {
        "frames": frames,
        "avatars": avatars,
        "errors": np.array(errors).reshape(-1, 2),
        "locate_us": 1e6 * t_locate / steps,
        "emulator_us": 1e6 * t_act / steps,
        "probe_frames_per_step": loc.frames_per_step,
        "probes": loc.probes,
    }


def best_per_frame_us(run, n_frames: int, repeats: int) -> float:
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        run()
        best = min(best, time.perf_counter() - t0)
    return 1e6 * best / n_frames


def measure(game: str, steps: int, seed: int, probe_every: int, repeats: int) -> dict:
    run = play(game, steps, seed, probe_every)
    frames, avatars = run["frames"], run["avatars"]
    n = len(frames)
    out = np.empty(atari.MAX_ACTIVE, dtype=np.int64)
    rows = np.array([-1 if a is None else a[0] for a in avatars], dtype=np.int64)
    cols = np.array([-1 if a is None else a[1] for a in avatars], dtype=np.int64)

    absolute = np.array([atari.extract_into(f, -1, -1, out) for f in frames])
    as_used = np.array([atari.extract_into(f, int(r), int(c), out) for f, r, c in zip(frames, rows, cols, strict=True)])
    sample = frames[::10]
    anchored = np.array([len(atari.reference_ids(f, None, atari.ANCHORED)) for f in sample])

    # Identical ids, incremental and plain, on every frame.
    inc = atari.IncrementalExtractor()
    recomputed = []
    for f, a in zip(frames, avatars, strict=True):
        recomputed.append(inc.update(f))
        if not np.array_equal(inc.ids(a), atari.extract(f, a)):
            raise AssertionError(f"{game}: incremental and plain ids differ")

    def plain() -> None:
        for f in frames:
            atari.extract_into(f, 100, 80, out)

    def incremental() -> None:
        cache = atari.IncrementalExtractor()
        for f in frames:
            atari.update_tiles(f, cache.prev, cache.codes, cache.counts, cache.dirty, cache.scratch)
            atari.emit_ids(cache.codes, cache.counts, 100, 80, out)

    def incremental_update_only() -> None:
        cache = atari.IncrementalExtractor()
        for f in frames:
            atari.update_tiles(f, cache.prev, cache.codes, cache.counts, cache.dirty, cache.scratch)

    plain()
    incremental()
    errors = run["errors"]
    found = np.array([a is not None for a in avatars])
    return {
        "game": game,
        "steps": n,
        "active_absolute_mean": float(absolute.mean()),
        "active_absolute_min": int(absolute.min()),
        "active_absolute_max": int(absolute.max()),
        "active_as_used_mean": float(as_used.mean()),
        "active_with_relative_mean": float(2 * absolute.mean()),
        "active_with_relative_max": int(2 * absolute.max()),
        "anchored_absolute_mean": float(anchored.mean()),
        "anchored_with_relative_mean": float(2 * anchored.mean()),
        "plain_us": best_per_frame_us(plain, n, repeats),
        "incremental_us": best_per_frame_us(incremental, n, repeats),
        "incremental_update_us": best_per_frame_us(incremental_update_only, n, repeats),
        "tiles_recomputed_mean": float(np.mean(recomputed[1:])),
        "avatar_found": float(found.mean()),
        "avatar_probe_frames_per_step": run["probe_frames_per_step"],
        "avatar_locate_us": run["locate_us"],
        "emulator_us_per_step": run["emulator_us"],
        "avatar_error_rows_p90": float(np.percentile(errors[:, 0], 90)) if errors.size else None,
        "avatar_error_cols_p50": float(np.median(errors[:, 1])) if errors.size else None,
        "avatar_error_cols_p90": float(np.percentile(errors[:, 1], 90)) if errors.size else None,
    }


def format_table(results: list[dict]) -> str:
    head = (
        f"{'game':15s} {'abs':>6s} {'min':>6s} {'max':>6s} {'used':>6s} {'2xabs':>6s} {'anch':>6s} "
        f"{'plain':>6s} {'incr':>6s} {'upd':>6s} {'tiles':>5s} | {'found':>5s} {'fr/st':>5s} {'loc':>6s} "
        f"{'emu':>6s} {'err_r90':>7s} {'err_c50':>7s} {'err_c90':>7s}"
    )
    lines = [
        "active features per step: abs = absolute only (mean, min, max); used = with relative features when",
        "the avatar was found; 2xabs = with relative features always; anch = ANCHORED placement, absolute.",
        "us per frame: plain / incremental (update + emit, with relative) / update only; tiles recomputed.",
        "avatar: found fraction, probe frames per agent step, locate us, bare emulator us per step, error px.",
        head,
        "-" * len(head),
    ]

    def opt(v: float | None) -> str:
        return f"{v:7.1f}" if v is not None else f"{'-':>7s}"

    for r in results:
        lines.append(
            f"{r['game']:15s} {r['active_absolute_mean']:6.0f} {r['active_absolute_min']:6d} "
            f"{r['active_absolute_max']:6d} {r['active_as_used_mean']:6.0f} {r['active_with_relative_mean']:6.0f} "
            f"{r['anchored_absolute_mean']:6.0f} {r['plain_us']:6.1f} {r['incremental_us']:6.1f} "
            f"{r['incremental_update_us']:6.1f} {r['tiles_recomputed_mean']:5.0f} | {r['avatar_found']:5.2f} "
            f"{r['avatar_probe_frames_per_step']:5.2f} {r['avatar_locate_us']:6.0f} {r['emulator_us_per_step']:6.0f} "
            f"{opt(r['avatar_error_rows_p90'])} {opt(r['avatar_error_cols_p50'])} {opt(r['avatar_error_cols_p90'])}"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--games", default=",".join(DEFAULT_GAMES), help="comma-separated ALE ROM names")
    parser.add_argument("--steps", type=int, default=300, help="agent steps (5 frames each) per game")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--probe-every", type=int, default=16, help="AvatarLocator.probe_every")
    parser.add_argument("--repeats", type=int, default=5, help="timing passes; the best is kept")
    args = parser.parse_args(argv)
    # Compile (or load from cache) before timing anything.
    atari.extract(np.zeros((atari.SCREEN_ROWS, atari.SCREEN_COLS), dtype=np.uint8), (0, 0))
    atari.IncrementalExtractor().extract(np.zeros((atari.SCREEN_ROWS, atari.SCREEN_COLS), dtype=np.uint8))
    colour_median(np.zeros((atari.SCREEN_ROWS, atari.SCREEN_COLS), dtype=np.uint8), 0, (0, 1, 0, 1))
    results = [measure(g, args.steps, args.seed, args.probe_every, args.repeats) for g in args.games.split(",")]
    print(format_table(results))
    found_on = [r["game"] for r in results if r["avatar_found"] > 0.5]
    summary = {
        "games": results,
        "avatar_found_on": found_on,
        "active_as_used_mean": float(np.mean([r["active_as_used_mean"] for r in results])),
        "plain_us_mean": float(np.mean([r["plain_us"] for r in results])),
        "incremental_us_mean": float(np.mean([r["incremental_us"] for r in results])),
        "config": vars(args),
    }
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
