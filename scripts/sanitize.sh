#!/usr/bin/env bash
# Builds the tests with sanitizers in build folders of their own and runs
# them with CTest:
#
#   scripts/sanitize.sh address [ctest -R regex]   ASan + UBSan: builds the
#       whole tree and runs every CTest test but runtime_packages_test
#       (core, storage, client, eval, server and integration tests; the
#       integration tests start an instrumented topomapd), in build-asan
#   scripts/sanitize.sh thread [ctest -R regex]    TSan: the unit tests of
#       core/ and storage/, in build-tsan (absl::Mutex made visible to TSan
#       by cmake/tsan_absl_mutex.cc; the script tests are not run)
#   scripts/sanitize.sh thread-server [ctest -R regex]   TSan: an
#       instrumented topomapd, server_test, web_test and the integration
#       tests, the operator page's in headless Chromium included (each
#       starts that topomapd, whose TSan report makes it exit non-zero,
#       which the tests check), in build-tsan
#   scripts/sanitize.sh all                        all three
#
# Slow: about 3x the time of the normal tests under ASan, 5-15x under TSan.
# Environment: JOBS (default: nproc); CMAKE_CXX_COMPILER_LAUNCHER=ccache
# (CMake reads it at the first configure) caches the instrumented objects.
# Exit code: CTest's.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
jobs="${JOBS:-$(nproc)}"
mode="${1:-address}"
regex="${2:-}"

core_storage_tests=(se2_residual_test odometry_chain_check_test
  pose_graph_2d_test place_corrections_test position_bounds_test
  cell_anchors_test gcs_test
  planner_test engine_test fusion_test features_test visual_odometry_test
  common_test localization_test place_graph_test testing_test storage_test
  storage_crash_child)

server_tests=(topomapd server_test rpc_integration_test
  bad_input_integration_test auth_integration_test
  concurrency_integration_test restart_integration_test tls_integration_test
  reflection_integration_test health_integration_test
  overload_integration_test config_integration_test
  shutdown_integration_test gcs_options_integration_test
  hardening_integration_test deployment_integration_test
  db_file_integration_test frame_run_integration_test
  read_only_db_integration_test perception_budget_integration_test
  watch_gap_integration_test watch_memory_integration_test
  metrics_integration_test web_test web_integration_test topomap
  console_integration_test)

# Tests that are scripts, not GoogleTest binaries: they need the whole tree
# (demo_line builds it), Docker or the installed packages.
script_tests="demo_line|deployment_scripts|docker_config_test|python_client_test|runtime_packages_test"

run() {
  # runtime_packages_test checks the binaries' shared libraries against the
  # runtime package list: an instrumented binary links libasan / libtsan,
  # which no deployment installs, so it fails there by design.
  local sanitizer="$1" dir="$2" regex="$3"
  local exclude="NOT_BUILT|runtime_packages_test"
  shift 3
  # Thread mode builds some targets only; the script tests would build or
  # look for the rest.
  if [[ $# -gt 0 ]]; then exclude="NOT_BUILT|$script_tests"; fi
  cmake -S "$root" -B "$dir" -DCMAKE_BUILD_TYPE=RelWithDebInfo \
    -DTOPOMAP_SANITIZE="$sanitizer" -DTOPOMAP_BUILD_TESTS=ON \
    -DTOPOMAP_BUILD_BENCHMARKS=OFF -DTOPOMAP_NATIVE_ARCH=ON >/dev/null
  if [[ $# -gt 0 ]]; then
    cmake --build "$dir" -j "$jobs" --target "$@"
  else
    cmake --build "$dir" -j "$jobs"
  fi
  # Tests of targets not built (thread mode) show up as *_NOT_BUILT.
  local args=(--test-dir "$dir" --output-on-failure -j "$jobs" -E "$exclude")
  if [[ -n "$regex" ]]; then args+=(-R "$regex"); fi
  if [[ -n "${label:-}" ]]; then args+=(-L "$label"); fi
  ctest "${args[@]}"
}

# Leak reports: gRPC, protobuf and OpenCV keep static singletons to exit;
# only errors fail a test.
export ASAN_OPTIONS="${ASAN_OPTIONS:-detect_leaks=0:abort_on_error=1:detect_stack_use_after_return=0}"
export UBSAN_OPTIONS="${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}"
# OpenCV, TBB, GDAL and SQLite are not instrumented: their threads' malloc,
# free and pthread calls are invisible as synchronisation (TBB's workers
# hand buffers back through atomics TSan never sees), so a cv::Mat that
# a TBB worker allocated and our thread frees is reported as a race, and
# GDAL's two-mutex init (loaded by OpenCV's imgcodecs) as a lock-order
# inversion. ignore_noninstrumented_modules drops what those libraries'
# own calls do; every access of our code is still checked.
# Debian's absl::Mutex is made visible by cmake/tsan_absl_mutex.cc.
export TSAN_OPTIONS="${TSAN_OPTIONS:-halt_on_error=1:second_deadlock_stack=1:ignore_noninstrumented_modules=1}"

case "$mode" in
  address) run address "$root/build-asan" "$regex" ;;
  thread)
    run thread "$root/build-tsan" "$regex" "${core_storage_tests[@]}"
    ;;
  thread-server)
    # Only these targets' tests (labelled), not the core/storage tests
    # that a thread run may have built in the same folder.
    label="^(server|integration)$" run thread "$root/build-tsan" "$regex" \
      "${server_tests[@]}"
    ;;
  all)
    run address "$root/build-asan" "$regex"
    run thread "$root/build-tsan" "" "${core_storage_tests[@]}"
    label="^(server|integration)$" run thread "$root/build-tsan" "" \
      "${server_tests[@]}"
    ;;
  *)
    echo "usage: scripts/sanitize.sh address|thread|thread-server|all [ctest -R regex]" >&2
    exit 2
    ;;
esac
