#!/usr/bin/env bash
# The long runs of docs/reproduction.md (issues 20 and 21), in parts that fit one sitting, in one order.
#
#   setsid nohup sweeps/long_runs.sh WAIT_PID SHA FIRST > /work/stores/long_runs.nohup 2>&1 < /dev/null &
#   sweeps/long_runs.sh 0 x --list      # the plan, a numbered line per part
#   sweeps/long_runs.sh 0 x --status    # the part that runs (or ran last) on this machine, and its progress
#   sweeps/long_runs.sh 0 x --drain     # let the running trials finish, start no more, and stop the plan there
#   python -m benchmarks.plan_remaining --from K   # trials left per part, and hours at the committed trials' times
#
# Everything it keeps (store, queue log, sweep output, reports, frozen code) is under STORES, /work/stores unless set.
#
# WAIT_PID: a sweep already running on the cores (0 for none); SHA: the frozen code every trial runs on
# (queue.sh); FIRST: the first part of PLAN to run, counting from 0 (the parts before it are in the committed
# trials.csv files).  After each part the cumulative report of its sweep file goes to STORES/reports/NAME
# (sweeps/report_into_docs.sh with INTO), with the committed docs/figures/NAME/trials.csv carried in, so that a
# store lost with its machine costs at most the part that was running.  To commit a run's trials, finished or
# not, sweeps/report_into_docs.sh NAME writes the same report into docs/figures/NAME.
# Rerunning resumes: exactly once per trial, and a part already in the store or in the committed trials.csv
# is a no-op.  SHA must know sweep run --trials-csv (50e4691 or later).
#
# Run (a) goes in parts of 5 trials per cell (a part is a complete 5-trial Figure 2); the Atari sweeps go a
# game a part (a game's learning curves need all of its trials in one store).  Parts 0 to 4 (run (a)'s first
# 10 trials per cell, Freeway's alpha sweep and the check at 5 times the frames) ran interleaved.  From part 5
# the Atari runs go first, all of them, and then the rest of Figure 2: every issue needs all of its runs
# before it is done, so interleaving only delayed the Atari issue by the Mountain Car parts between, about
# 13 hours, and finished Figure 2 no sooner.  Run (a)'s 5- and 10-trial figures decide nothing either.
wait_pid=$1; sha=$2; first=${3:-0}
stores=${STORES:-/work/stores}  # the store, the queue log and the frozen code; STORES=DIR elsewhere
here=$(cd "$(dirname "$0")" && pwd); repo=$(dirname "$here")
MC=sweeps/mountain_car_paper_replacing.yaml
ACRO=sweeps/acrobot_book_paper_replacing.yaml
ALPHA=sweeps/atari_alpha_sweep.yaml
ALPHA_PART="--only alpha=0.01,0.05,0.2,0.5,1.0 --only trial=0,1"  # the trim of docs/reproduction.md
# Part 9, added while part 8 ran: standard hashing's selected alpha at m = 1,000 and 5,000 was the grid's lowest
# (0.01) after four games, so the grid goes down to 0.002 there, on all 5 games, before the comparison uses it.
ALPHA_LOW="--only hashing=standard --only m=1000,5000 --only alpha=0.002,0.005 --only trial=0,1"
# Part 10, added after part 9: at m = 1,000 the selection then fell on 0.002, the new lowest, so the grid goes
# down two more steps there.
ALPHA_LOWER="--only hashing=standard --only m=1000 --only alpha=0.0005,0.001 --only trial=0,1"
COMPARE=sweeps/atari_training_comparison.yaml
GAMES=(Freeway Seaquest SpaceInvaders Asterix BeamRider)
trials() { seq -s, $((5 * $1)) $((5 * $1 + 4)); }  # part K of a 100-trial file: trials 5K..5K+4

FIVE=sweeps/atari_five_times_frames.yaml  # issue 21: Freeway, which did not learn in 1M frames, at 5M

PLAN=()
PLAN+=("$MC --only trial=$(trials 0)")                                # 0
PLAN+=("$ALPHA $ALPHA_PART --only env_id=ALE/${GAMES[0]}-v5")         # 1
PLAN+=("$FIVE --only hashing=standard --only alpha=0.05")             # 2
PLAN+=("$FIVE --only hashing=tug_of_war --only alpha=0.5")            # 3
PLAN+=("$MC --only trial=$(trials 1)")                                # 4
for i in 1 2 3 4; do PLAN+=("$ALPHA $ALPHA_PART --only env_id=ALE/${GAMES[$i]}-v5"); done  # 5-8
PLAN+=("$ALPHA $ALPHA_LOW")                                                                # 9
PLAN+=("$ALPHA $ALPHA_LOWER")                                                              # 10
for i in 0 1 2 3 4; do PLAN+=("$COMPARE --only env_id=ALE/${GAMES[$i]}-v5"); done          # 11-15
for i in $(seq 2 19); do PLAN+=("$MC --only trial=$(trials "$i")"); done                   # 16-33
for i in $(seq 0 19); do PLAN+=("$ACRO --only m=100,153,235 --only trial=$(trials "$i")"); done
for i in $(seq 0 19); do PLAN+=("sweeps/mountain_car_paper_action_bias.yaml --only trial=$(trials "$i")"); done

