# core/gcs: the Growing Cell Structures network (Eigen, and hnswlib's
# header-only HNSW for the global index).
add_library(topomap_gcs STATIC
    ann_index.cc
    bmu_search.cc
    gcs_options.cc
    gcs_validator.cc
    growing_cell_structures.cc
    prototype_store.cc
    spatial_grid.cc)
find_package(Threads REQUIRED)
# hnswlib is header-only (Debian's libhnswlib-dev, a build package only).
find_path(HNSWLIB_INCLUDE_DIR hnswlib/hnswlib.h REQUIRED)
target_include_directories(topomap_gcs PRIVATE ${HNSWLIB_INCLUDE_DIR})
target_link_libraries(topomap_gcs PUBLIC topomap_common absl::btree absl::flat_hash_map absl::strings
    Threads::Threads)

topomap_add_test(NAME gcs_test
    SOURCES growing_cell_structures_test.cc bmu_search_test.cc gcs_validator_test.cc
        gcs_quality_test.cc spatial_grid_test.cc local_search_test.cc
        ann_index_test.cc
    LIBS topomap_gcs)
