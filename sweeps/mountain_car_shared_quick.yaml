# Figure 2 (left), quick, with one shared table: the mountain_car_quick.yaml protocol with layout: shared, so
# the action is hashed into the key and the whole agent has m weights (not m per action), as in a
# tiles.c-style implementation with a single memory.  It probes whether the memory layout explains
# why the quick per-action sweeps show no tug-of-war advantage (docs/reproduction.md).  m is multiplied
# by 3 relative to mountain_car_quick.yaml, to keep the total memory the same.  A few minutes on 2 cores.
#
#   sweep run sweeps/mountain_car_shared_quick.yaml
#   sweep report sweeps/mountain_car_shared_quick.yaml --out reports/mountain_car_shared_quick
name: mountain_car_shared_quick
description: "Figure 2, Mountain Car, quick, one shared table of m weights (action hashed into the key)."
seed: 2012
env: {id: MountainCar-v0, max_episode_steps: 5000}
features: {kind: tiles, tilings: 10, bins: 9}
layout: shared
hashing: [standard, tug_of_war]
m: [183, 321, 561, 981, 1716, 3000]
alpha: [0.05, 0.1, 0.2]
lambda: 0.9
gamma: 1.0
epsilon: 0.0
traces: accumulating
episodes: 1000
eval_episodes: 100
trials: 10
