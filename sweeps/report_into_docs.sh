#!/usr/bin/env bash
# Report a long run from the store of sweeps/long_runs.sh into its committed folder, docs/figures/NAME, at any
# time (a part finished or not), so that a sitting's trials are committed before it ends:
#
#   sweeps/report_into_docs.sh NAME          # NAME: a sweep file's name, e.g. atari_alpha_sweep
#   sweeps/report_into_docs.sh atari_training_comparison --alpha-from paper
#   sweeps/report_into_docs.sh atari_training_comparison --alpha-from docs/figures/atari_alpha_sweep/alpha_selection.csv
#
# With --alpha-from (sweep report's, for an Atari run judged at alphas chosen elsewhere) the report goes to
# docs/figures/NAME-alpha-from-paper or NAME-alpha-from-file, beside the plain one, and still carries in the
# trials of docs/figures/NAME/trials.csv: the trials are the same, only the analysis differs.
# The committed trials.csv is carried in (--trials-csv), so trials from other machines stay in the report; the
# committed random_play.csv is reused (an Atari report replays random play only when its folder has none).
# The report goes to a temporary folder first and only the files it wrote are copied, so a report that fails
# leaves docs/figures/NAME as it was; each file is renamed into place, so that a sweep reading trials.csv at that
# moment reads the old file or the new one, never half of one.  Files an older report wrote and this one did
# not stay as they are.  It runs at the lowest priority beside a sweep.  Nothing is committed.
#
# STORE=PATH reads another store (default /work/stores/mlflow.db).  INTO=DIR writes the report's folder into DIR
# instead of docs/figures, still carrying in the committed trials: sweeps/long_runs.sh reports each part that way,
# outside the checkout, so that the background runs never write into it.
set -euo pipefail
usage="usage: sweeps/report_into_docs.sh NAME [--alpha-from paper|CSV] (NAME: a sweep file under sweeps/, without .yaml)"
name=${1:?$usage}
shift
repo=$(cd "$(dirname "$0")/.." && pwd)
sweep_file=$repo/sweeps/$name.yaml
main=$repo/docs/figures/$name  # the plain report's folder: its trials.csv is every committed trial of the run
alpha=() suffix=""
if [ $# -gt 0 ]; then
  [ "$1" = "--alpha-from" ] && [ $# -eq 2 ] || { echo "report_into_docs.sh: $usage" >&2; exit 2; }
  if [ "$2" = "paper" ]; then alpha=(--alpha-from paper)
  else
    [ -f "$2" ] || { echo "report_into_docs.sh: --alpha-from: no file $2" >&2; exit 2; }
    alpha=(--alpha-from "$(realpath "$2")")
  fi
  # The analysis's name, as sweep report spells it for its own default folder.
  suffix=-$(cd "$repo" && python -c 'import sys; from sweep.report.atari import alpha_from_label as f; print(f(sys.argv[1]))' "$2")
fi
into=$(realpath -m "${INTO:-$repo/docs/figures}")
docs=$into/$name$suffix
store=$(realpath -m "${STORE:-/work/stores/mlflow.db}")
[ -f "$sweep_file" ] || { echo "report_into_docs.sh: no sweep file $sweep_file" >&2; exit 2; }
[ -f "$store" ] || { echo "report_into_docs.sh: no store at $store (set STORE=PATH)" >&2; exit 2; }
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
carried=()
[ -f "$main/trials.csv" ] && carried=(--trials-csv "$main/trials.csv")
for d in "$docs" "$main"; do  # random play is the same games on the same protocol, whichever analysis
  [ -f "$d/random_play.csv" ] && { cp "$d/random_play.csv" "$tmp/"; break; }
done
(cd "$repo" && nice -n 15 python -m sweep.cli report "$sweep_file" --tracking-uri "sqlite:///$store" --out "$tmp" \
  --include-incomplete --diverged-at-cap "${carried[@]}" "${alpha[@]}") > "$tmp/report.log" 2>&1 || {
  echo "report_into_docs.sh: the report failed; $docs is unchanged. Its output:" >&2
  cat "$tmp/report.log" >&2
  exit 1
}
mkdir -p "$docs"
sed -n 's/^wrote //p' "$tmp/report.log" > "$tmp/wrote.txt"
if [ ! -s "$tmp/wrote.txt" ]; then
  cat "$tmp/report.log"
  echo "report_into_docs.sh: the report wrote no file; $docs is unchanged" >&2
  exit 1
fi
# Stage every file beside its destination first, then rename: a failed copy leaves the folder as it was.
while IFS= read -r f; do cp "$f" "$docs/.$(basename "$f").new"; done < "$tmp/wrote.txt"
while IFS= read -r f; do mv -f "$docs/.$(basename "$f").new" "$docs/$(basename "$f")"; done < "$tmp/wrote.txt"
sed '/^wrote /d' "$tmp/report.log"
case "$docs/" in "$repo"/*) git -C "$repo" status --short -- "$docs" ;; esac  # what to commit, when in the checkout
