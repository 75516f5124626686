#ifndef TOPOMAP_STORAGE_POSTGRES_STORE_H_
#define TOPOMAP_STORAGE_POSTGRES_STORE_H_

#include <memory>
#include <string>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/container/flat_hash_map.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"
#include "core/engine/map_leases.h"
#include "core/engine/map_store.h"
#include "storage/pg_db.h"

namespace topomap::storage {

struct PostgresStoreOptions {
  // libpq connection string or URI, e.g.
  // "postgresql://topomap@127.0.0.1:5432/topomap". Required. Tables are
  // created in the connection's current schema when missing.
  std::string uri;
  // Non-empty: this store is one of several replicas sharing the database
  // (issue 18 item 2), known by this name in map_leases; it writes a map
  // only while it holds the map's lease (AcquireLease), and every write is
  // fenced by the lease's token. It must be unique per process (e.g. host,
  // pid and start time). Empty: no leases, every write goes (one server).
  std::string lease_owner;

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
// Leases and fencing (options.lease_owner set): each map is owned by at
// most one store at a time through its map_leases row (owner, token,
// expires_at). AcquireLease takes a free, expired or own lease and gives
// it a new token, one above the last; RenewLease extends it while the
// token is still the row's. Every write of a map (CreateMap* included)
// first reads the map's lease row FOR SHARE in its own transaction and is
// FailedPrecondition, with nothing written, unless the row holds the
// token this store acquired: a store that lost the map (its lease expired
// and another owner took it) can no longer write it, even if it has not
// noticed yet. The row lock orders a takeover after a write in flight, so
// no write of the old owner commits after the new owner's token exists.
// An expired lease nobody took over still fences with its token: the
// owner's writes go on until someone else acquires it.
//
// Not done yet: reconnecting after a broken connection (every call then
// fails with Unavailable until the store is opened again). The replicas'
// renewal loop and takeover are server/map_ownership.h's.
//
// Threading: every method may be called from any thread at once. One
// connection serves them all, guarded by a mutex, so calls are serialised
// as in SqliteStore.
class PostgresStore final : public engine::MapStore, public engine::MapLeases {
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

  // The lease of `map` for options.lease_owner, valid for `ttl` from the
  // server's clock: taken when it is free, expired or already this
  // owner's, with a new token (the previous one + 1, or 1) that fences this
  // store's writes of the map from then on. Returns the token.
  // FailedPrecondition when another owner holds it unexpired (the message
  // names it: "... is held by <owner> for <n> ms more"), or when the store
  // has no lease_owner; InvalidArgument for ttl <= 0.
  absl::StatusOr<int64_t> AcquireLease(const MapId& map,
                                       absl::Duration ttl) override;
  // Extends this store's lease of `map` to `ttl` from now. FailedPrecondition
  // when the store does not hold it or it was taken over (the store then
  // forgets it: its writes of the map are refused until it acquires it
  // again).
  absl::Status RenewLease(const MapId& map, absl::Duration ttl) override;
  // Lets the lease expire now (the token stays, so the next owner's is
  // higher) and forgets it. OK if the store did not hold it.
  absl::Status ReleaseLease(const MapId& map) override;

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
  // Inside a write's transaction: OK without a lease_owner; otherwise the
  // map's lease row must hold this store's token (FailedPrecondition).
  absl::Status CheckFence(const MapId& id) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);

  const PostgresStoreOptions options_;
  absl::Mutex mu_;
  std::unique_ptr<PgDatabase> db_ ABSL_GUARDED_BY(mu_);
  // The tokens of the leases this store acquired, by map id.
  absl::flat_hash_map<std::string, int64_t> leases_ ABSL_GUARDED_BY(mu_);
};

}  // namespace topomap::storage

#endif  // TOPOMAP_STORAGE_POSTGRES_STORE_H_
