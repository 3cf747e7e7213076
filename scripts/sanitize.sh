#!/usr/bin/env bash
# The core and analysis suites under AddressSanitizer and UndefinedBehaviorSanitizer, in
# build-sanitize/ (CI runs it after the whole suite). Any report fails the run.
#   scripts/sanitize.sh
set -euo pipefail
cd "$(dirname "$0")/.."
# No vptr check: oneTBB's flow graph destroys its tasks through a base the check cannot
# see, a false positive on every graph run.
flags="-O1 -g -fsanitize=address,undefined -fno-sanitize=vptr -fno-omit-frame-pointer -fno-sanitize-recover=undefined"
cmake -S . -B build-sanitize -DCMAKE_BUILD_TYPE=Debug -DCMAKE_CXX_FLAGS_DEBUG="$flags" \
  -DCMAKE_C_FLAGS_DEBUG="$flags" -DCMAKE_EXE_LINKER_FLAGS="-fsanitize=address,undefined" >/dev/null
cmake --build build-sanitize -j"$(nproc)" --target core_tests analysis_tests node_mailbox_test >/dev/null
export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1"
export ASAN_OPTIONS="detect_leaks=0:abort_on_error=1"
# The long determinism and stiffness scenes are 20x slower here; they run in the plain suite.
build-sanitize/tests/core_tests --gtest_filter='-Determinism.*:Stiff*' --gtest_brief=1
build-sanitize/tests/analysis_tests --gtest_brief=1
OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 \
  mpirun --oversubscribe --allow-run-as-root -np 3 build-sanitize/tests/node_mailbox_test --gtest_brief=1
echo "sanitizers: core and analysis suites and the mailbox on 3 ranks clean"
