# libFuzzer targets (TOPOMAP_BUILD_FUZZERS=ON, clang only; scripts/fuzz.sh
# configures a build of its own and runs each for a bounded time). The
# whole tree is then compiled with -fsanitize=fuzzer-no-link,address,
# undefined (the root CMakeLists.txt), so the code under test reports
# coverage and memory errors; each target below adds libFuzzer's main.
#
#   image_gate_fuzzer        features::InspectImage, DecodeGrayscale
#   descriptor_file_fuzzer   client::DescriptorFile (YAML, JSON, XML)
#   proto_conversion_fuzzer  server/proto_conversion of every request, and
#                            the engine's answers back to responses
#   blob_codec_fuzzer        storage/ decoders of checkpoint and frame-log
#                            cells: blob_codec (arrays, frame features,
#                            textures, payloads, position chunks),
#                            options_codec (map options, sensor
#                            configs), re-encoded
#   stored_map_fuzzer        a stored map with one cell of one row changed,
#                            loaded by MapEngine::Open over SqliteStore
#
# Seed corpora: fuzz/corpus/<target>/ (small; fuzz.sh keeps what it finds
# in the build folder, not in the tree).
function(topomap_add_fuzzer name)
  add_executable(${name} ${name}.cc ${ARGN})
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR})
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
endfunction()

topomap_add_fuzzer(image_gate_fuzzer)
target_link_libraries(image_gate_fuzzer PRIVATE topomap_features)

# Only the reader of client/, not the whole console.
topomap_add_fuzzer(descriptor_file_fuzzer
    ${PROJECT_SOURCE_DIR}/client/descriptor_file.cc
    ${PROJECT_SOURCE_DIR}/client/file_storage_parser.cc)
find_package(ZLIB REQUIRED)
target_link_libraries(descriptor_file_fuzzer PRIVATE topomap_proto
    absl::strings ZLIB::ZLIB)

# Only the conversion files of server/ (proto_conversion and the world
# frame it converts through), not the whole service.
topomap_add_fuzzer(proto_conversion_fuzzer
    ${PROJECT_SOURCE_DIR}/server/proto_conversion.cc
    ${PROJECT_SOURCE_DIR}/server/world_frame.cc)
target_link_libraries(proto_conversion_fuzzer PRIVATE topomap_engine
    topomap_proto)

topomap_add_fuzzer(blob_codec_fuzzer)
target_link_libraries(blob_codec_fuzzer PRIVATE topomap_storage)

topomap_add_fuzzer(stored_map_fuzzer)
target_link_libraries(stored_map_fuzzer PRIVATE topomap_storage)
