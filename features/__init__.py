"""Feature maps: hash families (eq. 3, eq. 4), tile coding and Atari colour patterns."""

from features import _jit_cache

_jit_cache.refresh()
