# Shared by the benchmark scripts (sourced from the project root): the executable, the
# shared settled packing, a scratch folder removed on exit, mpirun as root, and the
# median and M-format helpers.
# GRANPACK_EXE: another build of granpack (a copy, so that build/ can change meanwhile).
EXE=${GRANPACK_EXE:-$PWD/build/apps/granpack}
DATA=$PWD/tests/data/settled-s2-n8000-r10.data
WORK=$(mktemp -d /tmp/granpack-bench.XXXXXX)
trap 'rm -rf "$WORK"' EXIT
# LAMMPS built with granpack's flags (bench/build_lammps.sh); require_lammps stops without it.
LMP=$PWD/bench/lammps-build/build/lmp
require_lammps() { [[ -x $LMP ]] || { echo "no same-flags LAMMPS: run bench/build_lammps.sh first" >&2; exit 2; }; }
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
# The shared-memory transport settings granpack sets for itself before MPI_Init
# (prefer_eager_shared_memory, core/domain.hpp), given to every MPI run here, LAMMPS'
# too: the peer runs with the same transport.
export OMPI_MCA_btl_vader_eager_limit=32768 OMPI_MCA_btl_vader_single_copy_mechanism=none
median() { python3 -c "import statistics,sys; print(statistics.median(float(x) for x in sys.argv[1:]))" "$@"; }
fmt() { python3 -c "import sys; print(f'{float(sys.argv[1])/1e6:.2f} M')" "$1"; }
seconds() { python3 -c "import sys; print(float(sys.argv[2]) - float(sys.argv[1]))" "$@"; }
# A report.json's pack statistics: "phi_core phi_section height".
stats() {
  python3 -c "import json,sys; r=json.load(open(sys.argv[1])); print(r['phi_core'], r['phi_section'], r['height'])" "$1"
}
# Campaign comparisons (p1_campaign.sh, s2_campaign.sh) fill T (wall seconds) and S (pack
# statistics) by run name; declared here so the functions below can fill them.
declare -A T S
# granpack's side of round REP: CAMPAIGN on 2 ranks and with 2 threads, whole processes.
run_granpack_modes() {  # campaign.json rep
  local mode out t0
  for mode in 2r 2t; do
    out=$WORK/g-$2-$mode
    t0=$(date +%s.%N)
    # exit 4 (a relax reached its time limit) still measures: the outputs are written
    if [[ $mode == 2r ]]; then
      mpirun --oversubscribe -np 2 "$EXE" run "$1" --out "$out" --threads 1 >/dev/null 2>&1 || true
    else
      "$EXE" run "$1" --out "$out" --threads 2 >/dev/null 2>&1 || true
    fi
    T[granpack-$mode]+=" $(seconds "$t0" "$(date +%s.%N)")"
    S[granpack-$mode]+="$(stats "$out/report/final/report.json");"
  done
}
# LAMMPS' final dump of round REP (WORK/l-REP.dump) through granpack's analysis.
lammps_pack_stats() {  # rep container_radius
  "$EXE" convert "$WORK/l-$1.dump" "$WORK/l-$1.h5" --radius "$2" >/dev/null
  "$EXE" analyze "$WORK/l-$1.h5" --out "$WORK/l-$1-report" >/dev/null 2>&1 || true
  S[lammps-2r]+="$(stats "$WORK/l-$1-report/report.json");"
}
# The table of a campaign comparison: medians, every run, the pack statistics.
campaign_table() {  # what (e.g. "P1 of 2000, 3 alternated rounds")
  echo "machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs); $1; $(date -u +%F)"
  echo
  echo "| run | wall seconds, median | runs | phi_core (mean +- sd) | phi_section | height (d) |"
  echo "| --- | --- | --- | --- | --- | --- |"
  local k
  for k in granpack-2r granpack-2t lammps-2r; do python3 bench/campaign_table.py "$k" "${T[$k]}" "${S[$k]}"; done
}
