#!/usr/bin/env bash
# Cost against N: the shared settled pack stacked 1, 8 and 25 times (8,000, 64,000 and
# 200,000 spheres in R = 10 d; bench/stack_pack.py), STEPS steps of each in granpack (1
# and 2 threads) and in LAMMPS built with the same flags (bench/build_lammps.sh; 1 and 2
# ranks), alternated, REPS rounds. Prints particle-steps/s (medians), granpack's state
# bytes per particle (summary.json) and the peak resident memory of every run
# (/usr/bin/time), and the ratios to N = 8,000.
#   bench/n_scaling.sh [STEPS] [REPS] [COPIES...]     # defaults 2000 3, copies 1 8 25
set -euo pipefail
cd "$(dirname "$0")/.."
STEPS=${1:-2000}
REPS=${2:-3}
shift $(( $# >= 2 ? 2 : $# )) || true
COPIES=("$@")
((${#COPIES[@]})) || COPIES=(1 8 25)
source bench/bench_env.sh
require_lammps
LMP_IN=$PWD/bench/lammps/in.settled

for k in "${COPIES[@]}"; do
  python3 bench/stack_pack.py "$DATA" "$k" "$WORK/stack$k.data" >/dev/null
  cat > "$WORK/stack$k.json" <<JSON
{ "name": "stack$k", "contact": { "mu": 0.5, "mu_wall": 0.5 }, "container": { "radius": 10.0 },
  "phases": [ { "type": "load", "file": "$WORK/stack$k.data" }, { "type": "run", "steps": $STEPS } ],
  "checkpoint": { "every_steps": 0, "keep": 2 }, "output": { "log_every_steps": 100000000 } }
JSON
done

granpack_run() {  # copies threads -> "rate rss_kb state_bytes_per_particle"
  local out=$WORK/g-$1-$2
  rm -rf "$out"
  /usr/bin/time -f %M -o "$WORK/rss" "$EXE" run "$WORK/stack$1.json" --out "$out" --threads "$2" >/dev/null 2>&1
  python3 -c "
import json,sys
s=json.load(open(sys.argv[1])); r=[p for p in s['phases'] if p['type']=='run'][0]
print(r['particle_steps_per_second'], open(sys.argv[2]).read().strip(), s['totals']['state_bytes']/s['totals']['particles'])" \
    "$out/summary.json" "$WORK/rss"
}
lammps_run() {  # copies ranks -> "rate peak_rss_kb" (1 rank: the process itself, no mpirun)
  if [[ $2 == 1 ]]; then
    (cd "$WORK" && /usr/bin/time -f %M -o "$WORK/rss" "$LMP" -in "$LMP_IN" -var steps "$STEPS" \
       -var data "$WORK/stack$1.data" -log none -screen "$WORK/lmp.out" >/dev/null 2>&1) || true
  else
    (cd "$WORK" && mpirun --oversubscribe -np "$2" "$LMP" -in "$LMP_IN" -var steps "$STEPS" \
       -var data "$WORK/stack$1.data" -log none -screen "$WORK/lmp.out" >/dev/null 2>&1) || true
    echo 0 > "$WORK/rss"
  fi
  awk -v n=$((8000 * $1)) -v s="$STEPS" '/^Loop time of/ {printf "%s ", n*s/$4}' "$WORK/lmp.out"
  cat "$WORK/rss"
}

declare -A RATE MEM STATE
for rep in $(seq 1 "$REPS"); do
  for k in "${COPIES[@]}"; do
    for t in 1 2; do
      read -r rate rss state < <(granpack_run "$k" "$t")
      RATE[g-$k-$t]+=" $rate"; MEM[g-$k-$t]=$rss; STATE[$k]=$state
      read -r rate mem < <(lammps_run "$k" "$t")
      RATE[l-$k-$t]+=" $rate"; MEM[l-$k-$t]=$mem
    done
  done
done

echo "machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs); $STEPS steps, $REPS alternated rounds; $(date -u +%F)"
echo
echo "| N | run | particle-steps/s, median (runs) | vs N = 8,000 | peak memory | granpack state bytes per particle |"
echo "| --- | --- | --- | --- | --- | --- |"
for k in "${COPIES[@]}"; do
  for t in 1 2; do
    for who in g l; do
      name=$([[ $who == g ]] && echo "granpack, $t thread(s)" || echo "LAMMPS same flags, $t rank(s)")
      m=$(median ${RATE[$who-$k-$t]})
      base=$(median ${RATE[$who-${COPIES[0]}-$t]})
      runs=$(python3 -c "import sys; print(', '.join(f'{float(x)/1e6:.2f}' for x in sys.argv[1:]))" ${RATE[$who-$k-$t]})
      mem=$(python3 -c "import sys; v=float(sys.argv[1]); print(f'{v/1024:.0f} MB' if v > 0 else '')" "${MEM[$who-$k-$t]}")
      st=$([[ $who == g ]] && python3 -c "import sys; print(f'{float(sys.argv[1]):.0f}')" "${STATE[$k]}" || echo "")
      echo "| $((8000 * k)) | $name | $(fmt "$m") ($runs) | $(python3 -c "print(f'{$m/$base:.2f}')") | $mem | $st |"
    done
  done
done
echo
echo "(peak memory: the peak resident set of the one process, /usr/bin/time; at 2 ranks LAMMPS is not measured)"
