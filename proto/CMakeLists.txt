# The gRPC API. C++ is generated at build time with protoc and
# grpc_cpp_plugin into the build tree, so includes look like
# "topomap/v1/topomap.grpc.pb.h".
find_package(Protobuf REQUIRED)
# Debian 12 ships gRPCConfig.cmake; fall back to pkg-config where it does not.
find_package(gRPC CONFIG QUIET)
if(NOT TARGET gRPC::grpc++)
  find_package(PkgConfig REQUIRED)
  pkg_check_modules(GRPCPP REQUIRED IMPORTED_TARGET grpc++)
  add_library(gRPC::grpc++ ALIAS PkgConfig::GRPCPP)
endif()
find_program(GRPC_CPP_PLUGIN grpc_cpp_plugin REQUIRED)

# topomap_generate_proto(<target> <file.proto relative to this folder>...)
function(topomap_generate_proto target)
  set(srcs)
  foreach(rel ${ARGN})
    get_filename_component(dir ${rel} DIRECTORY)
    get_filename_component(stem ${rel} NAME_WE)
    set(out ${CMAKE_CURRENT_BINARY_DIR}/${dir}/${stem})
    add_custom_command(
        OUTPUT ${out}.pb.cc ${out}.pb.h ${out}.grpc.pb.cc ${out}.grpc.pb.h
        COMMAND ${Protobuf_PROTOC_EXECUTABLE}
            --proto_path=${CMAKE_CURRENT_SOURCE_DIR}
            --cpp_out=${CMAKE_CURRENT_BINARY_DIR}
            --grpc_out=${CMAKE_CURRENT_BINARY_DIR}
            --plugin=protoc-gen-grpc=${GRPC_CPP_PLUGIN}
            ${CMAKE_CURRENT_SOURCE_DIR}/${rel}
        DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${rel}
        COMMENT "protoc ${rel}")
    list(APPEND srcs ${out}.pb.cc ${out}.grpc.pb.cc)
  endforeach()
  add_library(${target} STATIC ${srcs})
  target_include_directories(${target} PUBLIC ${CMAKE_CURRENT_BINARY_DIR})
  target_link_libraries(${target} PUBLIC protobuf::libprotobuf gRPC::grpc++)
  # Generated code is not ours to warn about.
  target_compile_options(${target} PRIVATE -w)
endfunction()

topomap_generate_proto(topomap_proto topomap/v1/topomap.proto)
# Client stubs of grpc.health.v1 (the server uses gRPC's built-in service);
# for tests and clients only.
topomap_generate_proto(topomap_health_proto grpc/health/v1/health.proto)

if(TOPOMAP_BUILD_TESTS)
  # api_comments_test reads topomap.proto as protoc parses it, with the
  # source's comments (SourceCodeInfo), from a descriptor set made here.
  set(_api_set ${CMAKE_CURRENT_BINARY_DIR}/topomap_with_source_info.pb)
  add_custom_command(
      OUTPUT ${_api_set}
      COMMAND ${Protobuf_PROTOC_EXECUTABLE}
          --proto_path=${CMAKE_CURRENT_SOURCE_DIR}
          --include_source_info
          --descriptor_set_out=${_api_set}
          ${CMAKE_CURRENT_SOURCE_DIR}/topomap/v1/topomap.proto
      DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/topomap/v1/topomap.proto
      COMMENT "protoc --include_source_info topomap/v1/topomap.proto")
  add_custom_target(topomap_proto_source_info DEPENDS ${_api_set})
  topomap_add_test(NAME api_comments_test SOURCES api_comments_test.cc
      LIBS protobuf::libprotobuf absl::strings)
  add_dependencies(api_comments_test topomap_proto_source_info)
  target_compile_definitions(api_comments_test PRIVATE
      TOPOMAP_PROTO_DESCRIPTOR_SET="${_api_set}")
endif()
