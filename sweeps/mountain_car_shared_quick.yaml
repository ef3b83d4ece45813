# Figure 2 (left), quick, one shared table at 3x the table sizes: the mountain_car_quick.yaml protocol
# (layout: shared, m weights in all) on m = 3 x the per-action sizes of mountain_car_quick_per_action.yaml
# (183 ~ 3 x 61, ..., 3000 = 3 x 1000), so that each m here has the same total memory as the per-action
# sweep's m / 3.  It was first run to probe whether the memory layout explains why the per-action sweeps
# show no tug-of-war advantage (docs/reproduction.md).  A few minutes on 2 cores.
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
