#!/usr/bin/env bash
# Issue 20's runs in order: wait for the sweep already running (pid $1), then the screen and the paper-budget runs
# on code $2.  Rerunning this script resumes: finished sweep files are no-ops (exactly-once per trial).
# Only the files whose report is not yet committed are listed: the eight reported screen files keep every trial
# in docs/figures/screen_*/trials.csv, so a lost store does not make them run again.  Started as
#   setsid nohup sweeps/issue20_queue.sh 0 8f89e32be8f22287e90273acac1557071a126379 > /work/stores/queue.nohup 2>&1 &
wait_pid=$1; sha=$2
# A pid of 0 (or none) means nothing to wait for; kill -0 0 would test our own process group and wait forever.
if [ "${wait_pid:-0}" -gt 0 ]; then while kill -0 "$wait_pid" 2>/dev/null; do sleep 20; done; fi
exec "$(dirname "$0")/queue.sh" "$sha" \
  sweeps/mountain_car_paper_replacing.yaml ";" \
  sweeps/acrobot_book_paper_replacing.yaml --only m=100,153,235
