"""Fill numba's on-disk cache before the suite's processes start: ``python tests/warm_cache.py PART ...``.

Each part runs the smallest real call that compiles one family of cached kernels.  ``conftest.py`` runs
the parts in two processes at once, before pytest-xdist starts its workers.  Without this, on a clean
checkout, both workers and the Ray actors of their driver tests compile the same kernels at the same time
(the compiled episode loop alone costs about 45 s of CPU), which made the cold suite about two minutes
slower than a warm one.  On a warm cache each part only loads what is cached (about 2 s).
"""

from __future__ import annotations

import sys
from functools import partial


def _mountain_car(path: str) -> None:
    """A two-episode Mountain Car trial on one episode loop: ``compiled`` compiles the loop of
    ``trials.loops``; ``generic`` the learner's kernels one call at a time (``agents.sarsa``), as the
    gymnasium path calls them."""
    from trials.config import TrialConfig
    from trials.trial import run_trial

    run_trial(TrialConfig(env_id="MountainCar-v0", alpha=0.2, episodes=2, eval_episodes=1, seed=4, path=path))


def _atari() -> None:
    """The Atari agent, features and avatar probe (``agents.atari``, ``features.atari``, ``envs.avatar``)."""
    from trials.config import TrialConfig
    from trials.trial import run_trial

    config = TrialConfig(
        env_id="ALE/Breakout-v5", hashing="tug_of_war", m=1000, alpha=0.5, gamma=0.999, epsilon=0.05,
        lambda_=0.0, episodes=1, eval_episodes=0, max_frames=500,
    )  # fmt: skip
    run_trial(config)


def _bias() -> None:
    """Figure 1's replay kernels (``experiments.bias``)."""
    from experiments.bias import full_vector_values, generate_trajectory, replay_plan, run_chunk

    traj = generate_trajectory("MountainCar-v0", 40, alpha=0.01, epsilon=0.1, seed=0)
    q = full_vector_values(traj, replay_plan(traj, "per_action", 0.01, 1.0))
    run_chunk(traj, replay_plan(traj, "per_action", 0.01, 1.0, m=100), 0, 0, 10, q)


PARTS = {
    "loop": partial(_mountain_car, "compiled"),
    "generic": partial(_mountain_car, "generic"),
    "atari": _atari,
    "bias": _bias,
}
# Two groups of about equal compile time (loop ~45 s; generic, atari and bias ~42 s together), one per core.
GROUPS = (("loop",), ("generic", "atari", "bias"))

if __name__ == "__main__":
    unknown = [p for p in sys.argv[1:] if p not in PARTS]
    if unknown or len(sys.argv) < 2:
        sys.exit(f"usage: warm_cache.py PART ...; parts: {', '.join(PARTS)} (unknown: {', '.join(unknown)})")
    for part in sys.argv[1:]:
        PARTS[part]()
