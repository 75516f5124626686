# core/gcs: the Growing Cell Structures network (Eigen, and hnswlib's
# header-only HNSW for the global index).
add_library(topomap_gcs STATIC
    ann_index.cc
    bmu_search.cc
    gcs_options.cc
    gcs_validator.cc
    growing_cell_structures.cc
    prototype_rounding.cc
    prototype_store.cc
    spatial_grid.cc)
find_package(Threads REQUIRED)
# hnswlib is header-only (Debian's libhnswlib-dev, a build package only).
find_path(HNSWLIB_INCLUDE_DIR hnswlib/hnswlib.h REQUIRED)
target_include_directories(topomap_gcs PRIVATE ${HNSWLIB_INCLUDE_DIR})
# hnswlib 0.6's SSE path prefetches the neighbour after the last one of a
# full link list (hnswalg.h:214, `*(datal + j + 1)`; upstream
# nmslib/hnswlib#107 and #578): a 4-byte read past an upper layer's list,
# inside malloc's slack, whose value only feeds _mm_prefetch, which never
# faults. AddressSanitizer rightly reports it, and would stop every test that
# grows an index. Under the sanitizers hnswlib is built without its manual
# vectorisation (no prefetch, plain L2), so the rest of hnswlib and every
# line of ours stay instrumented; normal builds keep the SSE path.
if(TOPOMAP_BUILD_FUZZERS OR TOPOMAP_SANITIZE STREQUAL "address")
  set_source_files_properties(ann_index.cc PROPERTIES
      COMPILE_DEFINITIONS NO_MANUAL_VECTORIZATION)
endif()
target_link_libraries(topomap_gcs PUBLIC topomap_common absl::btree absl::flat_hash_map absl::strings
    Threads::Threads)

topomap_add_test(NAME gcs_test
    SOURCES growing_cell_structures_test.cc bmu_search_test.cc gcs_validator_test.cc
        gcs_quality_test.cc spatial_grid_test.cc local_search_test.cc
        ann_index_test.cc prototype_rounding_test.cc
    LIBS topomap_gcs)
