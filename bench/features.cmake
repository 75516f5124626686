# The vision front end: SIFT, matching, homography estimators, odometry.
#   build/bench/features_bench --benchmark_min_time=0.5
topomap_add_benchmark(NAME features_bench
    SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/features_bench.cc
    LIBS topomap_features topomap_testing opencv_flann)
