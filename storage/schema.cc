#include "storage/schema.h"

#include <vector>

#include "absl/strings/str_cat.h"
#include "core/common/status_macros.h"

namespace topomap::storage {
namespace {

// Migration 1: the initial schema. gcs_edges deliberately has no foreign
// key to gcs_nodes: checking two parents per edge doubled the time of a
// 100k-node checkpoint (storage_bench), edges are only ever written whole
// from a consistent snapshot, and LoadMap rejects an edge to a missing node
// with DataLoss. Never edit a released migration; add a
// new one that ALTERs, and raise kSchemaVersion.
constexpr const char kMigration1[] = R"sql(
CREATE TABLE schema_version(version INTEGER NOT NULL);
CREATE TABLE maps(
  id TEXT PRIMARY KEY NOT NULL,
  options TEXT NOT NULL);
CREATE TABLE sensors(
  map TEXT NOT NULL REFERENCES maps(id) ON DELETE CASCADE,
  id TEXT NOT NULL,
  kind INTEGER NOT NULL,
  dimension INTEGER NOT NULL,
  trust REAL NOT NULL,
  config TEXT NOT NULL,
  ordinal INTEGER NOT NULL,
  PRIMARY KEY(map, id));
CREATE TABLE frames(
  log_id INTEGER PRIMARY KEY AUTOINCREMENT,
  map TEXT NOT NULL REFERENCES maps(id) ON DELETE CASCADE,
  vehicle TEXT NOT NULL,
  sequence INTEGER NOT NULL,
  timestamp_us INTEGER NOT NULL,
  prior_x, prior_y, prior_heading,
  placed INTEGER NOT NULL,
  odometry_x, odometry_y, odometry_heading,
  corrected_x, corrected_y, corrected_heading,
  odometry_ok INTEGER NOT NULL,
  keypoints INTEGER NOT NULL,
  odometry_matches INTEGER NOT NULL,
  odometry_inliers INTEGER NOT NULL,
  localized INTEGER NOT NULL,
  localization_matches INTEGER NOT NULL,
  localization_support INTEGER NOT NULL,
  localization_confidence,
  nodes_added INTEGER NOT NULL,
  nodes_removed INTEGER NOT NULL,
  node_count INTEGER NOT NULL,
  place INTEGER,
  revisit INTEGER NOT NULL,
  payload BLOB,
  UNIQUE(map, vehicle, sequence));
CREATE INDEX frames_map_log ON frames(map, log_id);
CREATE TABLE checkpoints(
  map TEXT PRIMARY KEY NOT NULL REFERENCES maps(id) ON DELETE CASCADE,
  through_log_id INTEGER NOT NULL,
  frames INTEGER NOT NULL,
  next_place_id INTEGER NOT NULL,
  written_at INTEGER NOT NULL);
CREATE TABLE gcs_state(
  map TEXT NOT NULL REFERENCES maps(id) ON DELETE CASCADE,
  sensor TEXT NOT NULL,
  dimension INTEGER NOT NULL,
  next_id INTEGER NOT NULL,
  signals INTEGER NOT NULL,
  counter_scale,
  PRIMARY KEY(map, sensor),
  FOREIGN KEY(map, sensor) REFERENCES sensors(map, id) ON DELETE CASCADE);
CREATE TABLE gcs_nodes(
  map TEXT NOT NULL REFERENCES maps(id) ON DELETE CASCADE,
  sensor TEXT NOT NULL,
  id INTEGER NOT NULL,
  prototype BLOB NOT NULL,
  x, y,
  win_count INTEGER NOT NULL,
  signal_counter,
  error,
  last_update INTEGER NOT NULL,
  PRIMARY KEY(map, sensor, id),
  FOREIGN KEY(map, sensor) REFERENCES gcs_state(map, sensor)
    ON DELETE CASCADE);
CREATE TABLE gcs_edges(
  map TEXT NOT NULL REFERENCES maps(id) ON DELETE CASCADE,
  sensor TEXT NOT NULL,
  a INTEGER NOT NULL,
  b INTEGER NOT NULL,
  CHECK(a < b),
  PRIMARY KEY(map, sensor, a, b),
  FOREIGN KEY(map, sensor) REFERENCES gcs_state(map, sensor)
    ON DELETE CASCADE) WITHOUT ROWID;
CREATE TABLE places(
  map TEXT NOT NULL REFERENCES maps(id) ON DELETE CASCADE,
  id INTEGER NOT NULL,
  x, y, heading,
  vehicle TEXT NOT NULL,
  timestamp INTEGER NOT NULL,
  PRIMARY KEY(map, id)) WITHOUT ROWID;
CREATE TABLE place_edges(
  map TEXT NOT NULL REFERENCES maps(id) ON DELETE CASCADE,
  ordinal INTEGER NOT NULL,
  a INTEGER NOT NULL,
  b INTEGER NOT NULL,
  weight,
  kind INTEGER NOT NULL,
  PRIMARY KEY(map, ordinal),
  FOREIGN KEY(map, a) REFERENCES places(map, id) ON DELETE CASCADE,
  FOREIGN KEY(map, b) REFERENCES places(map, id) ON DELETE CASCADE)
  WITHOUT ROWID;
CREATE INDEX place_edges_a ON place_edges(map, a);
CREATE INDEX place_edges_b ON place_edges(map, b);
CREATE TABLE place_nodes(
  map TEXT NOT NULL,
  place INTEGER NOT NULL,
  ordinal INTEGER NOT NULL,
  sensor TEXT NOT NULL,
  node INTEGER NOT NULL,
  PRIMARY KEY(map, place, ordinal),
  FOREIGN KEY(map, place) REFERENCES places(map, id) ON DELETE CASCADE)
  WITHOUT ROWID;
CREATE TABLE vehicles(
  map TEXT NOT NULL REFERENCES maps(id) ON DELETE CASCADE,
  id TEXT NOT NULL,
  placed INTEGER NOT NULL,
  x, y, heading,
  position_variance, heading_variance,
  last_sequence INTEGER NOT NULL,
  last_place INTEGER,
  recent_places BLOB NOT NULL,
  has_odometry INTEGER NOT NULL,
  odometry_sensor TEXT NOT NULL,
  odometry_x, odometry_y, odometry_heading,
  odometry_reference BLOB,
  odometry_inliers BLOB NOT NULL,
  odometry_failures INTEGER NOT NULL,
  PRIMARY KEY(map, id));
)sql";

// Version 2: tracking states (docs/STORAGE.md). A vehicle's tracking memory
// (engine::TrackingMemory, float64 array; NULL = the defaults) and each
// frame's tracking state (engine::TrackingState; 0 = tracking, as every
// frame before version 2 was treated).
constexpr const char* kMigration2 = R"sql(
ALTER TABLE vehicles ADD COLUMN tracking BLOB;
ALTER TABLE frames ADD COLUMN tracking_state INTEGER NOT NULL DEFAULT 0;
)sql";

