#include "storage/postgres_store.h"

#include <chrono>

#include "absl/strings/str_cat.h"
#include "core/common/status_macros.h"
#include "storage/checkpoint_io.h"
#include "storage/frame_log.h"
#include "storage/options_codec.h"
#include "storage/pg_schema.h"

namespace topomap::storage {
namespace {

int64_t NowMicros() {
  return std::chrono::duration_cast<std::chrono::microseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

// The tables of one map, children first (delete order), as SqliteStore's.
constexpr const char* kDeleteMap[] = {
    "DELETE FROM vehicles WHERE map = ?",
    "DELETE FROM place_views WHERE map = ?",
    "DELETE FROM place_nodes WHERE map = ?",
    "DELETE FROM place_edges WHERE map = ?",
    "DELETE FROM places WHERE map = ?",
    "DELETE FROM gcs_edges WHERE map = ?",
    "DELETE FROM gcs_nodes WHERE map = ?",
    "DELETE FROM gcs_positions WHERE map = ?",
    "DELETE FROM gcs_state WHERE map = ?",
    "DELETE FROM checkpoints WHERE map = ?",
    "DELETE FROM frames WHERE map = ?",
    "DELETE FROM sensors WHERE map = ?",
    "DELETE FROM maps WHERE id = ?",
};

}  // namespace

absl::Status PostgresStoreOptions::Validate() const {
  if (uri.empty()) {
    return absl::InvalidArgumentError("PostgreSQL connection uri is empty");
  }
  return absl::OkStatus();
}

absl::StatusOr<std::unique_ptr<PostgresStore>> PostgresStore::Open(
    const PostgresStoreOptions& options) {
  TOPOMAP_RETURN_IF_ERROR(options.Validate());
  TOPOMAP_ASSIGN_OR_RETURN(std::unique_ptr<PgDatabase> db,
                           PgDatabase::Open(options.uri));
  TOPOMAP_RETURN_IF_ERROR(MigratePg(*db));
  return std::unique_ptr<PostgresStore>(
      new PostgresStore(options, std::move(db)));
}

absl::Status PostgresStore::CheckMapExists(const MapId& id) {
  TOPOMAP_ASSIGN_OR_RETURN(auto s,
                           db_->Cached("SELECT 1 FROM maps WHERE id = ?"));
  s->Bind(1, id.value());
  TOPOMAP_ASSIGN_OR_RETURN(const bool found, s->Step());
  if (!found) return absl::NotFoundError(absl::StrCat("no map ", id.value()));
  return absl::OkStatus();
}

absl::Status PostgresStore::CreateMap(const MapId& id,
                                      const engine::MapOptions& options) {
  return CreateMapWithSensors(id, options, {});
}

absl::Status PostgresStore::CreateMapWithSensors(
    const MapId& id, const engine::MapOptions& options,
    const std::vector<engine::SensorConfig>& sensors) {
  absl::MutexLock lock(&mu_);
  TOPOMAP_ASSIGN_OR_RETURN(PgTransaction txn, PgTransaction::Begin(*db_));
  TOPOMAP_RETURN_IF_ERROR(CheckFence(id));
  TOPOMAP_ASSIGN_OR_RETURN(
      auto s, db_->Cached("INSERT INTO maps(id, options) VALUES(?, ?)"));
  s->Bind(1, id.value()).Bind(2, EncodeMapOptions(options));
  absl::Status status = s->Run();
  if (absl::IsAlreadyExists(status)) {
    return absl::AlreadyExistsError(
        absl::StrCat("map ", id.value(), " already exists"));
  }
  TOPOMAP_RETURN_IF_ERROR(status);
  for (size_t i = 0; i < sensors.size(); ++i) {
    TOPOMAP_RETURN_IF_ERROR(InsertSensorLocked(id, sensors[i], i));
  }
  return txn.Commit();
}

absl::Status PostgresStore::InsertSensorLocked(
    const MapId& id, const engine::SensorConfig& config, int64_t ordinal) {
  TOPOMAP_ASSIGN_OR_RETURN(
      auto s,
      db_->Cached("INSERT INTO sensors(map, id, kind, dimension, trust, "
                  "config, ordinal) VALUES(?1, ?2, ?3, ?4, ?5, ?6, ?7)"));
  s->Bind(1, id.value()).Bind(2, config.id.value());
  s->Bind(3, static_cast<int64_t>(config.kind));
  s->Bind(4, static_cast<int64_t>(config.descriptor_dimension));
  s->Bind(5, config.trust).Bind(6, EncodeSensorConfig(config));
  s->Bind(7, ordinal);
  absl::Status status = s->Run();
  if (absl::IsAlreadyExists(status)) {
    return absl::AlreadyExistsError(absl::StrCat(
        "sensor ", config.id.value(), " already exists in map ", id.value()));
  }
  return status;
}

absl::Status PostgresStore::AddSensor(const MapId& id,
                                      const engine::SensorConfig& config) {
  absl::MutexLock lock(&mu_);
  TOPOMAP_ASSIGN_OR_RETURN(PgTransaction txn, PgTransaction::Begin(*db_));
  TOPOMAP_RETURN_IF_ERROR(CheckFence(id));
  TOPOMAP_RETURN_IF_ERROR(CheckMapExists(id));
  int64_t ordinal = 0;
  {
    TOPOMAP_ASSIGN_OR_RETURN(
        auto count, db_->Cached("SELECT count(*) FROM sensors WHERE map = ?"));
    count->Bind(1, id.value());
    TOPOMAP_ASSIGN_OR_RETURN(const bool row, count->Step());
    if (!row) return absl::InternalError("count(*) returned no row");
    ordinal = count->ColumnInt(0);
  }
  TOPOMAP_RETURN_IF_ERROR(InsertSensorLocked(id, config, ordinal));
  return txn.Commit();
}

absl::Status PostgresStore::DeleteMap(const MapId& id) {
  absl::MutexLock lock(&mu_);
  TOPOMAP_ASSIGN_OR_RETURN(PgTransaction txn, PgTransaction::Begin(*db_));
  TOPOMAP_RETURN_IF_ERROR(CheckFence(id));
  TOPOMAP_RETURN_IF_ERROR(CheckMapExists(id));
  for (const char* sql : kDeleteMap) {
    TOPOMAP_ASSIGN_OR_RETURN(auto s, db_->Cached(sql));
    s->Bind(1, id.value());
    TOPOMAP_RETURN_IF_ERROR(s->Run());
  }
  return txn.Commit();
}

absl::StatusOr<int64_t> PostgresStore::CommitFrame(
    const MapId& id, const engine::FrameInput& frame,
    const std::vector<engine::Perception>& perceptions,
    const engine::IngestResult& result) {
  if (frame.map != id) {
    return absl::InvalidArgumentError(absl::StrCat(
        "frame is for map ", frame.map.value(), ", committed to ", id.value()));
  }
  absl::MutexLock lock(&mu_);
  TOPOMAP_ASSIGN_OR_RETURN(PgTransaction txn, PgTransaction::Begin(*db_));
  TOPOMAP_RETURN_IF_ERROR(CheckFence(id));
  TOPOMAP_RETURN_IF_ERROR(CheckMapExists(id));
  TOPOMAP_ASSIGN_OR_RETURN(const int64_t log_id,
                           InsertFrame(*db_, id, frame, perceptions, result));
  TOPOMAP_RETURN_IF_ERROR(txn.Commit());
  return log_id;
}

absl::StatusOr<int64_t> PostgresStore::CheckCheckpointRange(
    const MapId& id, int64_t through_log_id) {
  TOPOMAP_RETURN_IF_ERROR(CheckFence(id));
  TOPOMAP_RETURN_IF_ERROR(CheckMapExists(id));
  TOPOMAP_ASSIGN_OR_RETURN(const std::optional<CheckpointRow> previous,
                           ReadCheckpointRow(*db_, id));
  const int64_t after = previous.has_value() ? previous->through_log_id : 0;
  if (through_log_id < after) {
    return absl::FailedPreconditionError(absl::StrCat(
        "checkpoint of map ", id.value(), " through log id ", through_log_id,
        " is older than the stored one (", after, ")"));
  }
  TOPOMAP_ASSIGN_OR_RETURN(
      auto s,
      db_->Cached("SELECT coalesce(max(log_id), 0) FROM frames WHERE map = ?"));
  s->Bind(1, id.value());
  TOPOMAP_ASSIGN_OR_RETURN(const bool row, s->Step());
  const int64_t last = row ? s->ColumnInt(0) : 0;
  if (through_log_id > last) {
    return absl::FailedPreconditionError(absl::StrCat(
        "checkpoint of map ", id.value(), " through log id ", through_log_id,
        " is past its last logged frame (", last, ")"));
  }
  return after;
}

absl::Status PostgresStore::WriteCheckpoint(const engine::MapSnapshot& snapshot,
                                            int64_t through_log_id) {
  absl::MutexLock lock(&mu_);
  TOPOMAP_ASSIGN_OR_RETURN(PgTransaction txn, PgTransaction::Begin(*db_));
  TOPOMAP_ASSIGN_OR_RETURN(const int64_t after,
                           CheckCheckpointRange(snapshot.id, through_log_id));
  TOPOMAP_RETURN_IF_ERROR(
      WriteSnapshotRows(*db_, snapshot, through_log_id, NowMicros()));
  TOPOMAP_RETURN_IF_ERROR(
      DropPayloads(*db_, snapshot.id, after, through_log_id));
  return txn.Commit();
}

absl::Status PostgresStore::WriteCheckpointDelta(const engine::MapDelta& delta,
                                                 int64_t through_log_id) {
  absl::MutexLock lock(&mu_);
  TOPOMAP_ASSIGN_OR_RETURN(PgTransaction txn, PgTransaction::Begin(*db_));
  TOPOMAP_ASSIGN_OR_RETURN(const int64_t after,
                           CheckCheckpointRange(delta.id, through_log_id));
  TOPOMAP_RETURN_IF_ERROR(
      WriteDeltaRows(*db_, delta, through_log_id, NowMicros()));
  TOPOMAP_RETURN_IF_ERROR(DropPayloads(*db_, delta.id, after, through_log_id));
  return txn.Commit();
}

absl::StatusOr<std::vector<MapId>> PostgresStore::ListMaps() {
  absl::MutexLock lock(&mu_);
  TOPOMAP_ASSIGN_OR_RETURN(auto s,
                           db_->Cached("SELECT id FROM maps ORDER BY id"));
  std::vector<MapId> out;
  while (true) {
    TOPOMAP_ASSIGN_OR_RETURN(const bool row, s->Step());
    if (!row) break;
    out.emplace_back(s->ColumnText(0));
  }
  return out;
}

absl::StatusOr<engine::StoredMap> PostgresStore::LoadMap(const MapId& id) {
  absl::MutexLock lock(&mu_);
  TOPOMAP_ASSIGN_OR_RETURN(PgTransaction txn,
                           PgTransaction::BeginReadSnapshot(*db_));
  TOPOMAP_ASSIGN_OR_RETURN(engine::StoredMap map, LoadMapLocked(id));
  TOPOMAP_RETURN_IF_ERROR(txn.Commit());
  return map;
}

absl::StatusOr<engine::StoredMap> PostgresStore::LoadMapLocked(
    const MapId& id) {
  return ReadStoredMap(*db_, id);
}

absl::Status PostgresStore::CheckFence(const MapId& id) {
  if (options_.lease_owner.empty()) return absl::OkStatus();
  auto held = leases_.find(id.value());
  if (held == leases_.end()) {
    return absl::FailedPreconditionError(absl::StrCat(
        "store ", options_.lease_owner, " holds no lease of map ", id.value()));
  }
  TOPOMAP_ASSIGN_OR_RETURN(
      auto s, db_->Cached("SELECT token, owner FROM map_leases WHERE map = ? "
                          "FOR SHARE"));
  s->Bind(1, id.value());
  TOPOMAP_ASSIGN_OR_RETURN(const bool row, s->Step());
  if (!row || s->ColumnInt(0) != held->second) {
    return absl::FailedPreconditionError(absl::StrCat(
        "the lease of map ", id.value(), " was taken over (token ",
        row ? s->ColumnInt(0) : 0, " of ", row ? s->ColumnText(1) : "nobody",
        ", this store ", options_.lease_owner, " held ", held->second,
        "): write refused"));
  }
  return absl::OkStatus();
}

absl::StatusOr<int64_t> PostgresStore::AcquireLease(const MapId& map,
                                                    absl::Duration ttl) {
  if (options_.lease_owner.empty()) {
    return absl::FailedPreconditionError(
        "the store has no lease_owner: leases are not used");
  }
  if (ttl <= absl::ZeroDuration()) {
    return absl::InvalidArgumentError("lease ttl must be positive");
  }
  absl::MutexLock lock(&mu_);
  TOPOMAP_ASSIGN_OR_RETURN(PgTransaction txn, PgTransaction::Begin(*db_));
  // One statement under the row's lock: taken when free (token 1), or
  // when expired or ours (token + 1); no row back when another owner
  // holds it unexpired.
  TOPOMAP_ASSIGN_OR_RETURN(
      auto s,
      db_->Cached(
          "INSERT INTO map_leases(map, owner, token, expires_at) "
          "VALUES(?1, ?2, 1, now() + ?3::bigint * interval '1 microsecond') "
          "ON CONFLICT (map) DO UPDATE SET owner = excluded.owner, "
          "token = map_leases.token + 1, expires_at = excluded.expires_at "
          "WHERE map_leases.owner = excluded.owner OR "
          "map_leases.expires_at <= now() RETURNING token"));
  s->Bind(1, map.value()).Bind(2, options_.lease_owner);
  s->Bind(3, absl::ToInt64Microseconds(ttl));
  TOPOMAP_ASSIGN_OR_RETURN(const bool row, s->Step());
  if (!row) {
    // Named for the caller's message (a replica tells its client who
    // serves the map); read in the same transaction.
    TOPOMAP_ASSIGN_OR_RETURN(
        auto who,
        db_->Cached("SELECT owner, (extract(epoch FROM expires_at - now()) * "
                    "1000)::bigint FROM map_leases WHERE map = ?"));
    who->Bind(1, map.value());
    TOPOMAP_ASSIGN_OR_RETURN(const bool held, who->Step());
    return absl::FailedPreconditionError(
        held ? absl::StrCat("the lease of map ", map.value(), " is held by ",
                            who->ColumnText(0), " for ", who->ColumnInt(1),
                            " ms more")
             : absl::StrCat("the lease of map ", map.value(),
                            " is held by another owner"));
  }
  const int64_t token = s->ColumnInt(0);
  TOPOMAP_RETURN_IF_ERROR(txn.Commit());
  leases_[map.value()] = token;
  return token;
}

absl::Status PostgresStore::RenewLease(const MapId& map, absl::Duration ttl) {
  if (ttl <= absl::ZeroDuration()) {
    return absl::InvalidArgumentError("lease ttl must be positive");
  }
  absl::MutexLock lock(&mu_);
  auto held = leases_.find(map.value());
  if (held == leases_.end()) {
    return absl::FailedPreconditionError(
        absl::StrCat("no lease of map ", map.value(), " to renew"));
  }
  TOPOMAP_ASSIGN_OR_RETURN(
      auto s,
      db_->Cached("UPDATE map_leases SET expires_at = now() + ?3::bigint * "
                  "interval '1 microsecond' WHERE map = ?1 AND owner = ?2 "
                  "AND token = ?4 RETURNING token"));
  s->Bind(1, map.value()).Bind(2, options_.lease_owner);
  s->Bind(3, absl::ToInt64Microseconds(ttl)).Bind(4, held->second);
  TOPOMAP_ASSIGN_OR_RETURN(const bool row, s->Step());
  if (!row) {
    leases_.erase(held);
    return absl::FailedPreconditionError(
        absl::StrCat("the lease of map ", map.value(), " was taken over"));
  }
  return absl::OkStatus();
}

absl::Status PostgresStore::ReleaseLease(const MapId& map) {
  absl::MutexLock lock(&mu_);
  auto held = leases_.find(map.value());
  if (held == leases_.end()) return absl::OkStatus();
  const int64_t token = held->second;
  leases_.erase(held);
  TOPOMAP_ASSIGN_OR_RETURN(
      auto s, db_->Cached("UPDATE map_leases SET expires_at = now() WHERE "
                          "map = ? AND owner = ? AND token = ?"));
  s->Bind(1, map.value()).Bind(2, options_.lease_owner).Bind(3, token);
  return s->Run();
}

}  // namespace topomap::storage
