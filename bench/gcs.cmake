# GCS benchmarks: batched vs naive best-matching-unit search, training step.
#   build-gcs/bench/gcs_bench --benchmark_min_time=0.5
topomap_add_benchmark(NAME gcs_bench SOURCES gcs_bench.cc LIBS topomap_gcs)
