# Quickstart: standard vs tug-of-war hashing on Mountain Car, the paper's Sec. 4.2.1 setting
# (10 tilings of 9x9, lambda 0.9, gamma 1, epsilon 0) scaled down to run in about a minute on 2 cores.
#
#   sweep run sweeps/quickstart.yaml          # 36 trials into sqlite:///mlflow.db
#   sweep report sweeps/quickstart.yaml       # reports/quickstart/summary.csv and the score-vs-m plot
#   mlflow ui --backend-store-uri sqlite:///mlflow.db
#
# A list at env.id, hashing, m or alpha is a grid axis: 2 hashing x 3 m x 2 alpha = 12 cells,
# 3 trials each, every trial with its own hash function (hash_seed derived from seed and the trial key).
name: quickstart
description: Mountain Car, standard vs tug-of-war hashing, m in {50, 200, 1000}, 200 episodes per trial.
seed: 0
env: {id: MountainCar-v0, max_episode_steps: 5000}
features: {kind: tiles, tilings: 10, bins: 9}
hashing: [standard, tug_of_war]
m: [50, 200, 1000]
alpha: [0.1, 0.5]
lambda: 0.9
gamma: 1.0
epsilon: 0.0
episodes: 200
eval_episodes: 20
trials: 3
