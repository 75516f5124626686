# The per-frame pipeline against SIFT alone, and the engine's ingest.
#   build/bench/pipeline_bench --benchmark_min_time=2
topomap_add_benchmark(NAME pipeline_bench SOURCES pipeline_bench.cc
                      LIBS topomap_engine topomap_testing)
