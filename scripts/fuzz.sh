#!/usr/bin/env bash
# Builds the libFuzzer targets of tests/fuzz with clang in build-fuzz/ (AddressSanitizer
# and UndefinedBehaviorSanitizer on every library) and runs each for SECONDS on its corpus
# in tests/fuzz/corpus/TARGET (CI: 60 s each). A crash, a sanitizer report, an exception
# other than InputError, a leak or an input slower than 10 s fails the run; the input
# that did it is left in build-fuzz/findings/.
#   scripts/fuzz.sh [SECONDS]        run every target (default 60 s each)
#   scripts/fuzz.sh SECONDS --merge  also fold the new inputs into the kept corpora
set -euo pipefail
cd "$(dirname "$0")/.."
seconds=${1:-60}
merge=${2:-}
if ! command -v clang++ >/dev/null || ! ls /usr/lib/llvm-*/lib/clang/*/lib/linux/libclang_rt.fuzzer-x86_64.a >/dev/null 2>&1; then
  echo "granpack fuzz: installing clang"
  SUDO=""
  [[ $(id -u) -ne 0 ]] && SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends clang >/dev/null
fi
GEN=()
command -v ninja >/dev/null && GEN=(-G Ninja)
if [[ ! -f build-fuzz/CMakeCache.txt ]]; then
  CC=clang CXX=clang++ cmake -S . -B build-fuzz "${GEN[@]}" -DCMAKE_BUILD_TYPE=RelWithDebInfo -DGRANPACK_FUZZ=ON \
    -DGRANPACK_BUILD_TESTS=OFF -DGRANPACK_NATIVE=OFF >/dev/null
fi
targets=(fuzz_campaign fuzz_sweep fuzz_lammps_data fuzz_stored_state)
cmake --build build-fuzz -j"$(nproc)" --target "${targets[@]}" >/dev/null
export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1"
export ASAN_OPTIONS="abort_on_error=1"
mkdir -p build-fuzz/findings
for t in "${targets[@]}"; do
  kept=tests/fuzz/corpus/$t
  fresh=build-fuzz/corpus/$t   # what this run finds; the kept corpus is only read
  mkdir -p "$kept" "$fresh"
  echo "granpack fuzz: $t for $seconds s (kept corpus: $(ls "$kept" | wc -l) inputs)"
  build-fuzz/tests/fuzz/$t "$fresh" "$kept" -max_total_time="$seconds" -timeout=10 -rss_limit_mb=4096 \
    -max_len=65536 -artifact_prefix=build-fuzz/findings/$t- -print_final_stats=1 2>build-fuzz/$t.log ||
    { tail -60 build-fuzz/$t.log; echo "granpack fuzz: $t found a failure (input in build-fuzz/findings/)"; exit 1; }
  grep -E "^stat::number_of_executed_units|^stat::new_units_added" build-fuzz/$t.log | tr '\n' ' '
  echo
  if [[ "$merge" == --merge ]]; then
    build-fuzz/tests/fuzz/$t -merge=1 "$kept" "$fresh" >/dev/null 2>&1
  fi
done
echo "granpack fuzz: every target ran $seconds s without a finding"
