# Multi-sensor fusion: the second paper's integration function.
add_library(topomap_fusion integration_function.cc)
target_link_libraries(topomap_fusion PUBLIC topomap_common)

topomap_add_test(NAME fusion_test SOURCES integration_function_test.cc
                 LIBS topomap_fusion)
