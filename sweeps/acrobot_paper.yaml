# Figure 2 (right), the paper's protocol (Sec. 4.2.1): Acrobot (Sutton 1996 dynamics, book_or_nips = nips),
# 48 tilings of 6x6x6x6 over (theta1, theta2, dtheta1, dtheta2), gamma = 1, lambda = 0.9, epsilon = 0, alpha
# swept (and divided by the 48 tilings), m log-spaced over [100, 2000], 100 trials of 10,000 episodes
# (5,000-step cap), then 500 evaluation episodes with alpha = 0.
#
#   sweep run sweeps/acrobot_paper.yaml
#   sweep report sweeps/acrobot_paper.yaml --out reports/acrobot_paper
name: acrobot_paper
description: "Figure 2, Acrobot: steps to goal against m, standard vs tug-of-war hashing (paper protocol)."
seed: 2012
env: {id: Acrobot-v1, max_episode_steps: 5000}
features: {kind: tiles, tilings: 48, bins: 6}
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
