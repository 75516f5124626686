# Peak memory of one frame's decoding and SIFT, per declared pixel: the
# figure behind engine::kPerceptionBytesPerPixel. Not a Google Benchmark (it
# reads the process's own VmHWM); one size per run, e.g.
#   build/bench/perception_memory_bench 1024
add_executable(perception_memory_bench
    ${CMAKE_CURRENT_SOURCE_DIR}/perception_memory_bench.cc)
target_link_libraries(perception_memory_bench PRIVATE topomap_engine
    topomap_testing)
