# core/optimization: the place graph as a 2D pose graph (SE(2)), optimised
# with Ceres Solver, and the anchoring that moves cells with their places.
find_package(Ceres 2.1 REQUIRED)

add_library(topomap_optimization STATIC
    pose_graph_options.cc odometry_chain_check.cc pose_graph_2d.cc
    place_corrections.cc position_bounds.cc
    cell_anchors.cc)
target_link_libraries(topomap_optimization
    PUBLIC topomap_common absl::flat_hash_map absl::span
    PRIVATE Ceres::ceres)

# Synthetic drifted trajectories, for the tests and bench/optimization_bench.
add_library(topomap_optimization_testing STATIC pose_graph_test_util.cc)
target_link_libraries(topomap_optimization_testing PUBLIC topomap_optimization)

topomap_add_test(NAME se2_residual_test SOURCES se2_residual_test.cc
    LIBS topomap_optimization Ceres::ceres)
topomap_add_test(NAME odometry_chain_check_test
    SOURCES odometry_chain_check_test.cc LIBS topomap_optimization)
topomap_add_test(NAME pose_graph_2d_test
    SOURCES pose_graph_2d_test.cc LIBS topomap_optimization_testing)
topomap_add_test(NAME place_corrections_test
    SOURCES place_corrections_test.cc LIBS topomap_optimization)
topomap_add_test(NAME position_bounds_test SOURCES position_bounds_test.cc
    LIBS topomap_optimization)
topomap_add_test(NAME cell_anchors_test SOURCES cell_anchors_test.cc
    LIBS topomap_optimization_testing)
