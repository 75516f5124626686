# A long lawnmower survey through the real topomapd (issue 16, item 5): one
# row per 1,000 frames of frames/s, latency, server CPU and memory, and
# where the server's time went (its /metrics, read with cpp-httplib). Not a
# Google Benchmark (one run of about 20,700 frames, not repetitions):
#   build/bench/long_survey_bench --csv long_survey.csv
if(TOPOMAP_BUILD_BENCHMARKS AND TARGET topomap_test_support)
  find_package(PkgConfig REQUIRED)
  pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)
  add_executable(long_survey_bench ${CMAKE_CURRENT_LIST_DIR}/long_survey_bench.cc)
  target_link_libraries(long_survey_bench PRIVATE
      topomap_eval_lib topomap_test_support PkgConfig::HTTPLIB)
  target_compile_definitions(long_survey_bench PRIVATE
      TOPOMAP_OPENCV_DATA_DIR="${TOPOMAP_OPENCV_DATA_DIR}")
  add_dependencies(long_survey_bench topomapd)
endif()
