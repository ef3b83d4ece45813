# Figure 2 (right), quick: the grid of acrobot_paper.yaml with 10 trials of 1,000 episodes
# (instead of 100 of 10,000) and 100 evaluation episodes (instead of 500). About 30 minutes or less on 2 cores.
# Acrobot (Sutton 1996 dynamics), 48 tilings of 6x6x6x6, gamma = 1, lambda = 0.9, epsilon = 0,
# alpha swept (and divided by the 48 tilings), m log-spaced over [100, 2000], 5,000-step episode cap.
#
#   sweep run sweeps/acrobot_quick.yaml
#   sweep report sweeps/acrobot_quick.yaml --out reports/acrobot_quick
name: acrobot_quick
description: "Figure 2, Acrobot, quick: the paper grid with 10 trials of 1,000 episodes."
seed: 2012
env: {id: Acrobot-v1, max_episode_steps: 5000}
features: {kind: tiles, tilings: 48, bins: 6}
hashing: [standard, tug_of_war]
m: [100, 153, 235, 361, 554, 850, 1304, 2000]
alpha: [0.05, 0.1, 0.2, 0.5]
lambda: 0.9
gamma: 1.0
epsilon: 0.0
traces: accumulating
episodes: 1000
eval_episodes: 100
trials: 10
