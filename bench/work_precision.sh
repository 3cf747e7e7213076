#!/usr/bin/env bash
# Work-precision study (SPEC.md section 6): the binary collision over kn = 2e3..2e7 and
# dt = t_c/10..t_c/500 (bench/work_precision.cpp), and a small packing campaign (pour,
# relax, measure) over kn at dt = t_c/50 and over dt at kn = 2e5: phi_f, n_c and the
# stress asymptote against the finest case, each with its run time. Writes OUT/ with
# collision.dat, packing.dat and work_precision.png, and prints the tables.
#   bench/work_precision.sh [OUT]
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-runs/work-precision}
mkdir -p "$OUT"
build/bench/granpack-work-precision > "$OUT/collision.dat"
echo "## binary collision"; cat "$OUT/collision.dat"

run_case() {  # label kn dt
  local dir="$OUT/pack-$1"
  cat > "$OUT/$1.json" <<JSON
{ "name": "wp-$1", "seed": 7, "contact": { "kn": $2, "kt": $(python3 -c "print(2/7*$2)") },
  "container": { "radius": 4.0 }, "timestep": $3,
  "phases": [ { "type": "pour", "mode": "fixed", "count": 400, "height": 20.0, "fill_fraction": 0.3 },
              { "type": "relax", "ke_per_particle": 1e-6, "max_time": 150.0 },
              { "type": "measure", "name": "final", "bottom_exclusion": 2.0, "plots": "none" } ],
  "checkpoint": { "every_steps": 0 }, "output": { "log_every_steps": 100000 } }
JSON
  build/apps/granpack run "$OUT/$1.json" --out "$dir" --threads 2 >/dev/null 2>&1 || true
  python3 - "$1" "$2" "$3" "$dir" <<'PY'
import json, sys
label, kn, dt, d = sys.argv[1:]
s = json.load(open(d + "/summary.json")); r = json.load(open(d + "/report/final/report.json"))
print(label, kn, dt, r["phi_bulk"], r["coordination_core"], r["fits"].get("sigma_saturation", 0.0),
      s["totals"]["wall_seconds"], s["totals"]["max_overlap_over_d"])
PY
}
{
  echo "# label kn dt phi_bulk n_c sigma_saturation wall_seconds max_overlap"
  for kn in 2e3 2e4 2e5 2e6 2e7; do
    dt=$(python3 -c "import math; print(math.pi/math.sqrt($kn/0.5-625)/50)")
    run_case "kn$kn" "$kn" "$dt"
  done
  for dt in 2e-4 1e-4 5e-5 2.5e-5; do run_case "dt$dt" 2e5 "$dt"; done
} > "$OUT/packing.dat"
echo "## packing"; cat "$OUT/packing.dat"

if command -v gnuplot >/dev/null; then
  # One file per kn, then error against run time on log-log axes.
  for kn in 2000 20000 200000 2e+06 2e+07; do awk -v k="$kn" '$1 == k' "$OUT/collision.dat" > "$OUT/collision-$kn.dat"; done
  (cd "$OUT" && gnuplot <<'GP'
set terminal pngcairo size 900,650 font 'Sans,12'
set output 'work_precision.png'
set logscale xy
set format y '10^{%T}'
set xlabel 'run time per collision [s]'
set ylabel 'relative error'
set key outside right
set grid
files = "2000 20000 200000 2e+06 2e+07"
plot for [k in files] 'collision-'.k.'.dat' u 8:7 w lp pt 7 t 't_c, kn='.k, \
     for [k in files] 'collision-'.k.'.dat' u 8:5 w lp pt 4 dt 2 t 'e, kn='.k
GP
  )
fi
