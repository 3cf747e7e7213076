#!/usr/bin/env bash
# Many ranks beside threads, and beside LAMMPS, in one sitting (median of REPS runs):
#  - the shared settled packing (8000 spheres, R = 10 d), STEPS steps;
#  - a pour where the pile grows from the bottom (COUNT spheres into R = 6 d from
#    z = 19-20 d, fill fraction 0.4, then 4 tau), where the slab boundaries must move.
# granpack: 2 ranks x 1 thread and 1 rank x 2 threads; LAMMPS: 2 ranks with its
# balance (settled: balance shift z; pour: fix balance every 1000 steps).
#   bench/mpi_benchmark.sh [STEPS] [REPS] [COUNT]
set -euo pipefail
cd "$(dirname "$0")/.."
STEPS=${1:-5000}
REPS=${2:-3}
COUNT=${3:-1500}
source bench/bench_env.sh

cat > "$WORK/settled.json" <<JSON
{ "name": "settled", "container": { "radius": 10.0 },
  "phases": [ { "type": "load", "file": "$DATA" }, { "type": "run", "steps": $STEPS } ],
  "checkpoint": { "every_steps": 0 }, "output": { "log_every_steps": 1000 } }
JSON
cat > "$WORK/pour.json" <<JSON
{ "name": "pour", "seed": 3, "container": { "radius": 6.0 },
  "phases": [ { "type": "pour", "mode": "fixed", "count": $COUNT, "height": 20.0, "fill_fraction": 0.4 },
              { "type": "run", "time": 4.0 } ],
  "checkpoint": { "every_steps": 0 }, "output": { "log_every_steps": 10000 } }
JSON

# ranks threads campaign -> "particle-steps/s steps imbalance" of the whole campaign
granpack() {
  local out="$WORK/out-$3-$1x$2"
  rm -rf "$out"
  # mpirun binds each rank to one core: a rank of several threads must not be bound.
  local bind=()
  [ "$2" -gt 1 ] && bind=(--bind-to none)
  mpirun --oversubscribe "${bind[@]}" -np "$1" "$EXE" run "$WORK/$3.json" --out "$out" --threads "$2" >/dev/null 2>&1
  python3 - "$out" <<'PY'
import json, sys
s = json.load(open(sys.argv[1] + "/summary.json"))
runs = [p for p in s["phases"] if p["type"] == "run"]
# settled: the run phase alone (no load); pour: the whole campaign
rate = s["totals"]["particle_steps_per_second"] if s["campaign"] == "pour" else runs[0]["particle_steps_per_second"]
imb = [json.loads(l).get("imbalance", 1.0) for l in open(sys.argv[1] + "/log.jsonl")]
print(rate, int(s["totals"]["steps"]), max(imb))
PY
}
# ranks input steps -> particle-steps/s (particles integrated over the thermo lines)
lammps() {
  (cd "$WORK" && mpirun --oversubscribe -np "$1" lmp -in "$2" -var steps "$3" -var data "$DATA" -var count "$COUNT" \
     -log none -screen "$WORK/lmp.out" >/dev/null 2>&1)
  python3 - "$WORK/lmp.out" <<'PY'
import re, sys
text = open(sys.argv[1]).read()
m = re.search(r"Loop time of ([0-9.e+-]+) on \d+ procs for (\d+) steps with (\d+) atoms", text)
loop, steps_run, atoms_end = float(m.group(1)), int(m.group(2)), int(m.group(3))
rows = [l.split() for l in text.splitlines() if re.match(r"^\s+\d+\s+\d+\s+\S+\s*$", l)]
if len(rows) >= 2:  # a growing pour: integrate the atom count of the thermo lines
    steps = [int(r[0]) for r in rows]; atoms = [int(r[1]) for r in rows]
    work = sum((steps[k + 1] - steps[k]) * atoms[k + 1] for k in range(len(rows) - 1))
else:
    work = steps_run * atoms_end
print(work / loop)
PY
}

declare -A R
pour_steps=0
for rep in $(seq 1 "$REPS"); do
  for cfg in "2 1" "1 2"; do
    set -- $cfg
    read -r rate _ imb < <(granpack "$1" "$2" settled); R[s$1x$2]+=" $rate"; R[si$1x$2]+=" $imb"
    read -r rate pour_steps imb < <(granpack "$1" "$2" pour); R[p$1x$2]+=" $rate"; R[pi$1x$2]+=" $imb"
  done
  R[ls]+=" $(lammps 2 "$PWD/bench/lammps/in.settled" "$STEPS")"
  R[lp]+=" $(lammps 2 "$PWD/bench/lammps/in.pour" "$pour_steps")"
done
echo "machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs); median of $REPS"
echo
echo "| run | settled, $STEPS steps | pour of $COUNT, $pour_steps steps | largest imbalance (settled / pour) |"
echo "| --- | --- | --- | --- |"
for cfg in 2x1 1x2; do
  label=$([ "$cfg" = 2x1 ] && echo "2 ranks x 1 thread" || echo "1 rank x 2 threads")
  echo "| granpack, $label | $(fmt "$(median ${R[s$cfg]})") | $(fmt "$(median ${R[p$cfg]})") | $(median ${R[si$cfg]}) / $(median ${R[pi$cfg]}) |"
done
echo "| LAMMPS, 2 ranks | $(fmt "$(median ${R[ls]})") | $(fmt "$(median ${R[lp]})") | |"
echo
for k in s2x1 s1x2 ls p2x1 p1x2 lp; do echo "runs $k:${R[$k]}"; done
