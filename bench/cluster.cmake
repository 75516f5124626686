# Ingest on PostgreSQL: one topomapd, one replica, three replicas behind
# nginx (issue 18, docs/SCALING.md):
#   build/bench/cluster_bench
if(TARGET topomap_nginx_process)
  topomap_add_benchmark(NAME cluster_bench
      SOURCES ${CMAKE_CURRENT_LIST_DIR}/cluster_bench.cc
      LIBS topomap_nginx_process topomap_pg_test_server)
  add_dependencies(cluster_bench topomapd)
endif()
