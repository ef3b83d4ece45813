"""How large a step each Atari configuration takes: k and ||phi~||^2 / k on the training games' screens.

    python -m benchmarks.atari_norms [--games Freeway,Seaquest,...] [--steps 600] [--every 20] [--seed 0]
                                     [--out docs/figures/atari_norms.csv]

The agent divides alpha by k, the number of active features (agents/atari.py), so one SARSA(0) update
moves Q(s, a) by alpha_eff * delta with alpha_eff = alpha * ||phi~||^2 / k.  Under tug-of-war hashing
||phi~||^2 / k is 1 in expectation; under standard hashing every collision adds, and its mean is
1 + (k - 1) / m.  A normalised step of 2 or more overshoots the error it corrects by more than the error
itself, the classic bound of the LMS rule, so alpha_eff predicts where an alpha diverges.

Screens come from uniformly random play under the paper's protocol, one every ``--every`` agent steps.
k is counted twice: with the absolute features only (no avatar found) and with the avatar-relative ones
too, the avatar put at a random position of the screen (the trials' locator finds it on some frames and
not on others, so their k lies between the two).  The ratios are over the full set (absolute + relative),
under one hash function per (method, m) (seed 7); their spread over hash functions is
``benchmarks.norm_spread``'s.  No timing: the figures do not depend on the machine.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

GAMES = ("Freeway", "Seaquest", "SpaceInvaders", "Asterix", "BeamRider")
SIZES = (1000, 5000, 20000)
METHODS = ("standard", "tug_of_war")
HASH_SEED = 7


def measure(game: str, steps: int, every: int, seed: int) -> dict:
    """k (absolute, absolute + relative) and the mean, min and max of ||phi~||^2 / k per (method, m)."""
    from benchmarks.norm_spread import norms_over_k
    from envs.ale import make_ale
    from envs.avatar import play_screen
    from features.atari import extract
    from features.hashing import Hasher

    rng = np.random.default_rng(seed)
    ale = make_ale(f"ALE/{game}-v5", "paper", seed)
    actions = ale.getLegalActionSet()
    hashers = {(h, m): Hasher(h, m, HASH_SEED) for h in METHODS for m in SIZES}
    k_abs, k_all, ratios = [], [], {key: [] for key in hashers}
    for step in range(steps):
        if ale.game_over():
            ale.reset_game()
        ale.act(actions[rng.integers(len(actions))])
        if step % every:
            continue
        screen = play_screen(ale)
        k_abs.append(extract(screen).size)
        ids = extract(screen, (int(rng.integers(0, 210)), int(rng.integers(0, 160))))
        k_all.append(ids.size)
        for key, hasher in hashers.items():
            ratios[key].append(float(norms_over_k(hasher, ids[None, :])[0]))
    row = {"game": game, "screens": len(k_all), "k_absolute": float(np.median(k_abs)), "k": float(np.median(k_all))}
    for (h, m), r in ratios.items():
        row[f"{h}_{m}_mean"] = float(np.mean(r))
        row[f"{h}_{m}_min"] = float(np.min(r))
        row[f"{h}_{m}_max"] = float(np.max(r))
    return row


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.atari_norms", description=__doc__.split("\n\n")[0])
    ap.add_argument("--games", default=",".join(GAMES), help="comma-separated game names (default: the training games)")
    ap.add_argument("--steps", type=int, default=600, help="agent steps of random play per game (default 600)")
    ap.add_argument("--every", type=int, default=20, help="take a screen every N agent steps (default 20)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the random play and the avatar positions")
    ap.add_argument("--out", default=None, help="write the table as CSV here")
    args = ap.parse_args(argv)
    for name in ("steps", "every"):
        if getattr(args, name) < 1:
            print(f"atari_norms: --{name}: must be at least 1; got {getattr(args, name)}", file=sys.stderr)
            return 2
    games = [g.strip() for g in args.games.split(",") if g.strip()]
    from envs.ale import EnvError, rom_name

    for g in games:
        try:
            rom_name(f"ALE/{g}-v5")
        except EnvError as err:
            print(f"atari_norms: --games: {err}", file=sys.stderr)
            return 2
    import pandas as pd

    table = pd.DataFrame([measure(g, args.steps, args.every, args.seed) for g in games])
    shown = table[["game", "screens", "k_absolute", "k"] + [f"{h}_{m}_mean" for h in METHODS for m in SIZES]]
    with pd.option_context("display.width", 200, "display.float_format", "{:.2f}".format):
        print("||phi~||^2 / k (mean over the screens), and k (median), on random-play screens")
        print(shown.to_string(index=False))
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        table.to_csv(args.out, index=False)
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
