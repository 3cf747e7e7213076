# Shared by the benchmark scripts (sourced from the project root): the executable, the
# shared settled packing, a scratch folder removed on exit, mpirun as root, and the
# median and M-format helpers.
EXE=$PWD/build/apps/granpack
DATA=$PWD/tests/data/settled-s2-n8000-r10.data
WORK=$(mktemp -d /tmp/granpack-bench.XXXXXX)
trap 'rm -rf "$WORK"' EXIT
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
median() { python3 -c "import statistics,sys; print(statistics.median(float(x) for x in sys.argv[1:]))" "$@"; }
fmt() { python3 -c "import sys; print(f'{float(sys.argv[1])/1e6:.2f} M')" "$1"; }
seconds() { python3 -c "import sys; print(float(sys.argv[2]) - float(sys.argv[1]))" "$@"; }
# A report.json's pack statistics: "phi_core phi_section height".
stats() {
  python3 -c "import json,sys; r=json.load(open(sys.argv[1])); print(r['phi_core'], r['phi_section'], r['height'])" "$1"
}
