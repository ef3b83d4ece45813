# Issue 21, item 2: where an agent does not beat random play at 1,000,000 frames, does the same agent at
# 5 times the frames?  Freeway: every standard-hashing trial of the alpha sweep's first part scored 0 in all
# of its episodes (random play: 0.03).  The same grid keys and seed as sweeps/atari_alpha_sweep.yaml, so
# each trial here has the seed and hash seed of the alpha sweep's trial of the same key, and its first
# 1,000,000 frames are that trial's (the learning curves overlap there, to the last bit).
#
# Run as two parts, the paper's pairing at m = 5,000 (standard at 0.05, tug-of-war at 0.5), 2 trials each:
#
#   sweep run sweeps/atari_five_times_frames.yaml --only hashing=standard --only alpha=0.05
#   sweep run sweeps/atari_five_times_frames.yaml --only hashing=tug_of_war --only alpha=0.5
#
# Size: 4 trials of 1,000,000 agent steps; at Freeway's 396 agent steps per CPU second (measured on
# 2026-12-23 on this machine, beside a sweep) about 2,500 s of one core each: 2.8 core-hours, 1.4 hours on
# 2 cores.
name: atari_five_times_frames
description: "Freeway at 5,000,000 frames: the alpha sweep's agents, same keys and seeds, 5 times the budget."
seed: 2012
env:
  id: [ALE/Freeway-v5]
features: {kind: atari}
protocol: paper
lambda: 0.0
gamma: 0.999
epsilon: 0.05
hashing: [standard, tug_of_war]
m: [5000]
alpha: [0.05, 0.5]
episodes: 10000           # more than fit in the frame budget: max_frames ends every trial
max_frames: 5000000
eval_episodes: 0
trials: 2
