"""Random play per game, the level the Atari learning tests are read against: drawn once, kept in the report.

A game's random play is a pure function of the game, the protocol, the seed, the number of episodes and
the emulator (``trials.baselines.random_agent_atari``), and costs 5 to 40 CPU-seconds a game: Freeway's
episodes run to the time limit.  ``random_play.csv`` in the report's directory keeps every episode drawn,
so that the test against random play can be checked from the committed files alone, and so that the
next report into the same directory reuses a game's episodes instead of drawing them again.  They are
reused only when every one of those inputs matches, ale-py's version included; otherwise they are drawn
again and the file is rewritten.
"""

from __future__ import annotations

from importlib.metadata import version
from pathlib import Path

import numpy as np
import pandas as pd

__all__ = ["RANDOM_PLAY_FILE", "RANDOM_PLAY_COLUMNS", "random_play"]

RANDOM_PLAY_FILE = "random_play.csv"
RANDOM_PLAY_COLUMNS = ["env_id", "protocol", "seed", "ale_py", "episode", "score", "length"]


def _kept(path: Path) -> pd.DataFrame:
    """The episodes a previous report kept, or none if the file is absent or not in this format."""
    if path.is_symlink() or not path.is_file():  # read only a file the report wrote, as it writes (sweep.safe_files)
        return pd.DataFrame(columns=RANDOM_PLAY_COLUMNS)
    try:
        kept = pd.read_csv(path, dtype={"env_id": str, "protocol": str, "ale_py": str})
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError):
        return pd.DataFrame(columns=RANDOM_PLAY_COLUMNS)
    if list(kept.columns) != RANDOM_PLAY_COLUMNS:
        return pd.DataFrame(columns=RANDOM_PLAY_COLUMNS)
    return kept


def random_play(
    env_ids: list[str], episodes: int, protocol: str, out: Path, seed: int = 0
) -> tuple[dict[str, np.ndarray], pd.DataFrame, list[str]]:
    """Every game's random-play scores, reused from ``out / RANDOM_PLAY_FILE`` where they match.

    Returns the scores per game, the table to write back (one row per episode, in ``RANDOM_PLAY_COLUMNS``)
    and the games whose episodes were reused.
    """
    from trials.baselines import random_agent_atari  # ale-py only when random play is drawn

    ale_py = version("ale-py")
    kept = _kept(out / RANDOM_PLAY_FILE)
    inputs = {"protocol": protocol, "seed": seed, "ale_py": ale_py}
    scores, rows, reused = {}, [], []
    for env_id in sorted(env_ids):
        g = kept[kept["env_id"] == env_id]
        same = len(g) == episodes and all((g[c].astype(str) == str(v)).all() for c, v in inputs.items())
        if same and (np.sort(g["episode"].to_numpy()) == np.arange(episodes)).all():
            g = g.sort_values("episode")
            s, lengths = g["score"].to_numpy(dtype=float), g["length"].to_numpy(dtype=np.int64)
            reused.append(env_id)
        else:
            s, lengths = random_agent_atari(env_id, episodes, protocol, seed)
        scores[env_id] = s
        played = {"episode": np.arange(episodes), "score": s, "length": lengths}
        rows.append(pd.DataFrame({"env_id": env_id, **inputs, **played}))
    table = pd.concat(rows, ignore_index=True) if rows else pd.DataFrame(columns=RANDOM_PLAY_COLUMNS)
    return scores, table[RANDOM_PLAY_COLUMNS], reused
