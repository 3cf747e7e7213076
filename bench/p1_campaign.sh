#!/usr/bin/env bash
# The whole P1 campaign side by side: COUNT spheres poured into R = 5 d (flat base) from
# 40 d at fill fraction 0.13, relaxed to 1e-8 (at most 60 tau; the energy compared every
# 1000 steps on both sides, as fix halt 1000), measured. granpack on 2 ranks and with 2
# threads against LAMMPS built with the same flags on 2 ranks
# (bench/lammps/in.p1: fix pour, wall/gran, halt, balance), alternated, REPS rounds.
# Prints each run's wall time (whole process), the medians and the ratio, and the pack
# statistics of both (phi_core, phi_section, height from granpack's analysis; LAMMPS'
# final dump converted with `granpack convert`), with a different seed per round.
#   bench/p1_campaign.sh [REPS] [COUNT]       # defaults 3 2000
set -euo pipefail
cd "$(dirname "$0")/.."
REPS=${1:-3}
COUNT=${2:-2000}
source bench/bench_env.sh
LMP_IN=$PWD/bench/lammps/in.p1
require_lammps

campaign() {  # seed
  cat <<JSON
{ "name": "p1-bench", "seed": $1,
  "contact": { "law": "hooke", "kn": 2.0e5, "gamma_n": 50.0, "mu": 0.5, "mu_wall": 0.5 },
  "container": { "radius": 5.0, "base": "flat" }, "timestep": 1.0e-4,
  "phases": [ { "type": "pour", "mode": "fixed", "count": $COUNT, "height": 40.0, "fill_fraction": 0.13 },
              { "type": "relax", "ke_per_particle": 1.0e-8, "max_time": 60.0, "check_every_steps": 1000 },
              { "type": "measure", "name": "final", "plots": "none" } ],
  "checkpoint": { "every_steps": 0 }, "output": { "log_every_steps": 100000 } }
JSON
}

for rep in $(seq 1 "$REPS"); do
  campaign "$rep" > "$WORK/p1-$rep.json"
  run_granpack_modes "$WORK/p1-$rep.json" "$rep"
  pour=$(python3 -c "import json,sys; print(json.load(open(sys.argv[1]))['phases'][0]['steps'])" "$WORK/g-$rep-2r/summary.json")
  t0=$(date +%s.%N)
  (cd "$WORK" && mpirun --oversubscribe -np 2 "$LMP" -in "$LMP_IN" -var pour "$pour" -var count "$COUNT" \
     -var seed $((4767 + 2 * rep)) -var dump "$WORK/l-$rep.dump" -log none -screen "$WORK/lmp-$rep.out" >/dev/null 2>&1)
  T[lammps-2r]+=" $(seconds "$t0" "$(date +%s.%N)")"
  lammps_pack_stats "$rep" 5
done

campaign_table "P1 of $COUNT, $REPS alternated rounds"
