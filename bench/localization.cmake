# Localisation of a 500-descriptor frame against 1k, 10k and 100k cells.
#   build/bench/localization_bench
topomap_add_benchmark(NAME localization_bench SOURCES localization_bench.cc
                      LIBS topomap_localization)
