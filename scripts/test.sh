#!/usr/bin/env bash
# Installs what is missing, builds everything (tests and benchmarks) and runs
# every test with CTest. The README's test command and .ci/run both call this.
#
#   scripts/test.sh [extra ctest arguments]
#
# Environment: BUILD_DIR (default: build), JOBS (default: nproc).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build_dir="${BUILD_DIR:-$root/build}"
jobs="${JOBS:-$(nproc)}"

"$root/scripts/install-deps.sh"
cmake -S "$root" -B "$build_dir" -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DTOPOMAP_BUILD_TESTS=ON -DTOPOMAP_BUILD_BENCHMARKS=ON
cmake --build "$build_dir" -j "$jobs"
ctest --test-dir "$build_dir" --output-on-failure -j "$jobs" "$@"
