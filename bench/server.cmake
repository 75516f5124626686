# Ingest and localise through gRPC against the real topomapd, and the
# engine's own rate on the same frames, and ingest through topomapd on
# PostgreSQL (BM_GrpcIngestPostgres, a server of the benchmark's own):
#   build-server/bench/server_bench --benchmark_min_time=1
if(TARGET topomap_test_support)
  topomap_add_benchmark(NAME server_bench
      SOURCES ${CMAKE_CURRENT_LIST_DIR}/server_bench.cc
      LIBS topomap_test_support topomap_engine topomap_server_lib
           topomap_pg_test_server)
  add_dependencies(server_bench topomapd)
endif()
