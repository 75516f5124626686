#!/usr/bin/env bash
# Builds the libFuzzer targets of fuzz/ with clang (ASan + UBSan, in a build
# folder of their own) and runs each for a bounded time over its seed
# corpus (fuzz/corpus/<target>/). Inputs found are kept in the build
# folder, never in the tree; a crash stops the script with its input in
# $BUILD_DIR/artifacts/<target>/; so does a hang (an input that runs
# longer than 20 s, `timeout-*`), of every target.
#
#   scripts/fuzz.sh [seconds per target, default 30] [target...]
#
# Environment: BUILD_DIR (default: build-fuzz), JOBS (default: nproc).
# Needs clang and libclang-rt-14-dev (Debian 12's clang package brings
# both); installs them if missing.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build_dir="${BUILD_DIR:-$root/build-fuzz}"
jobs="${JOBS:-$(nproc)}"
seconds="${1:-30}"
shift || true
targets=("$@")
if [[ ${#targets[@]} -eq 0 ]]; then
  targets=(image_gate_fuzzer descriptor_file_fuzzer proto_conversion_fuzzer
           blob_codec_fuzzer stored_map_fuzzer)
fi

if ! command -v clang++ >/dev/null ||
   ! ls /usr/lib/llvm-*/lib/clang/*/lib/linux/libclang_rt.fuzzer-x86_64.a \
        >/dev/null 2>&1; then
  sudo=""
  if [[ $(id -u) -ne 0 ]]; then sudo="sudo"; fi
  $sudo apt-get install -y --no-install-recommends clang libclang-rt-14-dev
fi

cmake -S "$root" -B "$build_dir" -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DCMAKE_C_COMPILER=clang -DCMAKE_CXX_COMPILER=clang++ \
  -DTOPOMAP_BUILD_FUZZERS=ON -DTOPOMAP_BUILD_TESTS=OFF \
  -DTOPOMAP_BUILD_BENCHMARKS=OFF >/dev/null
cmake --build "$build_dir" -j "$jobs" --target "${targets[@]}"

# Leaks are reported by ASan at exit; OpenCV's and protobuf's static
# singletons are not leaks.
export ASAN_OPTIONS="${ASAN_OPTIONS:-detect_leaks=0:allocator_may_return_null=1}"
export UBSAN_OPTIONS="${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}"
for t in "${targets[@]}"; do
  corpus="$build_dir/corpus/$t"
  artifacts="$build_dir/artifacts/$t/"
  mkdir -p "$corpus" "$artifacts"
  echo "== $t: ${seconds} s"
  # -rss_limit_mb: an input that makes the code under test allocate more
  # than this is a finding (a declared size trusted before it is checked).
  "$build_dir/fuzz/$t" -max_total_time="$seconds" -timeout=20 \
    -rss_limit_mb=2048 -malloc_limit_mb=1024 -print_final_stats=1 \
    -artifact_prefix="$artifacts" "$corpus" "$root/fuzz/corpus/$t" \
    2>&1 | grep -E "^(#[0-9]+.*(DONE|INITED)|stat::|==[0-9]+==ERROR|SUMMARY|artifact|Done)" || true
  if compgen -G "$artifacts/*" >/dev/null; then
    echo "fuzz: $t found a problem; inputs in $artifacts" >&2
    exit 1
  fi
done
echo "fuzz: ${#targets[@]} target(s), ${seconds} s each, no crash"
