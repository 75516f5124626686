# Benchmarks print numbers; tests never time anything. Each binary is a
# Google Benchmark main (long_survey_bench is one long run that prints a
# table); run them from the build tree, e.g.
#   build/bench/gcs_bench --benchmark_min_time=0.5
foreach(part features gcs planning pipeline localization optimization server storage
    perception_memory scale long_survey cluster)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${part}.cmake)
    include(${CMAKE_CURRENT_SOURCE_DIR}/${part}.cmake)
  endif()
endforeach()
