#!/usr/bin/env bash
# Used for the long runs of docs/reproduction.md: the code is a detached git worktree of one commit, so that
# editing the checkout never changes a running sweep; the store lives outside the checkout.
# Run sweep files one after another on a frozen snapshot of the code: queue.sh SHA FILE [--only ...] ; FILE ...
# Each argument group "FILE [ARGS...]" is separated by ';'.  The store is $STORES/mlflow.db (default /work/stores).
set -u
stores=${STORES:-/work/stores}  # the store, the queue log and the frozen code; STORES=DIR elsewhere
sha=$1; shift
mkdir -p "$stores/code"
code="$stores/code/$sha"
repo=$(cd "$(dirname "$0")/.." && pwd)  # the checkout this script is in: its commits are the ones to freeze
if [ ! -d "$code" ]; then git -C "$repo" worktree add --detach "$code" "$sha" >/dev/null 2>&1 || exit 1; fi
cd "$code"
export PYTHONPATH="$code"
export RAY_raylet_start_wait_time_s=180
export RAY_agent_register_timeout_ms=180000
export NUMBA_CACHE_DIR="$stores/numba-cache/$sha"
log="$stores/queue.log"
# nice alone does not yield to the other work: under the kernel's autogroup scheduling a session (this one runs
# under setsid) competes as a whole with every other session, whatever its processes' nice values.
echo 19 > /proc/self/autogroup 2>/dev/null || true
job=()
run_job() {
  [ ${#job[@]} -eq 0 ] && return 0
  echo "$(date -u +%FT%TZ) start $sha ${job[*]}" >> "$log"
  # A loaded machine can starve Ray's start-up (raylet registration timeout): resume is exactly-once, so retry.
  for attempt in 1 2 3 4 5 6; do
    # In the background and waited for, so that its pid is known: long_runs.sh --drain signals it (nice execs python).
    nice -n 15 python -m sweep.cli run "${job[@]}" --tracking-uri "sqlite:///$stores/mlflow.db" >> "$stores/sweep.out" 2>&1 &
    echo $! > "$stores/sweep.pid"
    wait $!
    rc=$?
    rm -f "$stores/sweep.pid"
    echo "$(date -u +%FT%TZ) end rc=$rc attempt=$attempt ${job[*]}" >> "$log"
    [ $rc -eq 0 ] && break
    [ $rc -eq 2 ] && break  # refused input: retrying cannot help
    [ $rc -eq 3 ] && exit 3  # drained (SIGUSR1): the queue stops here, and so does long_runs.sh
    sleep 30
  done
  job=()
}
for a in "$@"; do
  if [ "$a" = ";" ]; then run_job; else job+=("$a"); fi
done
run_job
