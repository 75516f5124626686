#include "storage/sqlite_store.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "core/common/status_macros.h"
#include "storage/checkpoint_io.h"
#include "storage/frame_log.h"
#include "storage/options_codec.h"
#include "storage/schema.h"

namespace topomap::storage {
namespace {

int64_t NowMicros() {
  return std::chrono::duration_cast<std::chrono::microseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

bool FileExists(const std::string& path) {
  struct stat st;
  return ::stat(path.c_str(), &st) == 0;
}

absl::Status FsyncFile(const std::string& path) {
  const int fd = ::open(path.c_str(), O_RDONLY);
  if (fd < 0) return absl::InternalError(absl::StrCat("open ", path));
  const int rc = ::fsync(fd);
  ::close(fd);
  if (rc != 0) return absl::InternalError(absl::StrCat("fsync ", path));
  return absl::OkStatus();
}

// The tables of one map, parents first (copy order); children first is the
// reverse (delete order).
constexpr const char* kMapTables[] = {
    "maps",        "sensors",     "frames",        "checkpoints", "gcs_state",
    "gcs_nodes",   "gcs_edges",   "gcs_positions", "places",      "place_edges",
    "place_nodes", "place_views", "vehicles",
};

}  // namespace

absl::Status StoreOptions::Validate() const {
  if (path.empty()) return absl::InvalidArgumentError("store path is empty");
  if (busy_timeout_ms < 0) {
    return absl::InvalidArgumentError("store busy_timeout_ms must be >= 0");
  }
  return absl::OkStatus();
}

absl::StatusOr<std::unique_ptr<SqliteStore>> SqliteStore::Open(
    const StoreOptions& options) {
  TOPOMAP_RETURN_IF_ERROR(options.Validate());
  TOPOMAP_ASSIGN_OR_RETURN(
      Database db, Database::Open(options.path, {.read_only = options.read_only,
                                                 .create = true,
                                                 .busy_timeout_ms =
                                                     options.busy_timeout_ms}));
  std::string open_path = options.path;
  // SQLite fell back to read-only (the OS refused writing the file), or
  // the folder cannot be written (a user other than root on a read-only
  // folder). A WAL database then needs its -shm file, which cannot be
  // created here: without a -wal there is nothing beyond the main file, and
  // "immutable" reads it without one. With a -wal left by a crash, SQLite
  // reads both if it can.
  const std::string folder =
      std::filesystem::absolute(options.path).parent_path().string();
  if (!options.read_only &&
      (db.IsReadOnly() || ::access(folder.c_str(), W_OK) != 0) &&
      !absl::StartsWith(options.path, "file:") && FileExists(options.path) &&
      !FileExists(options.path + "-wal")) {
    open_path =
        absl::StrCat("file:", std::filesystem::absolute(options.path).string(),
                     "?immutable=1");
    TOPOMAP_ASSIGN_OR_RETURN(
        db, Database::Open(open_path,
                           {.read_only = true,
                            .create = false,
                            .busy_timeout_ms = options.busy_timeout_ms}));
  }
  // Read-only checks first: nothing below may alter a file we refuse (even
  // journal_mode=WAL rewrites the header).
  TOPOMAP_ASSIGN_OR_RETURN(const int64_t version, ReadSchemaVersion(db));
  absl::StatusOr<std::vector<std::string>> check =
      db.QueryTexts("PRAGMA quick_check");
  if (!check.ok()) {
    return absl::DataLossError(
        absl::StrCat("quick_check of ", options.path,
                     " failed: ", check.status().message()));
  }
  if (check->size() != 1 || (*check)[0] != "ok") {
    return absl::DataLossError(absl::StrCat("quick_check of ", options.path,
                                            ": ", absl::StrJoin(*check, "; ")));
  }
  if (version > kSchemaVersion) return Migrate(db);  // the refusal message
  const bool read_only = options.read_only || db.IsReadOnly();
  TOPOMAP_RETURN_IF_ERROR(db.Exec("PRAGMA foreign_keys = ON"));
  if (!read_only) {
    TOPOMAP_ASSIGN_OR_RETURN(const std::vector<std::string> mode,
                             db.QueryTexts("PRAGMA journal_mode = WAL"));
    if (mode.empty() || mode[0] != "wal") {
      return absl::FailedPreconditionError(
          absl::StrCat("cannot put ", options.path, " in WAL mode (got ",
                       mode.empty() ? "nothing" : mode[0], ")"));
    }
    TOPOMAP_RETURN_IF_ERROR(db.Exec(options.synchronous == Synchronous::kFull
                                        ? "PRAGMA synchronous = FULL"
                                        : "PRAGMA synchronous = NORMAL"));
  }
  TOPOMAP_RETURN_IF_ERROR(Migrate(db));
  // The file SQLite resolved (a URI's too), now that WAL mode made the
  // -wal and -shm files exist.
  std::optional<FileGuard> guard;
  const char* file = sqlite3_db_filename(db.raw(), "main");
  if (file != nullptr && *file != '\0') {
    TOPOMAP_ASSIGN_OR_RETURN(guard, FileGuard::Create(file));
  }
  return std::unique_ptr<SqliteStore>(
      new SqliteStore(options, std::move(open_path), std::move(db), read_only,
                      std::move(guard)));
}

absl::Status SqliteStore::CheckFiles() const {
  if (!guard_.has_value()) return absl::OkStatus();
  TOPOMAP_RETURN_IF_ERROR(guard_->Check());
  return read_only_ ? absl::OkStatus() : guard_->CheckWritable();
}

absl::Status SqliteStore::CheckedCommit(Transaction& txn) {
  TOPOMAP_RETURN_IF_ERROR(CheckFiles());
  return txn.Commit();
}

absl::Status SqliteStore::CheckWritable() const {
  if (read_only_) {
    return absl::FailedPreconditionError(absl::StrCat(
        "the database ", options_.path,
        " is open read-only (its file or folder could not be written when "
        "topomapd started); writes are refused, reads work"));
  }
  return absl::OkStatus();
}

absl::Status SqliteStore::CheckMapExists(const MapId& id) {
  TOPOMAP_ASSIGN_OR_RETURN(ScopedStatement s,
                           db_.Cached("SELECT 1 FROM maps WHERE id = ?"));
  s->Bind(1, id.value());
  TOPOMAP_ASSIGN_OR_RETURN(const bool found, s->Step());
  if (!found) return absl::NotFoundError(absl::StrCat("no map ", id.value()));
  return absl::OkStatus();
}

absl::Status SqliteStore::CreateMap(const MapId& id,
                                    const engine::MapOptions& options) {
  return CreateMapWithSensors(id, options, {});
}

absl::Status SqliteStore::CreateMapWithSensors(
    const MapId& id, const engine::MapOptions& options,
    const std::vector<engine::SensorConfig>& sensors) {
  TOPOMAP_RETURN_IF_ERROR(CheckWritable());
  absl::MutexLock lock(&mu_);
  TOPOMAP_ASSIGN_OR_RETURN(Transaction txn, Transaction::Begin(db_));
  TOPOMAP_ASSIGN_OR_RETURN(
      ScopedStatement s,
      db_.Cached("INSERT INTO maps(id, options) VALUES(?, ?)"));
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
  return CheckedCommit(txn);
}

absl::Status SqliteStore::InsertSensorLocked(const MapId& id,
                                             const engine::SensorConfig& config,
                                             int64_t ordinal) {
  TOPOMAP_ASSIGN_OR_RETURN(
      ScopedStatement s,
      db_.Cached("INSERT INTO sensors(map, id, kind, dimension, trust, config, "
                 "ordinal) VALUES(?1, ?2, ?3, ?4, ?5, ?6, ?7)"));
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

absl::Status SqliteStore::AddSensor(const MapId& id,
                                    const engine::SensorConfig& config) {
  TOPOMAP_RETURN_IF_ERROR(CheckWritable());
  absl::MutexLock lock(&mu_);
  TOPOMAP_ASSIGN_OR_RETURN(Transaction txn, Transaction::Begin(db_));
  TOPOMAP_RETURN_IF_ERROR(CheckMapExists(id));
  int64_t ordinal = 0;
  {
    TOPOMAP_ASSIGN_OR_RETURN(
        ScopedStatement count,
        db_.Cached("SELECT count(*) FROM sensors WHERE map = ?"));
    count->Bind(1, id.value());
    TOPOMAP_ASSIGN_OR_RETURN(const bool row, count->Step());
    if (!row) return absl::InternalError("count(*) returned no row");
    ordinal = count->ColumnInt(0);
  }
  TOPOMAP_RETURN_IF_ERROR(InsertSensorLocked(id, config, ordinal));
  return CheckedCommit(txn);
}

absl::Status SqliteStore::DeleteMap(const MapId& id) {
  TOPOMAP_RETURN_IF_ERROR(CheckWritable());
  absl::MutexLock lock(&mu_);
  TOPOMAP_ASSIGN_OR_RETURN(Transaction txn, Transaction::Begin(db_));
  TOPOMAP_RETURN_IF_ERROR(CheckMapExists(id));
  // Children first: explicit deletes are set operations, where ON DELETE
  // CASCADE would fan out row by row.
  for (int i = std::size(kMapTables) - 1; i >= 0; --i) {
    const std::string key =
        kMapTables[i] == absl::string_view("maps") ? "id" : "map";
    TOPOMAP_ASSIGN_OR_RETURN(
        ScopedStatement s,
        db_.Cached(absl::StrCat("DELETE FROM ", kMapTables[i], " WHERE ", key,
                                " = ?")));
    s->Bind(1, id.value());
    TOPOMAP_RETURN_IF_ERROR(s->Run());
  }
  return CheckedCommit(txn);
}

absl::StatusOr<int64_t> SqliteStore::CommitFrame(
    const MapId& id, const engine::FrameInput& frame,
    const std::vector<engine::Perception>& perceptions,
    const engine::IngestResult& result) {
  TOPOMAP_RETURN_IF_ERROR(CheckWritable());
  if (frame.map != id) {
    return absl::InvalidArgumentError(absl::StrCat(
        "frame is for map ", frame.map.value(), ", committed to ", id.value()));
  }
  absl::MutexLock lock(&mu_);
  TOPOMAP_ASSIGN_OR_RETURN(Transaction txn, Transaction::Begin(db_));
  TOPOMAP_RETURN_IF_ERROR(CheckMapExists(id));
  TOPOMAP_ASSIGN_OR_RETURN(const int64_t log_id,
                           InsertFrame(db_, id, frame, perceptions, result));
  TOPOMAP_RETURN_IF_ERROR(CheckedCommit(txn));
  return log_id;
}

absl::StatusOr<int64_t> SqliteStore::CheckCheckpointRange(
    const MapId& id, int64_t through_log_id) {
  TOPOMAP_RETURN_IF_ERROR(CheckMapExists(id));
  TOPOMAP_ASSIGN_OR_RETURN(const std::optional<CheckpointRow> previous,
                           ReadCheckpointRow(db_, id));
  const int64_t after = previous.has_value() ? previous->through_log_id : 0;
  if (through_log_id < after) {
    return absl::FailedPreconditionError(absl::StrCat(
        "checkpoint of map ", id.value(), " through log id ", through_log_id,
        " is older than the stored one (", after, ")"));
  }
  TOPOMAP_ASSIGN_OR_RETURN(
      ScopedStatement s,
      db_.Cached("SELECT coalesce(max(log_id), 0) FROM frames WHERE map = ?"));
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

absl::Status SqliteStore::WriteCheckpoint(const engine::MapSnapshot& snapshot,
                                          int64_t through_log_id) {
  TOPOMAP_RETURN_IF_ERROR(CheckWritable());
  absl::MutexLock lock(&mu_);
  TOPOMAP_ASSIGN_OR_RETURN(Transaction txn, Transaction::Begin(db_));
  TOPOMAP_ASSIGN_OR_RETURN(const int64_t after,
                           CheckCheckpointRange(snapshot.id, through_log_id));
  TOPOMAP_RETURN_IF_ERROR(
      WriteSnapshotRows(db_, snapshot, through_log_id, NowMicros()));
  TOPOMAP_RETURN_IF_ERROR(
      DropPayloads(db_, snapshot.id, after, through_log_id));
  return CheckedCommit(txn);
}

absl::Status SqliteStore::WriteCheckpointDelta(const engine::MapDelta& delta,
                                               int64_t through_log_id) {
  TOPOMAP_RETURN_IF_ERROR(CheckWritable());
  absl::MutexLock lock(&mu_);
  TOPOMAP_ASSIGN_OR_RETURN(Transaction txn, Transaction::Begin(db_));
  TOPOMAP_ASSIGN_OR_RETURN(const int64_t after,
                           CheckCheckpointRange(delta.id, through_log_id));
  TOPOMAP_RETURN_IF_ERROR(
      WriteDeltaRows(db_, delta, through_log_id, NowMicros()));
  TOPOMAP_RETURN_IF_ERROR(DropPayloads(db_, delta.id, after, through_log_id));
  return CheckedCommit(txn);
}

absl::StatusOr<std::vector<MapId>> SqliteStore::ListMaps() {
  absl::MutexLock lock(&mu_);
  TOPOMAP_ASSIGN_OR_RETURN(ScopedStatement s,
                           db_.Cached("SELECT id FROM maps ORDER BY id"));
  std::vector<MapId> out;
  while (true) {
    TOPOMAP_ASSIGN_OR_RETURN(const bool row, s->Step());
    if (!row) break;
    out.emplace_back(s->ColumnText(0));
  }
  return out;
}

absl::StatusOr<engine::StoredMap> SqliteStore::LoadMap(const MapId& id) {
  absl::MutexLock lock(&mu_);
  TOPOMAP_ASSIGN_OR_RETURN(Transaction txn, Transaction::BeginDeferred(db_));
  TOPOMAP_ASSIGN_OR_RETURN(engine::StoredMap map, LoadMapLocked(id));
  TOPOMAP_RETURN_IF_ERROR(txn.Commit());
  return map;
}

absl::StatusOr<engine::StoredMap> SqliteStore::LoadMapLocked(const MapId& id) {
  return ReadStoredMap(db_, id);
}

absl::Status SqliteStore::Backup(const std::string& destination_path) {
  // A backup of whatever file now has the name would not be this store's.
  TOPOMAP_RETURN_IF_ERROR(CheckFiles());
  if (FileExists(destination_path)) {
    return absl::AlreadyExistsError(
        absl::StrCat("backup destination ", destination_path, " exists"));
  }
  TOPOMAP_ASSIGN_OR_RETURN(
      Database src, Database::Open(open_path_, {.read_only = read_only_,
                                                .create = false,
                                                .busy_timeout_ms =
                                                    options_.busy_timeout_ms}));
  TOPOMAP_ASSIGN_OR_RETURN(Statement s, src.Prepare("VACUUM INTO ?"));
  s.Bind(1, destination_path);
  TOPOMAP_RETURN_IF_ERROR(s.Run());
  return FsyncFile(destination_path);
}

absl::Status SqliteStore::BackupMap(const MapId& id,
                                    const std::string& destination_path) {
  TOPOMAP_RETURN_IF_ERROR(CheckFiles());
  if (FileExists(destination_path)) {
    return absl::AlreadyExistsError(
        absl::StrCat("backup destination ", destination_path, " exists"));
  }
  absl::Status status = [&]() -> absl::Status {
    TOPOMAP_ASSIGN_OR_RETURN(
        Database dst,
        Database::Open(destination_path,
                       {.read_only = false,
                        .create = true,
                        .busy_timeout_ms = options_.busy_timeout_ms}));
    TOPOMAP_RETURN_IF_ERROR(dst.Exec("PRAGMA foreign_keys = ON"));
    TOPOMAP_RETURN_IF_ERROR(Migrate(dst));
    {
      TOPOMAP_ASSIGN_OR_RETURN(Statement attach,
                               dst.Prepare("ATTACH DATABASE ? AS src"));
      attach.Bind(1, open_path_);
      TOPOMAP_RETURN_IF_ERROR(attach.Run());
    }
    {
      // Deferred: the first read of src takes one WAL snapshot for every
      // table, and src is never write-locked, so the store keeps writing.
      TOPOMAP_ASSIGN_OR_RETURN(Transaction txn,
                               Transaction::BeginDeferred(dst));
      for (const char* table : kMapTables) {
        const std::string key =
            table == absl::string_view("maps") ? "id" : "map";
        TOPOMAP_ASSIGN_OR_RETURN(
            Statement copy,
            dst.Prepare(absl::StrCat("INSERT INTO main.", table,
                                     " SELECT * FROM src.", table, " WHERE ",
                                     key, " = ?")));
        copy.Bind(1, id.value());
        TOPOMAP_RETURN_IF_ERROR(copy.Run());
        if (table == absl::string_view("maps") &&
            sqlite3_changes(dst.raw()) == 0) {
          return absl::NotFoundError(absl::StrCat("no map ", id.value()));
        }
      }
      TOPOMAP_RETURN_IF_ERROR(txn.Commit());
    }
    return dst.Exec("DETACH DATABASE src");
  }();
  if (!status.ok()) {
    // Leave nothing half-made behind.
    for (const char* suffix : {"", "-wal", "-shm", "-journal"}) {
      std::remove(absl::StrCat(destination_path, suffix).c_str());
    }
  }
  return status;
}

}  // namespace topomap::storage
