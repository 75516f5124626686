# Integration tests: each starts the real topomapd binary on a loopback
# port with a temporary database and talks to it through the generated C++
# stubs.
add_library(topomap_test_support STATIC
    map_readback.cc server_process.cc test_scene.cc)
target_link_libraries(topomap_test_support PUBLIC
    topomap_proto topomap_health_proto topomap_testing topomap_common
    absl::status absl::statusor absl::strings)
target_compile_definitions(topomap_test_support PUBLIC
    TOPOMAPD_PATH="$<TARGET_FILE:topomapd>"
    TOPOMAP_OPENCV_DATA_DIR="${TOPOMAP_OPENCV_DATA_DIR}"
    TOPOMAP_TESTS_HAVE_STORAGE=$<BOOL:${TOPOMAP_SERVER_WITH_STORAGE}>)

# Client stubs of grpc.reflection.v1alpha (Debian ships the server side in
# libgrpc++_reflection but not the .proto), for reflection_test only.
# protoc and its gRPC plugin are the ones proto/ found.
set(_refl_out ${CMAKE_CURRENT_BINARY_DIR}/grpc/reflection/v1alpha/reflection)
add_custom_command(
    OUTPUT ${_refl_out}.pb.cc ${_refl_out}.pb.h
           ${_refl_out}.grpc.pb.cc ${_refl_out}.grpc.pb.h
    COMMAND ${Protobuf_PROTOC_EXECUTABLE}
        --proto_path=${CMAKE_CURRENT_SOURCE_DIR}/proto
        --cpp_out=${CMAKE_CURRENT_BINARY_DIR}
        --grpc_out=${CMAKE_CURRENT_BINARY_DIR}
        --plugin=protoc-gen-grpc=${GRPC_CPP_PLUGIN}
        ${CMAKE_CURRENT_SOURCE_DIR}/proto/grpc/reflection/v1alpha/reflection.proto
    DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/proto/grpc/reflection/v1alpha/reflection.proto
    COMMENT "protoc grpc/reflection/v1alpha/reflection.proto")
add_library(topomap_reflection_proto STATIC
    ${_refl_out}.pb.cc ${_refl_out}.grpc.pb.cc)
target_include_directories(topomap_reflection_proto PUBLIC
    ${CMAKE_CURRENT_BINARY_DIR})
# Through topomap_proto: protobuf and gRPC's imported targets live there.
target_link_libraries(topomap_reflection_proto PUBLIC topomap_proto)
target_compile_options(topomap_reflection_proto PRIVATE -w)

foreach(t rpc bad_input auth concurrency restart tls reflection health
          overload config shutdown gcs_options hardening deployment db_file
          frame_run read_only_db perception_budget watch_gap watch_memory
          loop_closure)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${t}_test.cc)
    topomap_add_test(NAME ${t}_integration_test
        SOURCES ${t}_test.cc
        LIBS topomap_test_support
        LABELS integration
        TIMEOUT 240)
    add_dependencies(${t}_integration_test topomapd)
  endif()
endforeach()
if(TARGET hardening_integration_test)
  # The tests corrupt a stopped server's database on purpose.
  find_package(SQLite3 REQUIRED)
  target_link_libraries(hardening_integration_test PRIVATE SQLite::SQLite3)
endif()
# --metrics-listen scraped over HTTP (Debian's cpp-httplib) while the real
# client library ingests.
find_package(PkgConfig REQUIRED)
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)
topomap_add_test(NAME metrics_integration_test
    SOURCES metrics_test.cc
    LIBS topomap_test_support topomap_client PkgConfig::HTTPLIB
    LABELS integration
    TIMEOUT 240)
add_dependencies(metrics_integration_test topomapd)

# The same survey in an image-frame map and an ENU one (MapOptions.
# world_frame): every answer is the same pose in the other frame; the
# export through the client library's writers.
topomap_add_test(NAME world_frame_integration_test
    SOURCES world_frame_test.cc
    LIBS topomap_test_support topomap_console_lib
    LABELS integration
    TIMEOUT 240)
add_dependencies(world_frame_integration_test topomapd)

# The operator page (--http-listen) in a real headless Chromium, over the
# DevTools protocol on a pipe; skipped when chromium is not installed.
find_package(nlohmann_json 3 REQUIRED)
topomap_add_test(NAME web_integration_test
    SOURCES web_test.cc headless_chromium.cc
    LIBS topomap_test_support topomap_client PkgConfig::HTTPLIB
         nlohmann_json::nlohmann_json
    LABELS integration
    TIMEOUT 240)
add_dependencies(web_integration_test topomapd)

if(TARGET deployment_integration_test)
  target_compile_definitions(deployment_integration_test PRIVATE
      TOPOMAP_VERSION="${PROJECT_VERSION}")
endif()
if(TARGET reflection_integration_test)
  target_link_libraries(reflection_integration_test PRIVATE
      topomap_reflection_proto)
endif()

# The README's demo line, end to end against the real server and console.
if(TARGET topomap)
  # cmake --install, --version of both binaries, and the container scripts
  # (entrypoint refusal, the TLS health check) outside a container.
  add_test(NAME deployment_scripts
           COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/deployment_test.sh
                   ${CMAKE_BINARY_DIR} ${PROJECT_VERSION})
  set_tests_properties(deployment_scripts PROPERTIES
      TIMEOUT 120 LABELS integration)
  add_test(NAME demo_line
           COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/demo_test.sh
                   $<TARGET_FILE:topomapd> ${CMAKE_BINARY_DIR})
  set_tests_properties(demo_line PROPERTIES TIMEOUT 300 LABELS integration)
  # The README's console session, command by command, against the real
  # server on the frames scripts/make_readme_frames.py writes.
  add_test(NAME readme_session
           COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/readme_session_test.py
                   $<TARGET_FILE:topomapd> $<TARGET_FILE:topomap>
                   ${CMAKE_SOURCE_DIR})
  set_tests_properties(readme_session PROPERTIES TIMEOUT 300 LABELS integration)
endif()
# topomapd on PostgreSQL (--db postgresql://...): a PostgreSQL server of the
# test's own (storage/pg_test_server.h).
if(TOPOMAP_SERVER_WITH_STORAGE)
  topomap_add_test(NAME postgres_integration_test
      SOURCES postgres_test.cc
      LIBS topomap_test_support topomap_pg_test_server
      LABELS integration
      TIMEOUT 240)
  if(TARGET postgres_integration_test)
    add_dependencies(postgres_integration_test topomapd)
  endif()
endif()
# Three replicas (--replica-id) behind a real nginx, on a PostgreSQL server
# of the test's own, with replicas killed during ingest (issue 18); skipped
# at configure time without nginx.
find_program(TOPOMAP_NGINX nginx PATHS /usr/sbin)
if(TOPOMAP_SERVER_WITH_STORAGE AND TOPOMAP_NGINX)
  add_library(topomap_nginx_process STATIC nginx_process.cc)
  target_link_libraries(topomap_nginx_process PUBLIC topomap_test_support)
  target_compile_definitions(topomap_nginx_process PRIVATE
      TOPOMAP_NGINX="${TOPOMAP_NGINX}"
      TOPOMAP_NGINX_TEMPLATE="${PROJECT_SOURCE_DIR}/docker/nginx-cluster.conf.in")
  topomap_add_test(NAME cluster_integration_test
      SOURCES cluster_test.cc
      LIBS topomap_nginx_process topomap_pg_test_server topomap_client
      LABELS integration
      TIMEOUT 600)
  if(TARGET cluster_integration_test)
    add_dependencies(cluster_integration_test topomapd)
  endif()
endif()
