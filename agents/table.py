"""How big a learner's weight table is, and which keys its hash function sees: the one home of each rule.

Plain arithmetic, without the kernels (``agents.sarsa``), so that a trial's plan (``trials.plan``) and a
sweep's memory check can size a table without importing numba; the agents allocate what these return.
"""

from __future__ import annotations

__all__ = ["TABULATE_LIMIT", "LAYOUTS", "hashed_keys", "table_size", "tabulated_keys"]

LAYOUTS = ("per_action", "shared")
TABULATE_LIMIT = 1 << 22
"""The most keys whose h and xi an agent tabulates once (``agents.sarsa.tabulate``) rather than hashes every step."""


def hashed_keys(n_state_features: int, n_actions: int, layout: str) -> int:
    """How many keys the hash function sees: the state features (``per_action``), or the state-action
    features ``x * n_actions + a`` (``shared``).  ``hashing="none"`` maps key x to bucket x, so this is also
    its m."""
    return int(n_state_features) * (int(n_actions) if _shared(layout) else 1)


def table_size(m: int, n_actions: int, layout: str, action_bias: bool = False) -> int:
    """The weights an agent holds: m per action (``per_action``) or m in all (``shared``), and under the
    action-bias ablation one more per action, after the hashed ones."""
    hashed = int(m) * (1 if _shared(layout) else int(n_actions))
    return hashed + (int(n_actions) if action_bias else 0)


def tabulated_keys(n_state_features: int | None, n_actions: int, layout: str) -> int:
    """How many keys to tabulate h and xi for: all of them if they number at most ``TABULATE_LIMIT``, else 0
    (hash on the fly); 0 too for a feature space of unknown size (None)."""
    if n_state_features is None:
        return 0
    keys = hashed_keys(n_state_features, n_actions, layout)
    return keys if keys <= TABULATE_LIMIT else 0


def _shared(layout: str) -> bool:
    if layout not in LAYOUTS:
        raise ValueError(f"layout must be one of {', '.join(LAYOUTS)}; got {layout!r}")
    return layout == "shared"
