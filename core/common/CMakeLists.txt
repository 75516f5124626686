# Header-only vocabulary shared by every core library: ids, poses, statuses.
add_library(topomap_common INTERFACE)
target_include_directories(topomap_common INTERFACE ${PROJECT_SOURCE_DIR})
target_link_libraries(topomap_common INTERFACE
    Eigen3::Eigen absl::status absl::statusor absl::strings)

topomap_add_test(NAME common_test
    SOURCES pose2d_test.cc xxhash64_test.cc memory_budget_test.cc
    LIBS topomap_common)
