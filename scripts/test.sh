#!/usr/bin/env bash
# Installs what is missing, builds everything (tests and benchmarks), runs
# every test with CTest, then the libFuzzer targets of fuzz/ for a bounded
# time each (scripts/fuzz.sh: a clang ASan + UBSan build of the libraries
# they need, in build-fuzz; a crash fails the run with its input kept in
# build-fuzz/artifacts/). The README's test command and .ci/run both call
# this.
#
#   scripts/test.sh [extra ctest arguments]
#
# Environment: BUILD_DIR (default: build), JOBS (default: nproc),
# FUZZ_SECONDS (seconds per fuzz target, default 20; 0 skips the fuzzers).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build_dir="${BUILD_DIR:-$root/build}"
jobs="${JOBS:-$(nproc)}"

"$root/scripts/install-deps.sh"
cmake -S "$root" -B "$build_dir" -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DTOPOMAP_BUILD_TESTS=ON -DTOPOMAP_BUILD_BENCHMARKS=ON
cmake --build "$build_dir" -j "$jobs"
ctest --test-dir "$build_dir" --output-on-failure -j "$jobs" "$@"
fuzz_seconds="${FUZZ_SECONDS:-20}"
if [[ "$fuzz_seconds" != 0 ]]; then
  JOBS="$jobs" "$root/scripts/fuzz.sh" "$fuzz_seconds"
fi
