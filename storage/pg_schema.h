#ifndef TOPOMAP_STORAGE_PG_SCHEMA_H_
#define TOPOMAP_STORAGE_PG_SCHEMA_H_

#include <cstdint>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "storage/pg_db.h"

namespace topomap::storage {

// The PostgreSQL schema (pg_schema.cc): the tables and columns of SQLite's
// schema version 5 (schema.h), with PostgreSQL types. Its own version
// count, starting at 1; the tables live in the connection's current schema
// (search_path), so one database can hold several stores. Version 2 adds
// map_leases(map, owner, token, expires_at); 3 the odometry keyframes
// (SQLite's 6); 4 the frames' global candidates (SQLite's 7); 5
// gcs_positions (SQLite's 8).
inline constexpr int64_t kPgSchemaVersion = 5;

// 0 when the schema has no schema_version table.
absl::StatusOr<int64_t> ReadPgSchemaVersion(PgDatabase& db);

// Creates or upgrades the schema in one transaction, under an advisory
// lock so that replicas starting at once do it once. FailedPrecondition for
// a schema newer than this build (nothing is written).
absl::Status MigratePg(PgDatabase& db);
// MigratePg, but to `version` (1..kPgSchemaVersion) only: for tests that
// build a database as an older build wrote it and upgrade it. Nothing
// happens to a database at or past `version`.
absl::Status MigratePgTo(PgDatabase& db, int64_t version);

}  // namespace topomap::storage

#endif  // TOPOMAP_STORAGE_PG_SCHEMA_H_