# The plan's running sweep driver, from STORES/sweep.pid (queue.sh keeps its pid there while it runs), or nothing:
# a sweep of another store, or a pid reused by another process, is not this plan's.
driver_pid() {
  local pid
  pid=$(cat "$stores/sweep.pid" 2> /dev/null || true)
  if [ -n "$pid" ] && [ -r "/proc/$pid/cmdline" ] && tr '\0' ' ' < "/proc/$pid/cmdline" | grep -q "sweep.cli run"; then
    echo "$pid"
  fi
}

if [ "${first}" = "--list" ]; then for k in "${!PLAN[@]}"; do echo "$k ${PLAN[$k]}"; done; exit 0; fi
# --status: which part runs (or ran last) and its progress line, from the queue log and the sweep's output.
if [ "${first}" = "--status" ]; then
  log="$stores/queue.log"
  [ -f "$log" ] || { echo "long_runs.sh: no $log: the plan has not run on this machine" >&2; exit 1; }
  last=$(grep ' start ' "$log" | tail -1 || true)
  [ -n "$last" ] || { echo "long_runs.sh: $log has no start line yet" >&2; exit 1; }
  job=$(sed -E 's/^[^ ]+ start [0-9a-f]+ //; s/ --trials-csv .*//' <<< "$last")
  part=""
  for k in "${!PLAN[@]}"; do [ "${PLAN[$k]}" = "$job" ] && part=$k; done
  if [ -n "$part" ]; then echo "part $part (parts 0 to $((${#PLAN[@]} - 1))): $job"
  else echo "the last start is not a part of this plan (run by hand?): $job"; fi
  echo "started: ${last%% *}, on commit $(awk '{print $3}' <<< "$last")"
  grep -E ' (end|done|stopped|drained)' "$log" | tail -1 | sed 's/^/last event: /'
  pid=$(driver_pid)
  if [ -n "$pid" ]; then state="running (pid $pid)"; else state="not running"; fi
  echo "sweep run: $state; its last progress line:"
  tail -c 4000 "$stores/sweep.out" 2> /dev/null | tr '\r' '\n' | grep -v '^$' | tail -1
  exit 0
fi
# --drain: SIGUSR1 to the running sweep driver (sweep run's drain): its running trials finish, no trial starts, it
# exits 3, and queue.sh and this plan stop there; the queue log names the part to resume from.  A driver of code
# older than the drain leaves SIGUSR1 at its default, which would kill it: that is checked first and refused.
if [ "${first}" = "--drain" ]; then
  pid=$(driver_pid)
  if [ -z "$pid" ]; then
    echo "long_runs.sh: no sweep run is running from this plan (no live pid in $stores/sweep.pid)" >&2
    exit 1
  fi
  # Bit 9 of the caught-signal mask is SIGUSR1 (signal 10), sweep.processes.DRAIN_SIGNAL.
  caught=$(awk '/^SigCgt:/ {print $2}' "/proc/$pid/status")
  if (( (16#$caught >> 9) & 1 )); then
    kill -USR1 "$pid"
    echo "drain sent to the sweep driver (pid $pid): its running trials finish, then the plan stops; see --status"
    exit 0
  fi
  echo "long_runs.sh: the running driver (pid $pid) is of code older than the drain: SIGUSR1 would kill it." >&2
  echo "  Use touch $stores/stop-after-part, or stop it (its unfinished trials rerun)." >&2
  exit 1
fi
# A new machine may have none of the dependencies: every part would then fail at once, one after another.
if ! python -c "import ale_py, gymnasium, mlflow, numba, pandas, ray" 2> /dev/null; then
  echo "long_runs.sh: the dependencies are not installed: pip install -e '$repo[dev]' first" >&2
  exit 2
fi
# A pid of 0 (or none) means nothing to wait for; kill -0 0 would test our own process group and wait forever.
if [ "${wait_pid:-0}" -gt 0 ]; then while kill -0 "$wait_pid" 2>/dev/null; do sleep 20; done; fi
mkdir -p "$stores/reports"
for k in $(seq "$first" $((${#PLAN[@]} - 1))); do
  read -r -a job <<< "${PLAN[$k]}"
  name=$(basename "${job[0]}" .yaml)
  # The trials committed from other machines are neither run again (sweep run) nor left out (sweep report).
  carried=()
  [ -f "$repo/docs/figures/$name/trials.csv" ] && carried=(--trials-csv "$repo/docs/figures/$name/trials.csv")
  "$here/queue.sh" "$sha" "${job[@]}" "${carried[@]}"
  if [ $? -eq 3 ]; then
    echo "$(date -u +%FT%TZ) drained during part $k; resume with FIRST=$k" >> "$stores/queue.log"
    exit 0
  fi
  # The report runs on the checkout's code (it reads results, which the frozen code made), into STORES/reports/NAME.
  STORE="$stores/mlflow.db" INTO="$stores/reports" "$here/report_into_docs.sh" "$name" > "$stores/reports/$name.log" 2>&1
  echo "$(date -u +%FT%TZ) part $k done and reported (rc=$?): ${PLAN[$k]}" >> "$stores/queue.log"
  # touch /work/stores/stop-after-part: stop here, between parts, where stopping costs no trial (for a quiet
  # measurement, or a new frozen commit); resume with FIRST = the next part.
  if [ -e "$stores/stop-after-part" ]; then
    rm -f "$stores/stop-after-part"
    echo "$(date -u +%FT%TZ) stopped after part $k (stop-after-part); resume with FIRST=$((k + 1))" >> "$stores/queue.log"
    exit 0
  fi
done
