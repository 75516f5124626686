# topomapd: the gRPC service over core/engine (and storage/ when present).
find_package(spdlog REQUIRED)
find_package(gRPC CONFIG QUIET)
find_package(OpenSSL REQUIRED)  # TLS file checks; gRPC links it anyway
find_package(prometheus-cpp CONFIG REQUIRED)  # --metrics-listen
find_package(nlohmann_json 3 REQUIRED)          # --http-listen's JSON
find_package(PkgConfig REQUIRED)
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)

# The operator page's files, embedded into topomapd (server/web/).
set(_web_assets
    ${CMAKE_CURRENT_SOURCE_DIR}/web/index.html
    ${CMAKE_CURRENT_SOURCE_DIR}/web/app.js
    ${CMAKE_CURRENT_SOURCE_DIR}/web/style.css)
set(_web_header ${CMAKE_CURRENT_BINARY_DIR}/generated/server/web/web_assets.h)
# '|' between the files: a ';' list would be split into separate arguments.
string(REPLACE ";" "|" _web_assets_arg "${_web_assets}")
add_custom_command(
    OUTPUT ${_web_header}
    COMMAND ${CMAKE_COMMAND} -DOUTPUT=${_web_header} "-DASSETS=${_web_assets_arg}"
            -P ${CMAKE_SOURCE_DIR}/cmake/EmbedAssets.cmake
    DEPENDS ${_web_assets} ${CMAKE_SOURCE_DIR}/cmake/EmbedAssets.cmake
    COMMENT "Embedding the operator page (server/web/)"
    VERBATIM)

# The SQLite store comes from storage/ (another part of the tree); without
# it the server keeps maps in memory (BackupMap is FAILED_PRECONDITION).
if(EXISTS ${CMAKE_SOURCE_DIR}/storage/CMakeLists.txt)
  set(_topomap_storage_default ON)
else()
  set(_topomap_storage_default OFF)
endif()
option(TOPOMAP_SERVER_WITH_STORAGE "Link topomapd with storage/ (SQLite)"
       ${_topomap_storage_default})

add_library(topomap_server_lib STATIC
    backup_service.cc
    call_counter.cc
    call_scope.cc
    health_monitor.cc
    health_service.cc
    heap_releaser.cc
    ingest_queue.cc
    ingest_summary.cc
    inspection_service.cc
    json_log_format.cc
    listen_policy.cc
    log_safe.cc
    map_frames.cc
    map_ownership.cc
    map_service.cc
    mapping_service.cc
    navigation_service.cc
    observed_store.cc
    open_streams.cc
    proto_conversion.cc
    rpc_metrics_interceptor.cc
    server_metrics.cc
    server_options.cc
    status_conversion.cc
    stream_limiter.cc
    timed_store.cc
    tls_files.cc
    world_frame.cc
    token_authorizer.cc
    topomap_server.cc
    watch_hub.cc
    web/http_front.cc
    web/web_json.cc
    ${_web_header})
target_include_directories(topomap_server_lib PRIVATE
    ${CMAKE_CURRENT_BINARY_DIR}/generated)
target_link_libraries(topomap_server_lib PUBLIC
    topomap_engine topomap_proto topomap_health_proto topomap_common
    gRPC::grpc++ gRPC::grpc++_reflection spdlog::spdlog OpenSSL::Crypto
    prometheus-cpp::core nlohmann_json::nlohmann_json PkgConfig::HTTPLIB
    absl::status absl::statusor absl::strings)
if(TOPOMAP_SERVER_WITH_STORAGE)
  target_link_libraries(topomap_server_lib PUBLIC topomap_storage)
  target_compile_definitions(topomap_server_lib PRIVATE TOPOMAP_HAVE_STORAGE=1)
else()
  target_compile_definitions(topomap_server_lib PRIVATE TOPOMAP_HAVE_STORAGE=0)
endif()

# --version: only the file that prints it sees the version.
set_source_files_properties(server_options.cc PROPERTIES
    COMPILE_DEFINITIONS "TOPOMAP_VERSION=\"${PROJECT_VERSION}\"")

add_executable(topomapd main.cc)
target_link_libraries(topomapd PRIVATE topomap_server_lib ${OpenCV_LIBS})
install(TARGETS topomapd RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})

topomap_add_test(NAME server_test
    SOURCES proto_conversion_test.cc server_options_test.cc
            status_conversion_test.cc token_authorizer_test.cc
            watch_hub_test.cc observed_store_test.cc health_service_test.cc
            ingest_queue_test.cc log_safe_test.cc
            stream_limiter_test.cc listen_policy_test.cc
            server_metrics_test.cc json_log_format_test.cc
            ingest_summary_test.cc heap_releaser_test.cc world_frame_test.cc
    LIBS topomap_server_lib
    LABELS server)

# A replica's leases (--replica-id) on a PostgreSQL server of the test's
# own (storage/pg_test_server.h).
if(TOPOMAP_SERVER_WITH_STORAGE)
  topomap_add_test(NAME map_ownership_test
      SOURCES map_ownership_test.cc
      LIBS topomap_server_lib topomap_pg_test_server
      LABELS server)
endif()

topomap_add_test(NAME web_test
    SOURCES web/web_json_test.cc web/http_front_test.cc
    LIBS topomap_server_lib
    LABELS server)
