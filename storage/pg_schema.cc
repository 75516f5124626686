#include "storage/pg_schema.h"

#include "absl/strings/str_cat.h"
#include "core/common/status_macros.h"

namespace topomap::storage {
namespace {

// SQLite's schema at its version 5 (schema.cc), typed: integers bigint,
// the doubles SQLite keeps typeless float8 (which keeps -0.0, NaN and
// infinities), blobs bytea. Text keys sort bytewise (COLLATE "C") like
// SQLite's, so every ORDER BY reads rows back in the same order.
constexpr const char kPgMigration1[] = R"sql(
CREATE TABLE schema_version(version bigint NOT NULL);
CREATE TABLE maps(
  id text COLLATE "C" PRIMARY KEY,
  options text NOT NULL);
CREATE TABLE sensors(
  map text COLLATE "C" NOT NULL REFERENCES maps(id) ON DELETE CASCADE,
  id text COLLATE "C" NOT NULL,
  kind bigint NOT NULL,
  dimension bigint NOT NULL,
  trust float8 NOT NULL,
  config text NOT NULL,
  ordinal bigint NOT NULL,
  PRIMARY KEY(map, id));
CREATE TABLE frames(
  log_id bigserial PRIMARY KEY,
  map text COLLATE "C" NOT NULL REFERENCES maps(id) ON DELETE CASCADE,
  vehicle text COLLATE "C" NOT NULL,
  sequence bigint NOT NULL,
  timestamp_us bigint NOT NULL,
  prior_x float8, prior_y float8, prior_heading float8,
  placed bigint NOT NULL,
  odometry_x float8, odometry_y float8, odometry_heading float8,
  corrected_x float8, corrected_y float8, corrected_heading float8,
  odometry_ok bigint NOT NULL,
  keypoints bigint NOT NULL,
  odometry_matches bigint NOT NULL,
  odometry_inliers bigint NOT NULL,
  localized bigint NOT NULL,
  localization_matches bigint NOT NULL,
  localization_support bigint NOT NULL,
  localization_confidence float8,
  nodes_added bigint NOT NULL,
  nodes_removed bigint NOT NULL,
  node_count bigint NOT NULL,
  place bigint,
  revisit bigint NOT NULL,
  payload bytea,
  tracking_state bigint NOT NULL DEFAULT 0,
  run bigint NOT NULL DEFAULT 0,
  digest bigint,
  UNIQUE(map, vehicle, run, sequence));
CREATE INDEX frames_map_log ON frames(map, log_id);
CREATE TABLE checkpoints(
  map text COLLATE "C" PRIMARY KEY REFERENCES maps(id) ON DELETE CASCADE,
  through_log_id bigint NOT NULL,
  frames bigint NOT NULL,
  next_place_id bigint NOT NULL,
  written_at bigint NOT NULL,
  loop_closure bytea);
CREATE TABLE gcs_state(
  map text COLLATE "C" NOT NULL REFERENCES maps(id) ON DELETE CASCADE,
  sensor text COLLATE "C" NOT NULL,
  dimension bigint NOT NULL,
  next_id bigint NOT NULL,
  signals bigint NOT NULL,
  counter_scale float8,
  PRIMARY KEY(map, sensor),
  FOREIGN KEY(map, sensor) REFERENCES sensors(map, id) ON DELETE CASCADE);
CREATE TABLE gcs_nodes(
  map text COLLATE "C" NOT NULL REFERENCES maps(id) ON DELETE CASCADE,
  sensor text COLLATE "C" NOT NULL,
  id bigint NOT NULL,
  prototype bytea NOT NULL,
  x float8, y float8,
  win_count bigint NOT NULL,
  signal_counter float8,
  error float8,
  last_update bigint NOT NULL,
  PRIMARY KEY(map, sensor, id),
  FOREIGN KEY(map, sensor) REFERENCES gcs_state(map, sensor)
    ON DELETE CASCADE);
CREATE TABLE gcs_edges(
  map text COLLATE "C" NOT NULL REFERENCES maps(id) ON DELETE CASCADE,
  sensor text COLLATE "C" NOT NULL,
  a bigint NOT NULL,
  b bigint NOT NULL,
  CHECK(a < b),
  PRIMARY KEY(map, sensor, a, b),
  FOREIGN KEY(map, sensor) REFERENCES gcs_state(map, sensor)
    ON DELETE CASCADE);
CREATE TABLE places(
  map text COLLATE "C" NOT NULL REFERENCES maps(id) ON DELETE CASCADE,
  id bigint NOT NULL,
  x float8, y float8, heading float8,
  vehicle text COLLATE "C" NOT NULL,
  timestamp bigint NOT NULL,
  PRIMARY KEY(map, id));
CREATE TABLE place_edges(
  map text COLLATE "C" NOT NULL REFERENCES maps(id) ON DELETE CASCADE,
  ordinal bigint NOT NULL,
  a bigint NOT NULL,
  b bigint NOT NULL,
  weight float8,
  kind bigint NOT NULL,
  PRIMARY KEY(map, ordinal),
  FOREIGN KEY(map, a) REFERENCES places(map, id) ON DELETE CASCADE,
  FOREIGN KEY(map, b) REFERENCES places(map, id) ON DELETE CASCADE);
CREATE INDEX place_edges_a ON place_edges(map, a);
CREATE INDEX place_edges_b ON place_edges(map, b);
CREATE TABLE place_nodes(
  map text COLLATE "C" NOT NULL,
  place bigint NOT NULL,
  ordinal bigint NOT NULL,
  sensor text COLLATE "C" NOT NULL,
  node bigint NOT NULL,
  PRIMARY KEY(map, place, ordinal),
  FOREIGN KEY(map, place) REFERENCES places(map, id) ON DELETE CASCADE);
CREATE TABLE vehicles(
  map text COLLATE "C" NOT NULL REFERENCES maps(id) ON DELETE CASCADE,
  id text COLLATE "C" NOT NULL,
  placed bigint NOT NULL,
  x float8, y float8, heading float8,
  position_variance float8, heading_variance float8,
  last_sequence bigint NOT NULL,
  last_place bigint,
  recent_places bytea NOT NULL,
  has_odometry bigint NOT NULL,
  odometry_sensor text NOT NULL,
  odometry_x float8, odometry_y float8, odometry_heading float8,
  odometry_reference bytea,
  odometry_inliers bytea NOT NULL,
  odometry_failures bigint NOT NULL,
  tracking bytea,
  last_run bigint NOT NULL DEFAULT 0,
  PRIMARY KEY(map, id));
CREATE TABLE place_views(
  map text COLLATE "C" NOT NULL REFERENCES maps(id) ON DELETE CASCADE,
  place bigint NOT NULL,
  metres_per_pixel float8 NOT NULL,
  texture bytea NOT NULL,
  PRIMARY KEY(map, place));
)sql";

// Version 2: map leases with fencing tokens (issue 18 item 2,
// postgres_store.h). No foreign key to maps: a lease is taken before the
// map it names is created, and outlives its deletion (so that the token of
// a map id never goes back).
constexpr const char kPgMigration2[] = R"sql(
CREATE TABLE map_leases(
  map text COLLATE "C" PRIMARY KEY,
  owner text NOT NULL,
  token bigint NOT NULL,
  expires_at timestamptz NOT NULL);
)sql";

