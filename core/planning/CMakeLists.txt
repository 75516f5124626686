# core/planning: Dijkstra and A* over the place graph.
add_library(topomap_planning STATIC planner.cc)
target_link_libraries(topomap_planning PUBLIC topomap_map)

topomap_add_test(NAME planner_test SOURCES planner_test.cc
    LIBS topomap_planning)