// Version 3: runs and frame digests (issue 14 item 9). A frame's run
// joins the unique key, which SQLite cannot alter in place: the table is
// rebuilt (columns in the same order, then the new ones, so that
// BackupMap's INSERT ... SELECT * matches a new database's), keeping every
// log id and the AUTOINCREMENT counter, so no log id is ever reused.
// Frames logged before have run 0 and no digest (a resend of one is still
// answered as a duplicate); vehicles are in run 0.
constexpr const char* kMigration3 = R"sql(
CREATE TABLE frames_v3(
  log_id INTEGER PRIMARY KEY AUTOINCREMENT,
  map TEXT NOT NULL REFERENCES maps(id) ON DELETE CASCADE,
  vehicle TEXT NOT NULL,
  sequence INTEGER NOT NULL,
  timestamp_us INTEGER NOT NULL,
  prior_x, prior_y, prior_heading,
  placed INTEGER NOT NULL,
  odometry_x, odometry_y, odometry_heading,
  corrected_x, corrected_y, corrected_heading,
  odometry_ok INTEGER NOT NULL,
  keypoints INTEGER NOT NULL,
  odometry_matches INTEGER NOT NULL,
  odometry_inliers INTEGER NOT NULL,
  localized INTEGER NOT NULL,
  localization_matches INTEGER NOT NULL,
  localization_support INTEGER NOT NULL,
  localization_confidence,
  nodes_added INTEGER NOT NULL,
  nodes_removed INTEGER NOT NULL,
  node_count INTEGER NOT NULL,
  place INTEGER,
  revisit INTEGER NOT NULL,
  payload BLOB,
  tracking_state INTEGER NOT NULL DEFAULT 0,
  run INTEGER NOT NULL DEFAULT 0,
  digest INTEGER,
  UNIQUE(map, vehicle, run, sequence));
