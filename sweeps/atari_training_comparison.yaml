# The method comparison on the 5 training games at a budget this machine can run (issue 21, item 3):
# the paper's 6 configurations (Sec. 4.2.2: standard hashing at alpha 0.01, 0.05, 0.2 for m = 1,000,
# 5,000, 20,000; tug-of-war at 0.5), 10 trials each, 1,000,000 emulator frames per trial.
#
# Its seed is not the alpha sweep's (2012): the comparison's trials are new draws, not the ones the
# alpha was selected on, so that a selected alpha is not judged on the trials that selected it.
# When the alpha sweep selects other alphas, add them as cases here: the 6 paper cases keep their keys
# and seeds, and only the new cells run.  The last 6 cases are the alpha sweep's selections by the paper's
# rule (docs/figures/atari_alpha_sweep/alpha_selection.csv, final on 2026-12-24 after the grid's two
# extensions below 0.01): none is one of the paper's 6.
#
# Budget: 5 games x 12 configurations x 10 trials = 600 trials.  Sized at 195 s of one core each (1,045
# agent steps per CPU second on average over the 5 games, measured 2026-12-23) that is 33 core-hours; the
# alpha sweep's trials took 336 s on average, which makes it about 56 core-hours, 28 hours on 2 cores.
#
#   sweep run sweeps/atari_training_comparison.yaml
#   sweep report sweeps/atari_training_comparison.yaml --out reports/atari_training_comparison
name: atari_training_comparison
description: "Atari, the paper's 6 configurations and the alpha sweep's 6 on the 5 training games, 10 trials of 1,000,000 frames."
seed: 2013
env:
  id: [ALE/Asterix-v5, ALE/BeamRider-v5, ALE/Freeway-v5, ALE/Seaquest-v5, ALE/SpaceInvaders-v5]
features: {kind: atari}   # 1x1, 2x2, 3x3 single-colour patterns in 4x5 tiles, absolute and avatar-relative
protocol: paper           # frame skip 5, no sticky actions, 18 actions, episodes capped at 18,000 frames
lambda: 0.0               # SARSA(0)
gamma: 0.999
epsilon: 0.05
cases:
  - {hashing: standard,   m: 1000,  alpha: 0.01}
  - {hashing: standard,   m: 5000,  alpha: 0.05}
  - {hashing: standard,   m: 20000, alpha: 0.2}
  - {hashing: tug_of_war, m: 1000,  alpha: 0.5}
  - {hashing: tug_of_war, m: 5000,  alpha: 0.5}
  - {hashing: tug_of_war, m: 20000, alpha: 0.5}
  # the alpha sweep's selections (sweeps/atari_alpha_sweep.yaml)
  - {hashing: standard,   m: 1000,  alpha: 0.001}
  - {hashing: standard,   m: 5000,  alpha: 0.01}
  - {hashing: standard,   m: 20000, alpha: 0.05}
  - {hashing: tug_of_war, m: 1000,  alpha: 0.2}
  - {hashing: tug_of_war, m: 5000,  alpha: 0.05}
  - {hashing: tug_of_war, m: 20000, alpha: 0.2}
episodes: 10000           # more than fit in the frame budget: max_frames ends every trial
max_frames: 1000000
eval_episodes: 0
trials: 10
