#!/usr/bin/env bash
# Issue 20's run (c), the screened bias ablation at the paper's budget, after the Atari runs of issue 21
# (pid $1, 0 for none) have left the cores, on code $2.  Rerunning this script resumes: exactly once per
# trial.  Started as
#   setsid nohup sweeps/issue20c_queue.sh PID_OF_ISSUE21_QUEUE SHA > /work/stores/queue20c.nohup 2>&1 &
wait_pid=$1; sha=$2
if [ "${wait_pid:-0}" -gt 0 ]; then while kill -0 "$wait_pid" 2>/dev/null; do sleep 60; done; fi
exec "$(dirname "$0")/queue.sh" "$sha" sweeps/mountain_car_paper_action_bias.yaml
