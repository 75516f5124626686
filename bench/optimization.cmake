# Pose-graph optimisation of 1k and 10k places with a few hundred loops, and
# the re-anchoring of 100k cells that would hold the map's write lock.
#   build/bench/optimization_bench
topomap_add_benchmark(NAME optimization_bench SOURCES optimization_bench.cc
    LIBS topomap_optimization_testing)
