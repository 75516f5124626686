# Helpers shared by every folder's CMakeLists.txt.

# Where Debian's opencv-doc package puts its sample photographs; tests build
# their scenes from them.
set(TOPOMAP_OPENCV_DATA_DIR "/usr/share/doc/opencv-doc/examples/data"
    CACHE PATH "Folder with the opencv-doc sample images used by tests")

# topomap_add_test(NAME foo_test SOURCES foo_test.cc LIBS topomap_foo)
# A GoogleTest binary whose tests are registered with CTest one by one.
function(topomap_add_test)
  cmake_parse_arguments(T "" "NAME;TIMEOUT" "SOURCES;LIBS;LABELS" ${ARGN})
  if(NOT TOPOMAP_BUILD_TESTS)
    return()
  endif()
  add_executable(${T_NAME} ${T_SOURCES})
  target_link_libraries(${T_NAME} PRIVATE ${T_LIBS} GTest::gtest GTest::gtest_main GTest::gmock)
  target_compile_definitions(${T_NAME} PRIVATE
      TOPOMAP_OPENCV_DATA_DIR="${TOPOMAP_OPENCV_DATA_DIR}")
  if(NOT T_TIMEOUT)
    set(T_TIMEOUT 300)
  endif()
  gtest_discover_tests(${T_NAME}
      DISCOVERY_TIMEOUT 60
      PROPERTIES TIMEOUT ${T_TIMEOUT} LABELS "${T_LABELS}")
endfunction()

# topomap_add_benchmark(NAME foo_bench SOURCES foo_bench.cc LIBS topomap_foo)
function(topomap_add_benchmark)
  cmake_parse_arguments(B "" "NAME" "SOURCES;LIBS" ${ARGN})
  if(NOT TOPOMAP_BUILD_BENCHMARKS)
    return()
  endif()
  add_executable(${B_NAME} ${B_SOURCES})
  target_link_libraries(${B_NAME} PRIVATE ${B_LIBS} benchmark::benchmark benchmark::benchmark_main)
  target_compile_definitions(${B_NAME} PRIVATE
      TOPOMAP_OPENCV_DATA_DIR="${TOPOMAP_OPENCV_DATA_DIR}")
endfunction()
