# Storage benchmarks: commit cost per frame (FULL vs NORMAL, group commit),
# writing and loading a 100k-node checkpoint, database bytes per node; a
# delta checkpoint after every cell of a 10k / 100k map moved (and what it
# is made of), and after 1,000 changed cells; the same commit and
# checkpoints on PostgresStore (a server of its own, or
# $TOPOMAP_BENCH_PG_URI).
#   build-storage/bench/storage_bench --benchmark_min_time=1
# TOPOMAP_BENCH_DIR chooses the folder of the database files (default
# /tmp); put it on the disk you want measured.
topomap_add_benchmark(NAME storage_bench SOURCES storage_bench.cc
    LIBS topomap_storage topomap_pg_test_server)
target_include_directories(storage_bench PRIVATE ${PROJECT_SOURCE_DIR})
