# Ablation of mountain_car_quick.yaml: the same grid, keys and seeds, learning with the 0.01 trace cut-off
# of this project's results before the exact learner (and of Sutton's tile-coding code), an
# approximation of eq. (2)/(5) kept opt-in.  Compare with mountain_car_quick to see what the cut-off did.
#
#   sweep run sweeps/mountain_car_quick_cutoff.yaml
#   sweep report sweeps/mountain_car_quick_cutoff.yaml --out reports/mountain_car_quick_cutoff
name: mountain_car_quick_cutoff
description: "Ablation, trace cut-off 0.01 (opt-in approximation), Mountain Car quick: the paper grid with 10 trials of 1,000 episodes, one shared table of m weights."
seed: 2012
env: {id: MountainCar-v0, max_episode_steps: 5000}
features: {kind: tiles, tilings: 10, bins: 9}
layout: shared
hashing: [standard, tug_of_war]
m: [20, 35, 61, 107, 187, 327, 572, 1000]
alpha: [0.05, 0.1, 0.2, 0.5]
lambda: 0.9
gamma: 1.0
epsilon: 0.0
traces: accumulating
trace_threshold: 0.01
episodes: 1000
eval_episodes: 100
trials: 10
