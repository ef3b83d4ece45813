# Figure 2 (right), the paper's protocol (Sec. 4.2.1): Acrobot with the book's dynamics (book_or_nips:
# book; Sutton confirmed the 1996 results used the book's equations, see envs/registry.py), 48 tilings of
# 6x6x6x6 over (theta1, theta2, dtheta1, dtheta2), gamma = 1, lambda = 0.9, epsilon = 0, alpha swept (and
# divided by the 48 tilings), m log-spaced over [100, 2000], 100 trials of 10,000 episodes (5,000-step
# cap), then 500 evaluation episodes with alpha = 0.
#
# VARIANT of acrobot_paper.yaml: m weights PER ACTION (layout: per_action, 3 m weights in all).
# The paper does not say which layout it used; everything else, and every trial key and seed, is that preset's.
#
#   sweep run sweeps/acrobot_paper_per_action.yaml
#   sweep report sweeps/acrobot_paper_per_action.yaml --out reports/acrobot_paper_per_action
name: acrobot_paper_per_action
description: "Figure 2, Acrobot, paper protocol, VARIANT: one table of m weights per action (3 m weights in all)."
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
episodes: 10000
eval_episodes: 500
trials: 100
