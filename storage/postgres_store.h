#ifndef TOPOMAP_STORAGE_POSTGRES_STORE_H_
#define TOPOMAP_STORAGE_POSTGRES_STORE_H_

#include <memory>
#include <string>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "core/engine/map_store.h"
#include "storage/pg_db.h"

namespace topomap::storage {

struct PostgresStoreOptions {
  // libpq connection string or URI, e.g.
  // "postgresql://topomap@127.0.0.1:5432/topomap". Required. Tables are
  // created in the connection's current schema when missing.
  std::string uri;

  // InvalidArgument for an empty uri.
  absl::Status Validate() const;
};

// engine::MapStore over PostgreSQL (issue 18 item 2), the same tables and
// meaning as SqliteStore (pg_schema.h): maps and sensors, the frames log
// with its payloads (bytea), checkpoints written whole or as deltas, in the
// same SQL (frame_log.cc, checkpoint_io.cc run on both stores) as
// prepared statements.
//
// Durability: every call is one transaction, committed before it returns
// OK; with the server's default synchronous_commit = on that is a WAL
// flush on the server. A client killed mid-call leaves nothing of it (the
// server rolls the open transaction back when the connection drops).
//
// Errors (all methods; nothing of a failed call is stored):
//   Unavailable: the server cannot be reached or the connection broke (a
//     commit whose outcome is unknown too: the frame may or may not be
//     stored, and a retry is answered AlreadyExists if it was);
//   ResourceExhausted: the server's disk or memory is full;
//   DataLoss: corrupt rows or blobs;
//   NotFound: an unknown map; AlreadyExists: a map or sensor that exists,
//     or a frame (map, vehicle, run, sequence) already logged;
//   FailedPrecondition: a checkpoint out of range, or of a sensor not added
//     (a foreign key), as in SqliteStore.
//
// Not done yet: reconnecting after a broken connection (every call then
// fails with Unavailable until the store is opened again), and map leases
// with fencing tokens (issue 18 item 2).
//
// Threading: every method may be called from any thread at once. One
// connection serves them all, guarded by a mutex, so calls are serialised
// as in SqliteStore.
class PostgresStore final : public engine::MapStore {
 public:
  // Connects, then creates or upgrades the schema (MigratePg). Errors:
  // InvalidArgument for invalid options, Unavailable when the server cannot
  // be reached, FailedPrecondition for a schema newer than this build.
  static absl::StatusOr<std::unique_ptr<PostgresStore>> Open(
      const PostgresStoreOptions& options);

  ~PostgresStore() override = default;

  absl::Status CreateMap(const MapId& id,
                         const engine::MapOptions& options) override;
  absl::Status CreateMapWithSensors(
      const MapId& id, const engine::MapOptions& options,
      const std::vector<engine::SensorConfig>& sensors) override;
  absl::Status AddSensor(const MapId& id,
                         const engine::SensorConfig& config) override;
  absl::Status DeleteMap(const MapId& id) override;
  absl::StatusOr<int64_t> CommitFrame(
      const MapId& id, const engine::FrameInput& frame,
      const std::vector<engine::Perception>& perceptions,
      const engine::IngestResult& result) override;
  absl::Status WriteCheckpoint(const engine::MapSnapshot& snapshot,
                               int64_t through_log_id) override;
  absl::Status WriteCheckpointDelta(const engine::MapDelta& delta,
                                    int64_t through_log_id) override;
  // Ascending id (bytewise).
  absl::StatusOr<std::vector<MapId>> ListMaps() override;
  // One REPEATABLE READ transaction (a consistent view).
  absl::StatusOr<engine::StoredMap> LoadMap(const MapId& id) override;

  const PostgresStoreOptions& options() const { return options_; }

 private:
  PostgresStore(PostgresStoreOptions options, std::unique_ptr<PgDatabase> db)
      : options_(std::move(options)), db_(std::move(db)) {}

  absl::Status CheckMapExists(const MapId& id)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  absl::StatusOr<int64_t> CheckCheckpointRange(const MapId& id,
                                               int64_t through_log_id)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  absl::Status InsertSensorLocked(const MapId& id,
                                  const engine::SensorConfig& config,
                                  int64_t ordinal)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  absl::StatusOr<engine::StoredMap> LoadMapLocked(const MapId& id)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);

  const PostgresStoreOptions options_;
  absl::Mutex mu_;
  std::unique_ptr<PgDatabase> db_ ABSL_GUARDED_BY(mu_);
};

}  // namespace topomap::storage

#endif  // TOPOMAP_STORAGE_POSTGRES_STORE_H_
