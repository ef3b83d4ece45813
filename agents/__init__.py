"""Linear SARSA(lambda) over hashed sparse features, and the loops that run it."""
