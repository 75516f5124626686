# Tracking ingest against maps of 1k .. 1M cells (issue 16, item 5).
#   build/bench/scale_bench --benchmark_filter='TrackingIngest/(1000|10000)$'
topomap_add_benchmark(NAME scale_bench SOURCES scale_bench.cc
                      LIBS topomap_engine topomap_testing)
