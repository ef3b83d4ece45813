"""Draw where the contingency-aware avatar locator puts the avatar, on real frames, to check by eye.

Run ``python -m benchmarks.avatar_gallery [--games alien,gopher] [--steps 400] [--out FILE.png]``.

For each game a uniformly random policy plays ``--steps`` agent steps under the paper-era protocol
while an ``envs.avatar.AvatarLocator`` runs.  Three frames where the avatar was located, spread
over the run, are drawn with a cross at the located position; the panel title gives the fraction
of steps on which it was found.  The locator has no per-game code, so any game in ale-py can be
named; the default games are ones the test suite does not use.
"""

from __future__ import annotations

import argparse

import numpy as np

from envs.ale import ale_for_rom
from envs.avatar import AvatarLocator, random_play

DEFAULT_GAMES = ("alien", "centipede", "demon_attack", "gopher", "kangaroo", "road_runner")
FRAMES_PER_GAME = 3


def located_frames(game: str, steps: int, seed: int) -> tuple[list[tuple[np.ndarray, tuple[int, int]]], float]:
    """Play ``steps`` random agent steps; return (RGB frame, avatar) pairs and the found fraction."""
    ale = ale_for_rom(game, "paper", seed)
    loc = AvatarLocator(ale, ale.getLegalActionSet())
    found: list[tuple[np.ndarray, tuple[int, int]]] = []
    n_found = 0
    for screen, pos in random_play(ale, loc, steps, np.random.default_rng(seed)):
        if pos is not None:
            n_found += 1
            found.append((ale.getScreenRGB()[: screen.shape[0]], pos))
    picks = np.linspace(len(found) // 4, len(found) - 1, FRAMES_PER_GAME).astype(int) if found else []
    return [found[i] for i in picks], n_found / steps


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--games", default=",".join(DEFAULT_GAMES), help="comma-separated ALE ROM names")
    parser.add_argument("--steps", type=int, default=400, help="agent steps (5 frames each) per game")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="avatar_gallery.png", help="PNG to write")
    args = parser.parse_args(argv)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    games = args.games.split(",")
    fig, axes = plt.subplots(len(games), FRAMES_PER_GAME, figsize=(2.2 * FRAMES_PER_GAME, 2.9 * len(games)))
    axes = np.atleast_2d(axes)
    for row, game in zip(axes, games, strict=True):
        frames, fraction = located_frames(game, args.steps, args.seed)
        print(f"{game:16s} avatar found on {fraction:.0%} of {args.steps} steps")
        for j, ax in enumerate(row):
            ax.set_xticks([])
            ax.set_yticks([])
            if j < len(frames):
                rgb, (r, c) = frames[j]
                ax.imshow(rgb, interpolation="nearest")
                ax.plot([c], [r], marker="+", markersize=18, markeredgewidth=2, color="red")
                ax.plot([c], [r], marker="o", markersize=14, fillstyle="none", color="white")
            if j == 0:
                ax.set_title(f"{game} (found {fraction:.0%})", fontsize=9, loc="left")
    fig.suptitle("Located avatar (red cross), random play, no per-game code", fontsize=10)
    fig.tight_layout()
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
