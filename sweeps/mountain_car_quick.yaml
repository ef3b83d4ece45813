# Figure 2 (left), quick: the grid of mountain_car_paper.yaml with 10 trials of 1,000 episodes
# (instead of 100 of 10,000) and 100 evaluation episodes (instead of 500). About 30 minutes or less on 2 cores.
# Mountain Car, fixed start state, 10 tilings of 9x9, gamma = 1, lambda = 0.9, epsilon = 0,
# alpha swept (and divided by the 10 tilings), m log-spaced over [20, 1000], 5,000-step episode cap.
#
#   sweep run sweeps/mountain_car_quick.yaml
#   sweep report sweeps/mountain_car_quick.yaml --out reports/mountain_car_quick
name: mountain_car_quick
description: "Figure 2, Mountain Car, quick: the paper grid with 10 trials of 1,000 episodes."
seed: 2012
env: {id: MountainCar-v0, max_episode_steps: 5000}
features: {kind: tiles, tilings: 10, bins: 9}
hashing: [standard, tug_of_war]
m: [20, 35, 61, 107, 187, 327, 572, 1000]
alpha: [0.05, 0.1, 0.2, 0.5]
lambda: 0.9
gamma: 1.0
epsilon: 0.0
traces: accumulating
episodes: 1000
eval_episodes: 100
trials: 10