// Version 3: odometry keyframes, as SQLite's version 6 (schema.cc,
// docs/STORAGE.md): the frame a vehicle's ground scale is measured against
// when it is not the reference, and its scale.
constexpr const char kPgMigration3[] = R"sql(
ALTER TABLE vehicles ADD COLUMN odometry_keyframe bytea;
ALTER TABLE vehicles ADD COLUMN odometry_keyframe_mpp float8;
)sql";

// Version 4: the global index's candidates of a frame, as SQLite's
// version 7 (schema.cc, docs/STORAGE.md).
constexpr const char kPgMigration4[] = R"sql(
ALTER TABLE frames ADD COLUMN global_candidates bytea;
)sql";

// Version 5: cell positions in chunks, as SQLite's version 8 (schema.cc,
// docs/STORAGE.md "Cell positions in chunks").
constexpr const char kPgMigration5[] = R"sql(
CREATE TABLE gcs_positions(
  map text COLLATE "C" NOT NULL REFERENCES maps(id) ON DELETE CASCADE,
  sensor text COLLATE "C" NOT NULL,
  chunk bigint NOT NULL,
  data bytea NOT NULL,
  PRIMARY KEY(map, sensor, chunk),
  FOREIGN KEY(map, sensor) REFERENCES gcs_state(map, sensor)
    ON DELETE CASCADE);
)sql";

