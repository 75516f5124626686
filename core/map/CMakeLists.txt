# core/map: the place graph (localisation space) over fused vehicle poses.
add_library(topomap_map STATIC place_graph.cc)
target_link_libraries(topomap_map PUBLIC topomap_common absl::flat_hash_map
    absl::span)

topomap_add_test(NAME place_graph_test SOURCES place_graph_test.cc
    LIBS topomap_map)
