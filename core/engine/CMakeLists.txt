# The map engine: the one entry point the server drives.
add_library(topomap_engine
    engine_types.cc frame_digest.cc perception.cc map_state.cc
    map_state_snapshot.cc tracking.cc loop_closer.cc map_engine.cc
    map_engine_store.cc place_views.cc)
target_link_libraries(topomap_engine PUBLIC
    topomap_features topomap_gcs topomap_map topomap_planning
    topomap_localization topomap_fusion topomap_optimization topomap_common)

topomap_add_test(NAME engine_test
    SOURCES map_engine_test.cc map_engine_store_test.cc map_engine_index_build_test.cc
    tracking_test.cc
    loop_closer_test.cc frame_digest_test.cc map_state_local_search_test.cc
    map_state_global_search_test.cc
    map_state_place_views_test.cc
    LIBS topomap_engine topomap_testing
    TIMEOUT 600)