constexpr const char* kPgMigrations[] = {
    kPgMigration1, kPgMigration2, kPgMigration3, kPgMigration4, kPgMigration5};

// pg_advisory_xact_lock key: "topomap" in ASCII, so that replicas opening
// one database at once migrate it one after the other.
constexpr int64_t kMigrationLock = 0x746f706f6d6170;

}  // namespace

absl::StatusOr<int64_t> ReadPgSchemaVersion(PgDatabase& db) {
  TOPOMAP_ASSIGN_OR_RETURN(
      const int64_t tables,
      db.QueryInt("SELECT count(*) FROM pg_catalog.pg_tables WHERE "
                  "schemaname = current_schema() AND "
                  "tablename = 'schema_version'"));
  if (tables == 0) return 0;
  TOPOMAP_ASSIGN_OR_RETURN(
      const int64_t version,
      db.QueryInt("SELECT coalesce(max(version), 0) FROM schema_version"));
  if (version < 0) {
    return absl::DataLossError(
        absl::StrCat("PostgreSQL schema version ", version));
  }
  return version;
}

absl::Status MigratePg(PgDatabase& db) {
  return MigratePgTo(db, kPgSchemaVersion);
}

absl::Status MigratePgTo(PgDatabase& db, int64_t target) {
  static_assert(std::size(kPgMigrations) == kPgSchemaVersion);
  if (target < 1 || target > kPgSchemaVersion) {
    return absl::InvalidArgumentError(
        absl::StrCat("no PostgreSQL schema version ", target));
  }
  TOPOMAP_ASSIGN_OR_RETURN(int64_t version, ReadPgSchemaVersion(db));
  if (version > kPgSchemaVersion) {
    return absl::FailedPreconditionError(
        absl::StrCat("the PostgreSQL database has topomap schema version ",
                     version, ", newer than this build's ", kPgSchemaVersion,
                     "; refusing to use it"));
  }
  if (version >= target) return absl::OkStatus();
  TOPOMAP_ASSIGN_OR_RETURN(PgTransaction txn, PgTransaction::Begin(db));
  TOPOMAP_RETURN_IF_ERROR(db.Exec(
      absl::StrCat("SELECT pg_advisory_xact_lock(", kMigrationLock, ")")));
  // Another replica may have migrated between the read and the lock.
  TOPOMAP_ASSIGN_OR_RETURN(version, ReadPgSchemaVersion(db));
  if (version >= target) return txn.Commit();
  for (int64_t v = version; v < target; ++v) {
    TOPOMAP_RETURN_IF_ERROR(db.Exec(kPgMigrations[v]));
  }
  TOPOMAP_RETURN_IF_ERROR(db.Exec("DELETE FROM schema_version"));
  TOPOMAP_RETURN_IF_ERROR(
      db.Exec(absl::StrCat("INSERT INTO schema_version VALUES(", target, ")")));
  return txn.Commit();
}

}  // namespace topomap::storage