INSERT INTO frames_v3 SELECT *, 0, NULL FROM frames;
DELETE FROM sqlite_sequence WHERE name = 'frames_v3';
INSERT INTO sqlite_sequence(name, seq)
  SELECT 'frames_v3', seq FROM sqlite_sequence WHERE name = 'frames';
DROP TABLE frames;
ALTER TABLE frames_v3 RENAME TO frames;
CREATE INDEX frames_map_log ON frames(map, log_id);
ALTER TABLE vehicles ADD COLUMN last_run INTEGER NOT NULL DEFAULT 0;
)sql";

// Version 4: loop closure (docs/STORAGE.md). The pose graph of a map's
// checkpoint (engine::LoopClosureState, float64 array; NULL = none yet).
constexpr const char* kMigration4 = R"sql(
ALTER TABLE checkpoints ADD COLUMN loop_closure BLOB;
)sql";

// Version 5: place views (issue 13, docs/STORAGE.md). What the odometry
// camera saw at a place: its dense texture (blob_codec's EncodeTexture) and
// the ground scale it was seen at. A view never changes once its place is
// laid down, so checkpoints add the new ones and drop those of removed
// places instead of rewriting them; hence no foreign key to `places`,
// whose rows every checkpoint rewrites.
constexpr const char* kMigration5 = R"sql(
CREATE TABLE place_views(
  map TEXT NOT NULL REFERENCES maps(id) ON DELETE CASCADE,
  place INTEGER NOT NULL,
  metres_per_pixel REAL NOT NULL,
  texture BLOB NOT NULL,
  PRIMARY KEY(map, place));
)sql";

// Version 6: odometry keyframes (issue 13, docs/STORAGE.md). The frame a
// vehicle's ground scale is measured against when it is not the reference
// (blob_codec's EncodeFrameFeatures; NULL = the reference is the keyframe)
// and that keyframe's scale (NULL in maps stored before keyframes).
constexpr const char* kMigration6 = R"sql(
ALTER TABLE vehicles ADD COLUMN odometry_keyframe BLOB;
ALTER TABLE vehicles ADD COLUMN odometry_keyframe_mpp REAL;
)sql";

// Version 7: relocalisation through the global index (issue 16 item 2,
// docs/STORAGE.md). The cells the index proposed for a new or lost
// vehicle's frame (engine::GlobalCandidates, blob_codec's
// EncodeGlobalCandidates), which Apply scored and replay scores again;
// NULL for a frame searched by the exact scan, as every frame logged
// before this version was. Dropped with the payload by a checkpoint.
constexpr const char* kMigration7 = R"sql(
ALTER TABLE frames ADD COLUMN global_candidates BLOB;
)sql";

