# The typed C++ client library and the `topomap` operator console.
find_package(gRPC CONFIG QUIET)  # imported targets are per directory
add_library(topomap_client STATIC topomap_client.cc ingest_stream.cc)
target_link_libraries(topomap_client PUBLIC
    topomap_proto topomap_health_proto gRPC::grpc++
    absl::status absl::statusor absl::strings)
target_include_directories(topomap_client PUBLIC ${CMAKE_SOURCE_DIR})

add_library(topomap_console_lib STATIC
    map_export.cc
    map_renderer.cc
    timestamps_file.cc
    descriptor_file.cc
    file_storage_parser.cc
    commands/console.cc
    commands/maps_commands.cc
    commands/ingest_command.cc
    commands/localize_command.cc
    commands/path_command.cc
    commands/render_command.cc
    commands/watch_command.cc
    commands/backup_command.cc
    commands/health_command.cc
    commands/export_command.cc)
find_package(ZLIB REQUIRED)  # descriptor files may be gzipped
find_package(nlohmann_json 3 REQUIRED)  # every JSON the console prints
target_link_libraries(topomap_console_lib PUBLIC
    topomap_client opencv_core opencv_imgproc opencv_imgcodecs opencv_videoio
    ZLIB::ZLIB nlohmann_json::nlohmann_json)

set_source_files_properties(console_main.cc PROPERTIES
    COMPILE_DEFINITIONS "TOPOMAP_VERSION=\"${PROJECT_VERSION}\"")
add_executable(topomap console_main.cc)
target_link_libraries(topomap PRIVATE topomap_console_lib)
install(TARGETS topomap RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})

if(TOPOMAP_BUILD_TESTS)
  # Unit tests of the pieces that need no server.
  topomap_add_test(NAME client_test
      SOURCES map_renderer_test.cc descriptor_file_test.cc
              file_storage_parser_test.cc map_export_test.cc
              timestamps_file_test.cc commands/console_test.cc
      LIBS topomap_console_lib)
  # The console binary against a real topomapd.
  # tests/ defines topomap_test_support (the topomapd launcher) later in
  # the root list; linking it by name works regardless of order.
  if(EXISTS ${CMAKE_SOURCE_DIR}/tests/server_process.cc)
    topomap_add_test(NAME console_integration_test
        SOURCES console_integration_test.cc topomap_client_test.cc
                ingest_stream_test.cc
        LIBS topomap_client topomap_test_support topomap_testing
             topomap_features
        LABELS integration
        TIMEOUT 300)
    target_compile_definitions(console_integration_test PRIVATE
        TOPOMAP_CONSOLE_PATH="$<TARGET_FILE:topomap>")
    add_dependencies(console_integration_test topomapd topomap)
  endif()
  add_test(NAME docker_config_test
      COMMAND /usr/bin/python3 ${CMAKE_SOURCE_DIR}/docker/check_docker.py
              ${CMAKE_SOURCE_DIR})
endif()

add_subdirectory(python)

if(TOPOMAP_BUILD_TESTS)
  # The Docker runtime stage installs only install-deps.sh --runtime: every
  # library the binaries load must come with those packages.
  add_test(NAME runtime_packages_test
      COMMAND /usr/bin/python3 ${CMAKE_SOURCE_DIR}/docker/check_runtime_packages.py
              ${CMAKE_SOURCE_DIR} $<TARGET_FILE:topomapd> $<TARGET_FILE:topomap>)
  set_tests_properties(runtime_packages_test PROPERTIES SKIP_RETURN_CODE 77)
endif()
