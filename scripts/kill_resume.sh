#!/usr/bin/env bash
# Kills a campaign with SIGKILL at random moments (including during checkpoint writes),
# resumes it, and compares the final snapshot with that of an uninterrupted run, bit for
# bit. Prints the counts: resumed / bit-identical / wrongly accepted.
#   scripts/kill_resume.sh [ROUNDS] [CAMPAIGN]
set -euo pipefail
cd "$(dirname "$0")/.."
ROUNDS=${1:-20}
CAMPAIGN=${2:-campaigns/kill-resume.json}
EXE=build/apps/granpack
CMP=build/bench/granpack-compare-snapshots
WORK=$(mktemp -d /tmp/granpack-kr.XXXXXX)
trap 'rm -rf "$WORK"' EXIT

start=$(date +%s.%N)
$EXE run "$CAMPAIGN" --out "$WORK/ref" --threads 1 >/dev/null 2>&1
total=$(echo "$(date +%s.%N) - $start" | bc)
echo "reference run: ${total} s"

resumed=0 identical=0 wrong=0 finished_early=0
for r in $(seq 1 "$ROUNDS"); do
  dir="$WORK/r$r"
  # One to three kills per round, each at a random fraction of the run time.
  kills=$((1 + RANDOM % 3))
  for k in $(seq 1 $kills); do
    frac=$(echo "scale=3; ($RANDOM % 900 + 50) / 1000" | bc)
    delay=$(echo "$total * $frac" | bc)
    resume=""; [[ -d "$dir" ]] && resume="--resume"
    $EXE run "$CAMPAIGN" --out "$dir" --threads $((1 + RANDOM % 2)) $resume >/dev/null 2>&1 &
    pid=$!
    sleep "$delay"
    kill -9 $pid 2>/dev/null || true
    wait $pid 2>/dev/null || true
  done
  if ! $EXE run "$CAMPAIGN" --out "$dir" --resume --threads $((1 + RANDOM % 2)) >/dev/null 2>&1; then
    echo "round $r: resume failed"; continue
  fi
  resumed=$((resumed + 1))
  if $CMP "$WORK/ref/snapshots/final.h5" "$dir/snapshots/final.h5" >/dev/null; then
    identical=$((identical + 1))
  else
    wrong=$((wrong + 1)); echo "round $r: final snapshot differs"
  fi
  rm -rf "$dir"
done
echo "rounds $ROUNDS  resumed $resumed  bit-identical $identical  wrongly accepted $wrong"
[[ $wrong -eq 0 && $resumed -eq $ROUNDS ]]