// Version 8: cell positions in chunks (issue 16 item 4, docs/STORAGE.md
// "Cell positions in chunks"). A delta checkpoint writes the positions of
// the cells that only moved (after a loop closure: every cell) here, a
// blob of up to kPositionChunkCells cells each (blob_codec's
// EncodePositionChunk), instead of one UPDATE of gcs_nodes per cell; a
// chunk's positions override those of the cells' gcs_nodes rows. Nothing
// to convert: a database of version 7 has no chunks, so every position is
// its row's, as before.
constexpr const char* kMigration8 = R"sql(
CREATE TABLE gcs_positions(
  map TEXT NOT NULL REFERENCES maps(id) ON DELETE CASCADE,
  sensor TEXT NOT NULL,
  chunk INTEGER NOT NULL,
  data BLOB NOT NULL,
  PRIMARY KEY(map, sensor, chunk),
  FOREIGN KEY(map, sensor) REFERENCES gcs_state(map, sensor)
    ON DELETE CASCADE) WITHOUT ROWID;
)sql";

const std::vector<const char*>& Migrations() {
  static const std::vector<const char*> kMigrations = {
      kMigration1, kMigration2, kMigration3, kMigration4,
      kMigration5, kMigration6, kMigration7, kMigration8};
  return kMigrations;
}

}  // namespace

absl::StatusOr<int64_t> ReadSchemaVersion(Database& db) {
  TOPOMAP_ASSIGN_OR_RETURN(
      const int64_t tables,
      db.QueryInt("SELECT count(*) FROM sqlite_schema WHERE type = 'table' "
                  "AND name = 'schema_version'"));
  if (tables == 0) return 0;
  TOPOMAP_ASSIGN_OR_RETURN(
      const int64_t version,
      db.QueryInt("SELECT max(version) FROM schema_version"));
  // MigrateTo indexes the migrations by it (stored_map_fuzzer wrote a
  // negative one, which read before the list).
  if (version < 0) {
    return absl::DataLossError(
        absl::StrCat("database ", db.path(), " has schema version ", version));
  }
  return version;
}

absl::Status Migrate(Database& db) { return MigrateTo(db, kSchemaVersion); }

absl::Status MigrateTo(Database& db, int64_t target) {
  if (target < 1 || target > kSchemaVersion) {
    return absl::InvalidArgumentError(
        absl::StrCat("no schema version ", target));
  }
  static_assert(kSchemaVersion == 8, "add the migration to Migrations()");
  TOPOMAP_ASSIGN_OR_RETURN(int64_t version, ReadSchemaVersion(db));
  if (version > kSchemaVersion) {
    return absl::FailedPreconditionError(absl::StrCat(
        "database ", db.path(), " has schema version ", version,
        ", newer than this build's ", kSchemaVersion, "; refusing to open it"));
  }
  if (version >= target) return absl::OkStatus();
  if (db.IsReadOnly()) {
    return absl::FailedPreconditionError(absl::StrCat(
        "database ", db.path(), " has schema version ", version,
        " and needs migrating to ", target, ", but it is read-only"));
  }
  TOPOMAP_ASSIGN_OR_RETURN(Transaction txn, Transaction::Begin(db));
  // Another process may have migrated between the read and the lock.
  TOPOMAP_ASSIGN_OR_RETURN(version, ReadSchemaVersion(db));
  if (version > kSchemaVersion) {
    return absl::FailedPreconditionError(
        absl::StrCat("database ", db.path(), " has schema version ", version,
                     ", newer than this build's ", kSchemaVersion));
  }
  if (version >= target) return absl::OkStatus();
  for (int64_t v = version; v < target; ++v) {
    TOPOMAP_RETURN_IF_ERROR(db.Exec(Migrations()[v]));
  }
  TOPOMAP_RETURN_IF_ERROR(db.Exec("DELETE FROM schema_version"));
  TOPOMAP_RETURN_IF_ERROR(
      db.Exec(absl::StrCat("INSERT INTO schema_version VALUES(", target, ")")));
  return txn.Commit();
}

}  // namespace topomap::storage
