# Planning benchmarks: our Dijkstra/A* against Boost Graph's
# dijkstra_shortest_paths (header-only) on the same graphs.
find_package(Boost 1.74 REQUIRED)
topomap_add_benchmark(NAME planning_bench SOURCES planning_bench.cc
    LIBS topomap_planning Boost::headers)
