#!/usr/bin/env bash
# Cross-check of the side-wall mobilization P(zeta) against LIGGGHTS (Debian package
# `liggghts`) on the same scene: a granpack snapshot (default: the deep S2 pack of the
# reduced study, docs/VALIDATION.md) is restarted in both codes from rest with no contact
# history, run STEPS steps with the same law, walls and frozen base, and the side-wall
# contacts of the saturated region compared (compare.py: counts, mean zeta, share at the
# Coulomb limit, two-sample Kolmogorov-Smirnov test).
#   bench/liggghts/crosscheck.sh SNAPSHOT.h5 OUTDIR [STEPS] [THREADS]
# Needs /usr/bin/python3 with h5py and numpy (python3-h5py), and granpack built in build/.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/../.." && pwd)
snapshot=$(realpath "$1")
out=$2
steps=${3:-100000}
threads=${4:-1}
mkdir -p "$out"
out=$(realpath "$out")
command -v liggghts >/dev/null || { echo "crosscheck: liggghts is not installed (apt-get install liggghts)"; exit 2; }
py=/usr/bin/python3
"$py" "$here/prepare.py" "$snapshot" "$out"
sed "s/\"steps\": 100000/\"steps\": $steps/" "$here/crosscheck.json" > "$out/crosscheck.json"
cd "$out"
t0=$(date +%s.%N)
"$root/build/apps/granpack" run crosscheck.json --out "$out/granpack" --threads "$threads" > granpack.log 2>&1
t1=$(date +%s.%N)
liggghts -in "$here/in.crosscheck" -var steps "$steps" -var data start.data -var out "$out/liggghts.dump" > liggghts.log 2>&1
t2=$(date +%s.%N)
echo "wall time: granpack $(echo "$t1 - $t0" | bc) s ($threads thread(s)), LIGGGHTS $(echo "$t2 - $t1" | bc) s (1 process)"
mu_wall=$("$py" -c "import json; print(json.load(open('crosscheck.json'))['contact']['mu_wall'])")
"$py" "$here/compare.py" "$out/granpack" "$out/liggghts.dump" "$mu_wall" "$out/comparison.json"
