# Tracking ingest against maps of 1k .. 1M cells (issue 16, item 5), and
# global relocalisation against them (item 2).
#   build/bench/scale_bench --benchmark_filter='TrackingIngest/(1000|10000)$'
#   build/bench/scale_bench --benchmark_filter='Relocalize/100000/'
#   build/bench/scale_bench --benchmark_filter='CheckpointAfterChange/100000/'
#   build/bench/scale_bench --benchmark_filter='IndexCopyWait/1000000/'
#   build/bench/scale_bench --benchmark_filter='LoopClosureHold/10000/1000000/(1|5)/'
find_package(OpenMP REQUIRED)  # faiss's config does not look for it
find_package(faiss REQUIRED)
topomap_add_benchmark(NAME scale_bench SOURCES scale_bench.cc
                      LIBS topomap_engine topomap_storage topomap_testing
                      topomap_optimization_testing faiss)
# BM_Relocalize compares the map's hnswlib index with faiss's: faiss (a
# static library from Debian's libfaiss-dev) is linked into this benchmark
# only, never into topomapd.
