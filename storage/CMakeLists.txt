# The only code that speaks SQL: SQLite and PostgreSQL schemas, migrations,
# transactions.
find_package(SQLite3 REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(PQXX REQUIRED IMPORTED_TARGET libpqxx)
pkg_check_modules(PQ REQUIRED IMPORTED_TARGET libpq)

add_library(topomap_storage STATIC
    sqlite_db.cc schema.cc options_codec.cc blob_codec.cc frame_log.cc
    checkpoint_io.cc file_guard.cc sqlite_store.cc
    pg_db.cc pg_schema.cc postgres_store.cc)
target_link_libraries(topomap_storage
    PUBLIC topomap_engine SQLite::SQLite3 absl::status absl::statusor
           absl::strings absl::span absl::flat_hash_map absl::synchronization
           absl::time
    PRIVATE PkgConfig::PQXX PkgConfig::PQ)

# A PostgreSQL server of a test's own (initdb + pg_ctl on loopback).
add_library(topomap_pg_test_server STATIC pg_test_server.cc)
target_link_libraries(topomap_pg_test_server PUBLIC topomap_storage)

# Commits frames in a loop, printing "ACK <seq>" after each; the crash test
# SIGKILLs it at random moments.
add_executable(storage_crash_child crash_child.cc)
target_link_libraries(storage_crash_child PRIVATE topomap_storage)

topomap_add_test(NAME storage_test
    SOURCES sqlite_db_test.cc schema_test.cc options_codec_test.cc
            blob_codec_test.cc sqlite_store_test.cc sqlite_store_fault_test.cc
            crash_safety_test.cc engine_persistence_test.cc
            file_guard_test.cc fsync_fault_test.cc
            incremental_checkpoint_test.cc pg_db_test.cc pg_schema_test.cc
            postgres_lease_test.cc
    LIBS topomap_storage topomap_pg_test_server topomap_testing)
if(TARGET storage_test)
  add_dependencies(storage_test storage_crash_child)
  target_compile_definitions(storage_test PRIVATE
      STORAGE_CRASH_CHILD="$<TARGET_FILE:storage_crash_child>")
endif()
