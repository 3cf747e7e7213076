#!/usr/bin/env bash
# Side by side on the shared settled packing (8000 spheres, R = 10 d, Hookean with
# history, walls, gravity): granpack at 1 and 2 threads and on 2 ranks, against LAMMPS
# built with granpack's flags (bench/build_lammps.sh) and, when installed, Debian's
# package (lmp), each at 1 and 2 ranks. The runs alternate, REPS rounds; prints every
# run, the medians and the ratios of the best at each core count.
#   bench/peer_comparison.sh [STEPS] [REPS]        # defaults 10000 3
set -euo pipefail
cd "$(dirname "$0")/.."
STEPS=${1:-10000}
REPS=${2:-3}
source bench/bench_env.sh

cat > "$WORK/settled.json" <<JSON
{ "name": "settled", "contact": { "mu": 0.5, "mu_wall": 0.5 }, "container": { "radius": 10.0 },
  "phases": [ { "type": "load", "file": "$DATA" }, { "type": "run", "steps": $STEPS } ],
  "checkpoint": { "every_steps": 0, "keep": 2 }, "output": { "log_every_steps": 100000000 } }
JSON

declare -A PEERS
BUILT=$PWD/bench/lammps-build/build/lmp
[[ -x $BUILT ]] && PEERS[lammps-same-flags]=$BUILT
command -v lmp >/dev/null && PEERS[lammps-debian]=$(command -v lmp)
[[ ${#PEERS[@]} -gt 0 ]] || echo "no LAMMPS found (bench/build_lammps.sh builds one); granpack only" >&2

granpack_rate() {  # ranks threads
  local out=$WORK/out-$1-$2
  rm -rf "$out"
  if [[ $1 == 1 && $2 == 1 ]]; then
    # On the core LAMMPS' single rank is bound to (mpirun binds rank 0 to core 0): the
    # cores of a shared machine can differ in speed by 40 %.
    taskset -c 0 "$EXE" run "$WORK/settled.json" --out "$out" --threads 1 >/dev/null 2>&1
  elif [[ $1 == 1 ]]; then
    "$EXE" run "$WORK/settled.json" --out "$out" --threads "$2" >/dev/null 2>&1
  else
    mpirun --oversubscribe --bind-to none -np "$1" "$EXE" run "$WORK/settled.json" --out "$out" --threads "$2" >/dev/null 2>&1
  fi
  python3 -c "import json,sys; s=json.load(open(sys.argv[1])); print([p for p in s['phases'] if p['type']=='run'][0]['particle_steps_per_second'])" "$out/summary.json"
}
LMP_IN=$PWD/bench/lammps/in.settled
lammps_rate() {  # binary ranks
  (cd "$WORK" && mpirun --oversubscribe -np "$2" "$1" -in "$LMP_IN" \
     -var steps "$STEPS" -var data "$DATA" -log none -screen "$WORK/lmp.out" >/dev/null 2>&1) || true
  awk -v n=8000 -v s="$STEPS" '/^Loop time of/ {print n*s/$4}' "$WORK/lmp.out"
}

declare -A R
for rep in $(seq 1 "$REPS"); do
  R[granpack-1t]+=" $(granpack_rate 1 1)"
  for name in "${!PEERS[@]}"; do R[$name-1]+=" $(lammps_rate "${PEERS[$name]}" 1)"; done
  R[granpack-2t]+=" $(granpack_rate 1 2)"
  R[granpack-2r]+=" $(granpack_rate 2 1)"
  for name in "${!PEERS[@]}"; do R[$name-2]+=" $(lammps_rate "${PEERS[$name]}" 2)"; done
done

echo "machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs); settled pack, $STEPS steps, $REPS alternated rounds; $(date -u +%F)"
echo
echo "| run | particle-steps/s, median | min-max | runs (M) |"
echo "| --- | --- | --- | --- |"
declare -A M
for k in $(printf '%s\n' "${!R[@]}" | sort); do
  M[$k]=$(median ${R[$k]})
  range=$(python3 -c "import sys; v=[float(x) for x in sys.argv[1:]]; print(f'{min(v)/1e6:.2f}-{max(v)/1e6:.2f} M')" ${R[$k]})
  runs=$(python3 -c "import sys; print(', '.join(f'{float(x)/1e6:.2f}' for x in sys.argv[1:]))" ${R[$k]})
  echo "| $k | $(fmt "${M[$k]}") | $range | $runs |"
done
echo
best() { python3 -c "import sys; print(max(float(x) for x in sys.argv[1:]))" "$@"; }
g2=$(best "${M[granpack-2t]}" "${M[granpack-2r]}")
for name in "${!PEERS[@]}"; do
  echo "granpack / $name: 1 core $(python3 -c "print(f'{${M[granpack-1t]}/${M[$name-1]}:.2f}')")," \
       "2 cores $(python3 -c "print(f'{$g2/${M[$name-2]}:.2f}')") (best of 2 threads or 2 ranks)"
done
