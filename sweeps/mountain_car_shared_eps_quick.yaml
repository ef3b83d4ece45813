# The shared-table probe (mountain_car_shared_quick.yaml) with epsilon = 0.05 instead of 0, and nothing
# else changed: same grid, seeds, trial keys and hash seeds.  It tests the hypothesis written down in
# docs/reproduction.md before this run: with epsilon = 0 the agent explores only through optimistic
# initial values, and tug-of-war's signed collisions make some unvisited actions spuriously optimistic,
# trapping the greedy policy in cycles; exploration should then remove tug-of-war's disadvantage.
# Evaluation uses the same epsilon (alpha = 0).  A few minutes on 2 cores.
#
#   sweep run sweeps/mountain_car_shared_eps_quick.yaml
#   sweep report sweeps/mountain_car_shared_eps_quick.yaml --out reports/mountain_car_shared_eps_quick
name: mountain_car_shared_eps_quick
description: "Figure 2, Mountain Car, quick, one shared table, epsilon = 0.05: tests the exploration hypothesis for the shared-table result."
seed: 2012
env: {id: MountainCar-v0, max_episode_steps: 5000}
features: {kind: tiles, tilings: 10, bins: 9}
layout: shared
hashing: [standard, tug_of_war]
m: [183, 321, 561, 981, 1716, 3000]
alpha: [0.05, 0.1, 0.2]
lambda: 0.9
gamma: 1.0
epsilon: 0.05
traces: accumulating
episodes: 1000
eval_episodes: 100
trials: 10
