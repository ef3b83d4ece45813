# The alpha sweep on the 5 training games (Sec. 4.2.2: "We chose the step-size alpha using a parameter
# sweep over the training games: we selected the best-performing alpha which never resulted in divergence
# in the value function").  Both methods, m in {1,000, 5,000, 20,000}, alpha on a roughly log-spaced
# 1-2-5 grid that contains the paper's values (0.01, 0.05, 0.2 for standard hashing, 0.5 for tug-of-war).
# alpha is divided by the number of active features k.  The grid first ran from 0.01; 0.002 and 0.005 were
# added (keys and seeds of the other values unchanged) when standard hashing's selections at m = 1,000 and
# 5,000 fell on 0.01, the lowest alpha run, so that the rule's choice is not an artefact of the grid's edge.
# At m = 1,000 the selection then fell on 0.002, the new lowest, so 0.0005 and 0.001 were added the same way.
#
# Budget: a modest 1,000,000 emulator frames per trial (200,000 agent steps: 55 to several hundred episodes
# depending on the game, not the paper's 10,000), 3 trials, so that divergence shows and the scores rank
# the alphas.
# 5 games x 2 methods x 3 m x 11 alpha x 3 trials = 990 trials (630 with the first grid's 7 alphas).
# Measured on 2026-12-23 (one 50,000-frame trial per game, m = 5,000, a sweep running at the lowest
# priority beside it): 724 (Freeway) to 1,351 (Asterix) agent steps per CPU second, mean 1,045, so about
# 195 s of one core per trial: 54 core-hours, 27 hours on 2 cores, 50 minutes on 64.  The trials run since
# took 336 s on average (docs/reproduction.md), which makes it about 92 core-hours.
#
# On 2 cores, its first part (issue 21: about 10 hours): the paper's four alphas and the grid's top, and
# the first 2 of the 3 trials, 300 trials, about 16 core-hours.  The rest (alpha 0.02 and 0.1, trial 2)
# can run later under the same name, keys and seeds:
#
#   sweep run sweeps/atari_alpha_sweep.yaml --only alpha=0.01,0.05,0.2,0.5,1.0 --only trial=0,1
#
# Then the grid's extension below the edge, where standard hashing's selection sat (40 trials):
#
#   sweep run sweeps/atari_alpha_sweep.yaml --only hashing=standard --only m=1000,5000 \
#       --only alpha=0.002,0.005 --only trial=0,1
#
# and its second step, where the selection at m = 1,000 then sat (20 trials):
#
#   sweep run sweeps/atari_alpha_sweep.yaml --only hashing=standard --only m=1000 \
#       --only alpha=0.0005,0.001 --only trial=0,1
#
#   sweep run sweeps/atari_alpha_sweep.yaml
#   sweep report sweeps/atari_alpha_sweep.yaml --out reports/atari_alpha_sweep
#
# The report's alpha_selection.csv applies the paper's rule across the 5 games: per (hashing, m), the alpha
# with the highest mean normalised score among the alphas that never diverged on any game.
name: atari_alpha_sweep
description: "Atari alpha sweep on the 5 training games, both methods, m in {1000, 5000, 20000}."
seed: 2012
env:
  id: [ALE/Asterix-v5, ALE/BeamRider-v5, ALE/Freeway-v5, ALE/Seaquest-v5, ALE/SpaceInvaders-v5]
features: {kind: atari}   # 1x1, 2x2, 3x3 single-colour patterns in 4x5 tiles, absolute and avatar-relative
protocol: paper           # frame skip 5, no sticky actions, 18 actions, episodes capped at 18,000 frames
lambda: 0.0               # SARSA(0)
gamma: 0.999
epsilon: 0.05
hashing: [standard, tug_of_war]
m: [1000, 5000, 20000]
alpha: [0.0005, 0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0]
episodes: 10000           # more than fit in the frame budget: max_frames ends every trial
max_frames: 1000000
eval_episodes: 0
trials: 3
