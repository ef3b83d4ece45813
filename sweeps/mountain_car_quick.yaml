# Figure 2 (left), quick: the grid of mountain_car_paper.yaml with 10 trials of 1,000 episodes
# (instead of 100 of 10,000) and 100 evaluation episodes (instead of 500). About 30 minutes or less on 2 cores.
# Mountain Car, fixed start state, 10 tilings of 9x9, gamma = 1, lambda = 0.9, epsilon = 0,
# alpha swept (and divided by the 10 tilings), m log-spaced over [20, 1000], 5,000-step episode cap.
#
# m means what eq. (3) says: the n = |A| x 810 components of phi(s, a) are hashed into one table of m
# weights (layout: shared), so the agent has m weights in all.  The per-action reading (m weights per
# action, 3 m in all) is the labelled variant mountain_car_quick_per_action.yaml, on the same trial keys
# and seeds.  dependent_sign (the sign a bit of the same hash, not 4-wise independent; see
# features/hashing.py) is a third method beyond the paper's two.
#
#   sweep run sweeps/mountain_car_quick.yaml
#   sweep report sweeps/mountain_car_quick.yaml --out reports/mountain_car_quick
name: mountain_car_quick
description: "Figure 2, Mountain Car, quick: the paper grid with 10 trials of 1,000 episodes, one shared table of m weights."
seed: 2012
env: {id: MountainCar-v0, max_episode_steps: 5000}
features: {kind: tiles, tilings: 10, bins: 9}
layout: shared
hashing: [standard, tug_of_war, dependent_sign]
m: [20, 35, 61, 107, 187, 327, 572, 1000]
alpha: [0.05, 0.1, 0.2, 0.5]
lambda: 0.9
gamma: 1.0
epsilon: 0.0
traces: accumulating
episodes: 1000
eval_episodes: 100
trials: 10
