# Figure 3 and the Welch counts, the paper's protocol (Sec. 4.2.2): 55 Atari 2600 games (5 training +
# 50 test) x {standard, tug_of_war} x m in {1,000, 5,000, 20,000} with the paper's alpha per (hashing, m),
# epsilon-greedy SARSA(0), gamma = 0.999, epsilon = 0.05, 10 trials of 10,000 episodes per configuration.
# The score is the mean return over the last 500 training episodes; there is no evaluation phase.
#
# Cluster scale: 55 x 6 x 10 = 3,300 trials.  At ~1,200 agent steps/s per core and typically 1,000-3,600
# agent steps per episode, one trial of 10,000 episodes takes 2-8 hours of one core, so the whole sweep
# is of the order of 15,000 core-hours.  Run it on a Ray cluster (docs/sweep.md, "On a Ray cluster"):
#
#   ray job submit --address http://HEAD:8265 --working-dir . -- \
#       sweep run sweeps/atari_paper.yaml --tracking-uri http://HEAD:5000
#   sweep report atari_paper --tracking-uri http://HEAD:5000 --out reports/atari_paper
#
# The report writes normalized_scores.csv, score_distribution.png (Figure 3) and welch.csv (the paper's
# 38/5, 41/7 and 35/5 better/worse counts at 99%).
name: atari_paper
description: "Figure 3, Atari: inter-algorithm score distributions and Welch counts over 55 games (paper protocol)."
seed: 2012
env:
  id:
    # the 5 training games (the alpha sweep, atari_alpha_sweep.yaml, ran on these)
    - ALE/Asterix-v5
    - ALE/BeamRider-v5
    - ALE/Freeway-v5
    - ALE/Seaquest-v5
    - ALE/SpaceInvaders-v5
    # the 50 test games (no game-specific tuning)
    - ALE/Alien-v5
    - ALE/Amidar-v5
    - ALE/Assault-v5
    - ALE/Asteroids-v5
    - ALE/Atlantis-v5
    - ALE/BankHeist-v5
    - ALE/BattleZone-v5
    - ALE/Berzerk-v5
    - ALE/Bowling-v5
    - ALE/Boxing-v5
    - ALE/Breakout-v5
    - ALE/Carnival-v5
    - ALE/Centipede-v5
    - ALE/ChopperCommand-v5
    - ALE/CrazyClimber-v5
    - ALE/DemonAttack-v5
    - ALE/DoubleDunk-v5
    - ALE/ElevatorAction-v5
    - ALE/Enduro-v5
    - ALE/FishingDerby-v5
    - ALE/Frostbite-v5
    - ALE/Gopher-v5
    - ALE/Gravitar-v5
    - ALE/Hero-v5
    - ALE/IceHockey-v5
    - ALE/Jamesbond-v5
    - ALE/JourneyEscape-v5
    - ALE/Kangaroo-v5
    - ALE/Krull-v5
    - ALE/KungFuMaster-v5
    - ALE/MontezumaRevenge-v5
    - ALE/MsPacman-v5
    - ALE/NameThisGame-v5
    - ALE/Pong-v5
    - ALE/Pooyan-v5
    - ALE/PrivateEye-v5
    - ALE/Qbert-v5
    - ALE/Riverraid-v5
    - ALE/RoadRunner-v5
    - ALE/Robotank-v5
    - ALE/Skiing-v5
    - ALE/StarGunner-v5
    - ALE/Tennis-v5
    - ALE/TimePilot-v5
    - ALE/Tutankham-v5
    - ALE/UpNDown-v5
    - ALE/Venture-v5
    - ALE/VideoPinball-v5
    - ALE/WizardOfWor-v5
    - ALE/Zaxxon-v5
features: {kind: atari}   # 1x1, 2x2, 3x3 single-colour patterns in 4x5 tiles, absolute and avatar-relative
protocol: paper           # frame skip 5, no sticky actions, 18 actions, episodes capped at 18,000 frames
lambda: 0.0               # SARSA(0)
gamma: 0.999
epsilon: 0.05
# The paper's alphas, each paired with its (hashing, m) (Sec. 4.2.2): alpha is divided by the number
# of active features k (5,000-20,000 per step), see agents/atari.py for why these values are stable.
cases:
  - {hashing: standard,   m: 1000,  alpha: 0.01}
  - {hashing: standard,   m: 5000,  alpha: 0.05}
  - {hashing: standard,   m: 20000, alpha: 0.2}
  - {hashing: tug_of_war, m: 1000,  alpha: 0.5}
  - {hashing: tug_of_war, m: 5000,  alpha: 0.5}
  - {hashing: tug_of_war, m: 20000, alpha: 0.5}
episodes: 10000
eval_episodes: 0          # the paper scores on training (the default for Atari, written out here)
trials: 10
