# Figure 2 (left), the paper's protocol (Sec. 4.2.1): Mountain Car, fixed start state, 10 tilings of 9x9,
# gamma = 1, lambda = 0.9, epsilon = 0, alpha swept (and divided by the 10 tilings), m log-spaced over
# [20, 1000], 100 trials of 10,000 episodes (5,000-step cap), then 500 evaluation episodes with alpha = 0.
#
# VARIANT of mountain_car_paper.yaml: m weights PER ACTION (layout: per_action, 3 m weights in all).
# The paper does not say which layout it used; everything else, and every trial key and seed, is that preset's.
#
#   sweep run sweeps/mountain_car_paper_per_action.yaml
#   sweep report sweeps/mountain_car_paper_per_action.yaml --out reports/mountain_car_paper_per_action
#
# The report picks, for each (hashing, m), the best alpha that never diverged in any trial (the paper's rule).
name: mountain_car_paper_per_action
description: "Figure 2, Mountain Car, paper protocol, VARIANT: one table of m weights per action (3 m weights in all)."
seed: 2012
env: {id: MountainCar-v0, max_episode_steps: 5000}
features: {kind: tiles, tilings: 10, bins: 9}
layout: per_action
hashing: [standard, tug_of_war]
m: [20, 35, 61, 107, 187, 327, 572, 1000]
alpha: [0.05, 0.1, 0.2, 0.5]
lambda: 0.9
gamma: 1.0
epsilon: 0.0
traces: accumulating
episodes: 10000
eval_episodes: 500
trials: 100
