"""Feature maps: hash families (eq. 3, eq. 4), tile coding and Atari colour patterns."""
