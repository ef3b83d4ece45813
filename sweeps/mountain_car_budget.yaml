# Figure 2 (left) at the paper's episode budget on the table sizes where the quick preset is undecided:
# the mountain_car_paper.yaml protocol (10,000 episodes, 500 evaluation episodes) on m in {61, 107, 187, 327}
# and the two alphas the quick sweep selected there, with 10 trials instead of 100.  It shows what changes
# between 1,000 and 10,000 episodes (docs/reproduction.md).  About 25 minutes on 2 cores.
# It extends the per-action quick sweep (m weights per action, 3 m in all; mountain_car_quick_per_action.yaml),
# so its layout is per_action, written out.
#
#   sweep run sweeps/mountain_car_budget.yaml
#   sweep report sweeps/mountain_car_budget.yaml --out reports/mountain_car_budget
name: mountain_car_budget
description: "Figure 2, Mountain Car, paper episode budget (10,000) on m in {61, 107, 187, 327}, 10 trials, m weights per action."
seed: 2012
env: {id: MountainCar-v0, max_episode_steps: 5000}
features: {kind: tiles, tilings: 10, bins: 9}
layout: per_action
hashing: [standard, tug_of_war]
m: [61, 107, 187, 327]
alpha: [0.05, 0.1]
lambda: 0.9
gamma: 1.0
epsilon: 0.0
traces: accumulating
episodes: 10000
eval_episodes: 500
trials: 10
