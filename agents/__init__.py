"""The learner: linear SARSA(lambda) over hashed sparse features (eq. 2, 3, 4, 5), with no environment in it."""
