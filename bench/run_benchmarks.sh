#!/usr/bin/env bash
# Throughput on the shared settled packing (8000 spheres, R = 10 d), granpack beside
# LAMMPS in the same sitting, median of REPS runs each. Prints a markdown table.
#   bench/run_benchmarks.sh [STEPS] [REPS]
# Needs the Debian package lammps (binary lmp) and Open MPI for the LAMMPS figures.
set -euo pipefail
cd "$(dirname "$0")/.."
STEPS=${1:-5000}
REPS=${2:-3}
source bench/bench_env.sh

campaign() {  # name mu checkpoint_every
  cat > "$WORK/$1.json" <<JSON
{ "name": "$1", "contact": { "mu": $2, "mu_wall": $2 }, "container": { "radius": 10.0 },
  "phases": [ { "type": "load", "file": "$DATA" }, { "type": "run", "steps": $STEPS } ],
  "checkpoint": { "every_steps": $3, "keep": 2 }, "output": { "log_every_steps": 1000000 } }
JSON
}
campaign frictional 0.5 0
campaign frictionless 0.0 0
campaign checkpointed 0.5 10000

granpack_rate() {  # campaign threads -> particle-steps/s of the run phase
  "$EXE" run "$WORK/$1.json" --out "$WORK/out-$1-$2" --threads "$2" >/dev/null 2>&1
  python3 -c "import json,sys; s=json.load(open(sys.argv[1])); print([p for p in s['phases'] if p['type']=='run'][0]['particle_steps_per_second'])" "$WORK/out-$1-$2/summary.json"
}
granpack_bytes() {
  python3 -c "import json,sys; t=json.load(open(sys.argv[1]))['totals']; print(t['state_bytes'], t['peak_rss_bytes'])" "$WORK/out-$1-$2/summary.json"
}

LMP_IN=$PWD/bench/lammps/in.settled
lammps_rate() {
  (cd "$WORK" && mpirun --oversubscribe -np "$1" lmp -in "$LMP_IN" -var steps "$STEPS" -var data "$DATA" \
     -log none -screen "$WORK/lmp.out" >/dev/null 2>&1)
  awk -v n=8000 -v s="$STEPS" '/^Loop time of/ {print n*s/$4}' "$WORK/lmp.out"
}

declare -A R
for rep in $(seq 1 "$REPS"); do
  for t in 1 2; do
    R[g$t]+=" $(granpack_rate frictional $t)"
    R[lmp$t]+=" $(lammps_rate $t)"
  done
  R[free1]+=" $(granpack_rate frictionless 1)"
  R[ck1]+=" $(granpack_rate checkpointed 1)"
  R[plain1]+=" $(granpack_rate frictional 1)"
done
declare -A M
for k in "${!R[@]}"; do M[$k]=$(median ${R[$k]}); done
ratio() { python3 -c "import sys; print(f'{float(sys.argv[1])/float(sys.argv[2]):.2f}')" "$1" "$2"; }
echo "machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs); $STEPS steps, median of $REPS"
echo
echo "| run | particle-steps/s | runs |"
echo "| --- | --- | --- |"
echo "| granpack, 1 thread | $(fmt ${M[g1]}) | ${R[g1]} |"
echo "| LAMMPS, 1 rank | $(fmt ${M[lmp1]}) | ${R[lmp1]} |"
echo "| granpack, 2 threads | $(fmt ${M[g2]}) | ${R[g2]} |"
echo "| LAMMPS, 2 ranks | $(fmt ${M[lmp2]}) | ${R[lmp2]} |"
echo "| granpack frictionless, 1 thread | $(fmt ${M[free1]}) | ${R[free1]} |"
echo "| granpack, checkpoint every 10000 steps, 1 thread | $(fmt ${M[ck1]}) | ${R[ck1]} |"
echo "| granpack, no checkpoint (same sitting), 1 thread | $(fmt ${M[plain1]}) | ${R[plain1]} |"
echo
echo "ratios: granpack/LAMMPS 1 core $(ratio ${M[g1]} ${M[lmp1]}), 2 cores $(ratio ${M[g2]} ${M[lmp2]});" \
     "frictionless/frictional $(ratio ${M[free1]} ${M[g1]}); checkpointed/plain $(ratio ${M[ck1]} ${M[plain1]})"
echo "state bytes (particles + pairs) and peak RSS: frictional $(granpack_bytes frictional 1), frictionless $(granpack_bytes frictionless 1)"
