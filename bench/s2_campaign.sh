#!/usr/bin/env bash
# The whole S2 campaign side by side: COUNT spheres sedimented with Stokes drag b = 0.2
# in R = 10 d (flat base) from a cloud at fill fraction 0.13 above z = 10 d, relaxed with
# the drag to 1e-8 (at most 100 tau; the energy compared every 1000 steps on both sides,
# as fix halt 1000), measured. granpack on 2 ranks and with 2 threads
# against LAMMPS built with the same flags on 2 ranks (bench/lammps/in.s2: the same
# cloud, read from the data file granpack's sediment phase gives after its first step;
# fix viscous, wall/gran, halt, balance), alternated, REPS rounds, a seed per round.
# Prints each run's wall time (whole process), the medians and the pack statistics of
# both (phi_core, phi_section, height from granpack's analysis; LAMMPS' final dump
# converted with `granpack convert`).
#   bench/s2_campaign.sh [REPS] [COUNT]       # defaults 3 8000
set -euo pipefail
cd "$(dirname "$0")/.."
source bench/bench_env.sh
require_lammps
LMP_IN=$PWD/bench/lammps/in.s2
REPS=${1:-3}
COUNT=${2:-8000}

campaign() {  # seed phases
  cat <<JSON
{ "name": "s2-bench", "seed": $1,
  "contact": { "law": "hooke", "kn": 2.0e5, "gamma_n": 50.0, "mu": 0.5, "mu_wall": 0.5 },
  "container": { "radius": 10.0, "base": "flat" }, "timestep": 1.0e-4,
  "phases": [ $2 ],
  "checkpoint": { "every_steps": 0 }, "output": { "log_every_steps": 1000000 } }
JSON
}
SEDIMENT="{ \"type\": \"sediment\", \"count\": $COUNT, \"fill_fraction\": 0.13, \"drag\": 0.2"

for rep in $(seq 1 "$REPS"); do
  campaign "$rep" "$SEDIMENT },
    { \"type\": \"relax\", \"ke_per_particle\": 1.0e-8, \"max_time\": 100.0, \"drag\": 0.2, \"check_every_steps\": 1000 },
    { \"type\": \"measure\", \"name\": \"final\", \"plots\": \"none\" }" > "$WORK/s2-$rep.json"
  run_granpack_modes "$WORK/s2-$rep.json" "$rep"
  # The same cloud for LAMMPS: the sediment phase of this seed, one step long.
  campaign "$rep" "$SEDIMENT, \"time\": 1.0e-4 },
    { \"type\": \"measure\", \"name\": \"cloud\", \"plots\": \"none\" }" > "$WORK/cloud-$rep.json"
  "$EXE" run "$WORK/cloud-$rep.json" --out "$WORK/cloud-$rep" >/dev/null 2>&1
  "$EXE" convert "$WORK/cloud-$rep/snapshots/cloud.h5" "$WORK/cloud-$rep.data" >/dev/null
  sediment=$(python3 -c "import json,sys; print(json.load(open(sys.argv[1]))['phases'][0]['steps'] - 1)" "$WORK/g-$rep-2r/summary.json")
  t0=$(date +%s.%N)
  (cd "$WORK" && mpirun --oversubscribe -np 2 "$LMP" -in "$LMP_IN" -var sediment "$sediment" \
     -var data "$WORK/cloud-$rep.data" -var dump "$WORK/l-$rep.dump" -log none -screen "$WORK/lmp-$rep.out" >/dev/null 2>&1)
  T[lammps-2r]+=" $(seconds "$t0" "$(date +%s.%N)")"
  lammps_pack_stats "$rep" 10
done

campaign_table "S2 of $COUNT, $REPS alternated rounds"
