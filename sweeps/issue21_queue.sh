#!/usr/bin/env bash
# Issue 21's Atari runs, after issue 20's Figure 2 runs (pid $1, 0 for none) have left the cores, on code $2:
# the alpha sweep's first part (300 trials, ~8 h on 2 cores), then the method comparison on the training
# games (300 trials, ~8 h).  Rerunning this script resumes: exactly once per trial.  Started as
#   setsid nohup sweeps/issue21_queue.sh PID_OF_ISSUE20_QUEUE 0550112060ea6ca78121bfea4ea1ff3215626333 > /work/stores/queue21.nohup 2>&1 &
wait_pid=$1; sha=$2
if [ "${wait_pid:-0}" -gt 0 ]; then while kill -0 "$wait_pid" 2>/dev/null; do sleep 60; done; fi
exec "$(dirname "$0")/queue.sh" "$sha" \
  sweeps/atari_alpha_sweep.yaml --only alpha=0.01,0.05,0.2,0.5,1.0 --only trial=0,1 ";" \
  sweeps/atari_training_comparison.yaml
