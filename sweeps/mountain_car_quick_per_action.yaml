# Variant of mountain_car_quick.yaml: m weights PER ACTION (layout: per_action, 3 m weights in all on
# Mountain Car's 3 actions), the reading this project used by default before.  The paper does not say
# which layout its experiments used; eq. (3) read literally is one table of m (mountain_car_quick.yaml).
# Everything else, and every trial key and seed, is that preset's, so the two compare layouts on the same
# hash seeds.  Only the paper's two methods.
#
#   sweep run sweeps/mountain_car_quick_per_action.yaml
#   sweep report sweeps/mountain_car_quick_per_action.yaml --out reports/mountain_car_quick_per_action
name: mountain_car_quick_per_action
description: "Figure 2, Mountain Car, quick, VARIANT: one table of m weights per action (3 m weights in all)."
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
episodes: 1000
eval_episodes: 100
trials: 10
