# Figure 2 (right), quick: the grid of acrobot_paper.yaml with 10 trials of 1,000 episodes
# (instead of 100 of 10,000) and 100 evaluation episodes (instead of 500).
# Acrobot with the book's dynamics (book_or_nips: book; see envs/registry.py for why), 48 tilings of
# 6x6x6x6, gamma = 1, lambda = 0.9, epsilon = 0, alpha swept (and divided by the 48 tilings), m
# log-spaced over [100, 2000], 5,000-step episode cap.
#
# m means what eq. (3) says: one table of m weights for all of phi(s, a) (layout: shared).  The
# per-action reading (3 m weights in all) is acrobot_quick_per_action.yaml, on the same trial keys and
# seeds.  dependent_sign is a third method beyond the paper's two (features/hashing.py).
#
#   sweep run sweeps/acrobot_quick.yaml
#   sweep report sweeps/acrobot_quick.yaml --out reports/acrobot_quick
name: acrobot_quick
description: "Figure 2, Acrobot, quick: the paper grid with 10 trials of 1,000 episodes, one shared table of m weights."
seed: 2012
env: {id: Acrobot-v1, max_episode_steps: 5000, kwargs: {book_or_nips: book}}
features: {kind: tiles, tilings: 48, bins: 6}
layout: shared
hashing: [standard, tug_of_war, dependent_sign]
m: [100, 153, 235, 361, 554, 850, 1304, 2000]
alpha: [0.05, 0.1, 0.2, 0.5]
lambda: 0.9
gamma: 1.0
epsilon: 0.0
traces: accumulating
episodes: 1000
eval_episodes: 100
trials: 10
