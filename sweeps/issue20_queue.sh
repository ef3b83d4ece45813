#!/usr/bin/env bash
# Issue 20's paper-budget runs (a) then (b), in parts of 5 trials per cell, after the sweep already running
# (pid $1, 0 for none), on code $2.  After each part the cumulative report goes to /work/stores/reports/NAME,
# whose trials.csv is committed under docs/figures/NAME: a store lost with its machine then costs at most the
# part that was running, because the final report carries the committed trials in
# (sweep report FILE --trials-csv docs/figures/NAME/trials.csv).  $3 (default 0) is the first part to run:
# give the first part whose trials are not yet in the committed trials.csv.  Rerunning resumes (exactly once
# per trial); a part already in the store is a no-op.  Started as
#   setsid nohup sweeps/issue20_queue.sh PID SHA FIRST_PART > /work/stores/queue.nohup 2>&1 < /dev/null &
wait_pid=$1; sha=$2; first=${3:-0}
here=$(cd "$(dirname "$0")" && pwd); repo=$(dirname "$here")
# A pid of 0 (or none) means nothing to wait for; kill -0 0 would test our own process group and wait forever.
if [ "${wait_pid:-0}" -gt 0 ]; then while kill -0 "$wait_pid" 2>/dev/null; do sleep 20; done; fi

part() {  # part FILE K [--only ...]: trials 5K..5K+4 of every cell, then the cumulative report
  local file=$1 k=$2; shift 2
  local trials; trials=$(seq -s, $((5 * k)) $((5 * k + 4)))
  "$here/queue.sh" "$sha" "$file" --only "trial=$trials" "$@"
  local name; name=$(basename "$file" .yaml)
  # The report runs on the checkout's code (it reads results; the frozen code made them), with the committed
  # trials of earlier machines carried in.
  local carried=(); [ -f "$repo/docs/figures/$name/trials.csv" ] && carried=(--trials-csv "docs/figures/$name/trials.csv")
  (cd "$repo" && nice -n 15 python -m sweep.cli report "$file" --tracking-uri sqlite:////work/stores/mlflow.db \
    --out "/work/stores/reports/$name" --diverged-at-cap --include-incomplete "${carried[@]}") \
    > "/work/stores/reports/$name.log" 2>&1
  echo "$(date -u +%FT%TZ) reported $name after part $k (rc=$?)" >> /work/stores/queue.log
}

mkdir -p /work/stores/reports
for k in $(seq "$first" 19); do part sweeps/mountain_car_paper_replacing.yaml "$k"; done
for k in $(seq 0 19); do part sweeps/acrobot_book_paper_replacing.yaml "$k" --only m=100,153,235; done
