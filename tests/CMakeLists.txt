# Integration tests: each starts the real topomapd binary on a loopback
# port with a temporary database and talks to it through the generated C++
# stubs.
add_library(topomap_test_support STATIC server_process.cc test_scene.cc)
target_link_libraries(topomap_test_support PUBLIC
    topomap_proto topomap_health_proto topomap_testing topomap_common
    absl::status absl::statusor absl::strings)
target_compile_definitions(topomap_test_support PUBLIC
    TOPOMAPD_PATH="$<TARGET_FILE:topomapd>"
    TOPOMAP_OPENCV_DATA_DIR="${TOPOMAP_OPENCV_DATA_DIR}"
    TOPOMAP_TESTS_HAVE_STORAGE=$<BOOL:${TOPOMAP_SERVER_WITH_STORAGE}>)

foreach(t rpc bad_input auth concurrency restart)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${t}_test.cc)
    topomap_add_test(NAME ${t}_integration_test
        SOURCES ${t}_test.cc
        LIBS topomap_test_support
        LABELS integration
        TIMEOUT 240)
    add_dependencies(${t}_integration_test topomapd)
  endif()
endforeach()

# The README's demo line, end to end against the real server and console.
if(TARGET topomap)
  add_test(NAME demo_line
           COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/demo_test.sh
                   $<TARGET_FILE:topomapd> ${CMAKE_BINARY_DIR})
  set_tests_properties(demo_line PROPERTIES TIMEOUT 300 LABELS integration)
endif()
