cmake_minimum_required(VERSION 3.25)
project(topomap VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "Build type" FORCE)
endif()

option(TOPOMAP_BUILD_TESTS "Build the unit and integration tests" ON)
option(TOPOMAP_BUILD_BENCHMARKS "Build the Google Benchmark binaries" ON)
# The BMU search and descriptor matching are float GEMMs that use the build
# machine's vector units (AVX2/AVX-512 here): one GCS step against 1k cells
# takes 2.0 ms (bench/pipeline_bench BM_GcsStep1k). Turn it off for
# binaries that must run on other CPUs (the Docker image does). GCS replay
# is bit-exact for one binary; a map moved between builds keeps every
# acknowledged frame but may replay its unsnapshotted tail differently.
option(TOPOMAP_NATIVE_ARCH "Optimise for the build machine's CPU" ON)
# libFuzzer targets in fuzz/ (clang only; scripts/fuzz.sh builds and runs
# them in a build folder of their own). Instruments the whole tree.
option(TOPOMAP_BUILD_FUZZERS "Build the libFuzzer targets (clang)" OFF)
# AddressSanitizer + UndefinedBehaviorSanitizer, or ThreadSanitizer, over
# the whole tree (scripts/sanitize.sh); empty = none.
set(TOPOMAP_SANITIZE "" CACHE STRING "address (ASan+UBSan), thread or empty")

# -O2 with debug info by default; the hot loops (BMU search, GCS adaptation)
# are Eigen code that needs the optimiser to be useful at all.
add_compile_options(-Wall -Wextra -Wno-unused-parameter)
if(TOPOMAP_NATIVE_ARCH)
  add_compile_options(-march=native)
  # GCC 12 flags AVX-512 intrinsics inside Eigen as maybe-uninitialized
  # (clang, for the fuzzers, has no such warning and would warn of it).
  if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
    add_compile_options(-Wno-maybe-uninitialized)
  endif()
endif()

if(TOPOMAP_BUILD_FUZZERS)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "TOPOMAP_BUILD_FUZZERS needs clang (libFuzzer): "
                        "-DCMAKE_CXX_COMPILER=clang++")
  endif()
  # Errors abort, so libFuzzer keeps the input that found them.
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined
                      -fno-sanitize-recover=undefined -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
elseif(TOPOMAP_SANITIZE STREQUAL "address")
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer
                      -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
elseif(TOPOMAP_SANITIZE STREQUAL "thread")
  add_compile_options(-fsanitize=thread -fno-omit-frame-pointer)
  add_link_options(-fsanitize=thread)
  # Debian's absl::Mutex is not instrumented: every binary gets wrappers
  # that tell TSan about its locks (cmake/tsan_absl_mutex.cc says why).
  foreach(fn Mutex4LockEv Mutex6UnlockEv Mutex10ReaderLockEv
             Mutex12ReaderUnlockEv Mutex7TryLockEv MutexD1Ev)
    # -u pulls the wrappers into every binary: ld checks the references of
    # absl's own shared libraries under the wrapped names too, even in a
    # binary whose code locks no mutex.
    add_link_options(-Wl,--wrap=_ZN4absl7debian35${fn}
                     -Wl,-u,__wrap__ZN4absl7debian35${fn})
  endforeach()
  add_library(topomap_tsan_absl_mutex STATIC cmake/tsan_absl_mutex.cc)
  link_libraries(topomap_tsan_absl_mutex)
elseif(NOT TOPOMAP_SANITIZE STREQUAL "")
  message(FATAL_ERROR "TOPOMAP_SANITIZE must be address, thread or empty")
endif()

find_package(OpenCV 4.6 REQUIRED COMPONENTS core imgproc imgcodecs features2d calib3d videoio)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(absl REQUIRED)

# `cmake --install BUILD [--prefix P]` puts topomapd and topomap in P/bin.
include(GNUInstallDirs)

list(APPEND CMAKE_MODULE_PATH "${CMAKE_CURRENT_SOURCE_DIR}/cmake")
include(TopomapHelpers)

if(TOPOMAP_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  include(GoogleTest)
endif()
if(TOPOMAP_BUILD_BENCHMARKS)
  find_package(benchmark REQUIRED)
endif()

add_subdirectory(core)
add_subdirectory(storage)
add_subdirectory(proto)
add_subdirectory(server)
add_subdirectory(client)
add_subdirectory(eval)
if(TOPOMAP_BUILD_TESTS)
  add_subdirectory(tests)
endif()
if(TOPOMAP_BUILD_BENCHMARKS)
  add_subdirectory(bench)
endif()
if(TOPOMAP_BUILD_FUZZERS)
  add_subdirectory(fuzz)
endif()
