# Variant of acrobot_quick.yaml: m weights PER ACTION (layout: per_action, 3 m weights in all), the
# reading this project used by default before.  Everything else, and every trial key and seed, is that
# preset's.  Only the paper's two methods.
#
#   sweep run sweeps/acrobot_quick_per_action.yaml
#   sweep report sweeps/acrobot_quick_per_action.yaml --out reports/acrobot_quick_per_action
name: acrobot_quick_per_action
description: "Figure 2, Acrobot, quick, VARIANT: one table of m weights per action (3 m weights in all)."
seed: 2012
env: {id: Acrobot-v1, max_episode_steps: 5000, kwargs: {book_or_nips: book}}
features: {kind: tiles, tilings: 48, bins: 6}
layout: per_action
hashing: [standard, tug_of_war]
m: [100, 153, 235, 361, 554, 850, 1304, 2000]
alpha: [0.05, 0.1, 0.2, 0.5]
lambda: 0.9
gamma: 1.0
epsilon: 0.0
traces: accumulating
episodes: 1000
eval_episodes: 100
trials: 10
