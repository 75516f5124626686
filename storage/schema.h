#ifndef TOPOMAP_STORAGE_SCHEMA_H_
#define TOPOMAP_STORAGE_SCHEMA_H_

#include <cstdint>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "storage/sqlite_db.h"

namespace topomap::storage {

// The schema version this build writes. Migration i (1-based) takes a
// database from version i - 1 to i; version 0 is an empty file.
inline constexpr int64_t kSchemaVersion = 8;

// The version recorded in `db` (0 when there is no schema_version table).
// Reads only. DataLoss when the file is not a database or the recorded
// version is negative.
absl::StatusOr<int64_t> ReadSchemaVersion(Database& db);

// Brings `db` to kSchemaVersion: every missing migration runs in ONE
// transaction (BEGIN IMMEDIATE), so a crash leaves the old version intact.
// A current database is not written at all. Errors:
//   FailedPrecondition: the database is newer than this build (nothing is
//     written), or it needs migrating but is read-only;
//   the mapped SQLite status otherwise (Unavailable when locked).
absl::Status Migrate(Database& db);
// Migrate, but to `version` (1..kSchemaVersion) only: for tests that build
// a database as an older build wrote it and upgrade it. Nothing happens to
// a database at or past `version`.
absl::Status MigrateTo(Database& db, int64_t version);

// Table layout (see schema.cc for the DDL). Doubles that must come back bit
// for bit (poses, positions, counters) live in columns declared without a
// type: SQLite's REAL affinity stores integral reals as integers, which
// turns -0.0 into 0.0.
//
//   schema_version(version)
//   maps(id PK, options TEXT key=value)
//   sensors(map, id, kind, dimension, trust, config TEXT, ordinal)
//   frames(log_id AUTOINCREMENT, map, vehicle, sequence, timestamp_us,
//          prior_*, result columns incl. odometry and corrected pose,
//          payload BLOB or NULL after a checkpoint, tracking_state, run,
//          digest (FrameDigest as int64, NULL before version 3),
//          global_candidates (int64 array, NULL: none; version 7);
//          (map, vehicle, run, sequence) UNIQUE)
//   checkpoints(map PK, through_log_id, frames, next_place_id, written_at)
//   gcs_state(map, sensor, dimension, next_id, signals, counter_scale)
//   gcs_nodes(map, sensor, id, prototype BLOB f32 LE, x, y, win_count,
//             signal_counter, error, last_update)
//   gcs_edges(map, sensor, a, b) with a < b (no FK to gcs_nodes, see .cc)
//   gcs_positions(map, sensor, chunk, data BLOB)  version 8: the positions
//             of the cells with ids in the chunk's range that moved since
//             the last full checkpoint (blob_codec's PositionChunk); they
//             override gcs_nodes' x, y
//   places(map, id, x, y, heading, vehicle, timestamp)
//   place_edges(map, ordinal, a, b, weight, kind)
//   place_nodes(map, place, ordinal, sensor, node)   no FK to gcs_nodes
//   vehicles(map, id, ... VehicleSnapshot fields, blobs for lists and the
//            odometry reference FrameFeatures)
// Every table but schema_version references maps(id) ON DELETE CASCADE.

}  // namespace topomap::storage

#endif  // TOPOMAP_STORAGE_SCHEMA_H_
