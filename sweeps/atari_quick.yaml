# Atari, quick: the whole pipeline on all 55 games and the paper's 6 configurations, with a small frame
# budget.  It proves the pipeline (features, avatar, hashing, SARSA, Ray, MLflow, the cross-game report),
# not the science: 30,000 frames is 6,000 agent steps, a few episodes, far too little to learn.
#
# Budget: 55 games x 6 configurations x 2 trials = 660 trials.  A trial costs about 1.5 s of start-up plus
# 30,000 / 5 / 1,200 = 5 s (the whole agent runs at ~1,100-1,300 agent steps/s per core), and ~0.3 s of
# MLflow logging: ~7 s, so 660 x 7 / 2 cores = ~39 minutes (~49 minutes even at 850 steps/s, as measured
# on Space Invaders with both cores busy), within the 1-hour target.  30,000 frames is more than the
# 18,000-frame episode cap, so every trial records at least one whole episode and has a final_score.
#
#   sweep run sweeps/atari_quick.yaml
#   sweep report sweeps/atari_quick.yaml --out reports/atari_quick
name: atari_quick
description: "Atari, quick: 55 games x the paper's 6 configurations, 2 trials of 30,000 frames (pipeline check)."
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
episodes: 10000           # more than fit in the frame budget: max_frames ends every trial
max_frames: 30000
eval_episodes: 0
trials: 2
