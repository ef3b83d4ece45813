# Figure 2 (left) at the paper's budget under the one screened variant that moved verdicts (issue 20, run c):
# screen_mountain_car_action_bias.yaml, the paper's accumulating traces plus one unhashed, unsigned bias
# weight per action (the labelled ablation of item 5), which turned the three "standard better" verdicts of
# its accumulating file into "indistinguishable" at 10 trials per cell.  Everything else is
# mountain_car_paper_replacing.yaml's: fixed start, 10 tilings of 9x9, gamma = 1, lambda = 0.9,
# epsilon = 0, one shared table of m weights, the alpha grid 0.005-0.5, 100 trials of 10,000 episodes
# (5,000-step cap), 500 evaluation episodes, on the same seed and trial keys.
#
#   python -m benchmarks.paper_cost sweeps/mountain_car_paper_action_bias.yaml --from screen_mountain_car_action_bias
#   sweep run sweeps/mountain_car_paper_action_bias.yaml
#   sweep report sweeps/mountain_car_paper_action_bias.yaml --out reports/mountain_car_paper_action_bias --diverged-at-cap
name: mountain_car_paper_action_bias
description: "Figure 2, Mountain Car, paper budget, accumulating traces plus one unhashed bias weight per action (ablation), alpha grid 0.005-0.5, one shared table of m weights."
seed: 2012
env: {id: MountainCar-v0, max_episode_steps: 5000}
features: {kind: tiles, tilings: 10, bins: 9}
layout: shared
hashing: [standard, tug_of_war]
m: [20, 35, 61, 107, 187, 327, 572, 1000]
alpha: [0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5]
lambda: 0.9
gamma: 1.0
epsilon: 0.0
traces: accumulating
action_bias: unhashed
episodes: 10000
eval_episodes: 500
trials: 100
