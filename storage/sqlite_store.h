#ifndef TOPOMAP_STORAGE_SQLITE_STORE_H_
#define TOPOMAP_STORAGE_SQLITE_STORE_H_

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "core/engine/map_store.h"
#include "storage/file_guard.h"
#include "storage/sqlite_db.h"

namespace topomap::storage {

// How hard each commit pushes to the disk (PRAGMA synchronous, in WAL mode).
enum class Synchronous {
  // fsync of the WAL at every commit: a transaction that returned OK
  // survives a power loss. This is what "acknowledged = durable" needs.
  kFull,
  // No fsync at commit, only at WAL checkpoints: a process crash (SIGKILL)
  // still loses nothing (the WAL is in the OS page cache), but a power loss
  // or kernel panic may lose the last transactions. The database is never
  // corrupted either way. Saves one fsync per commit: 0.54-0.76 vs
  // 0.81-0.83 ms per frame over two runs on this VM's write-cached disk,
  // far more on a real disk or flash card.
  kNormal,
};

struct StoreOptions {
  // File name or "file:" URI of the database. Created (with its schema)
  // when missing, unless read_only. Required.
  std::string path;
  // Open with SQLITE_OPEN_READONLY: reads work, every write is
  // FailedPrecondition. A "mode=ro" URI behaves the same.
  bool read_only = false;
  Synchronous synchronous = Synchronous::kFull;
  // How long a statement waits for another connection's lock before
  // failing with Unavailable, milliseconds, >= 0.
  int busy_timeout_ms = 5000;

  // InvalidArgument for an empty path or a negative timeout.
  absl::Status Validate() const;
};

// engine::MapStore over one SQLite database (schema in schema.h): every map
// durable, frames logged with their perceptions, node state checkpointed.
//
// Durability design (bench/storage_bench.cc, 2 cores, this VM's disk): a
// frame's commit is ONE transaction inserting one `frames` row (the result
// plus the perceptions' descriptors as uint8: 68 KB for 500 SIFT
// descriptors), measured at 0.8-0.9 ms (FULL); rewriting the GCS nodes the
// frame moved in the same transaction instead costs 15 ms for 500 nodes and
// 58 ms for 2000. Node state is therefore written only by WriteCheckpoint
// (1.7-2.8 s for 100k nodes + 20k places, loaded in 0.26-0.38 s), and
// LoadMap returns the frames after the checkpoint for the engine to replay
// (GCS updates are deterministic). No group commit: MapStore acknowledges
// each frame when its call returns, and batching 16 frames per transaction
// saved only ~25% (0.68 -> 0.50 ms per frame).
//
// Errors (all methods; nothing of a failed call is stored):
//   Unavailable: the database is locked by another connection beyond
//     busy_timeout_ms; or (writes and backups) the database file, its WAL
//     or its shared-memory file is no longer the file at its path
//     (CheckFiles);
//   FailedPrecondition: a write to a read-only store;
//   ResourceExhausted: the disk is full (the transaction is rolled back and
//     the database stays intact);
//   DataLoss: corrupt rows or blobs;
//   NotFound: an unknown map; AlreadyExists: a map or sensor that exists,
//     or a frame (map, vehicle, sequence) already logged.
//
// Threading: every method may be called from any thread at once. One
// connection serves them all, guarded by a mutex, so calls are serialised
// (SQLite allows a single writer anyway). Backup() and BackupMap() use
// connections of their own and do not take the mutex: writes continue while
// they copy (WAL keeps their read snapshot consistent).
class SqliteStore final : public engine::MapStore {
 public:
  // Opens (creating if needed) and checks the database, then migrates it.
  // A database the operating system will not let us write (a read-only
  // mount or folder, a read-only file) is opened read-only, as if
  // options.read_only were set: reads work and writes are
  // FailedPrecondition. If it has no -wal file (it was closed cleanly) it
  // is opened immutable, since SQLite cannot create the -shm file a WAL
  // database needs there. Errors:
  //   DataLoss: not a database, or PRAGMA quick_check fails (its output is
  //     in the message);
  //   FailedPrecondition: the schema is newer than this build (the file is
  //     not modified), or an old schema on a read-only database;
  //   InvalidArgument: invalid options; Unavailable: locked.
  static absl::StatusOr<std::unique_ptr<SqliteStore>> Open(
      const StoreOptions& options);

  ~SqliteStore() override = default;

  absl::Status CreateMap(const MapId& id,
                         const engine::MapOptions& options) override;
  // One transaction for the map and every sensor (ordinals 0, 1, ...).
  absl::Status CreateMapWithSensors(
      const MapId& id, const engine::MapOptions& options,
      const std::vector<engine::SensorConfig>& sensors) override;
  // The sensor's ordinal (load order) is its position among the map's
  // sensors at the time it is added.
  absl::Status AddSensor(const MapId& id,
                         const engine::SensorConfig& config) override;
  // Deletes the map and everything of it. NotFound if unknown.
  absl::Status DeleteMap(const MapId& id) override;

  // One transaction. InvalidArgument if frame.map != id or the perceptions
  // do not match the observations; AlreadyExists for a logged (map,
  // vehicle, sequence), with nothing changed.
  absl::StatusOr<int64_t> CommitFrame(
      const MapId& id, const engine::FrameInput& frame,
      const std::vector<engine::Perception>& perceptions,
      const engine::IngestResult& result) override;

  // One transaction: replaces the map's node/edge/place/vehicle rows and
  // drops the payloads of frames with log_id <= through_log_id.
  // FailedPrecondition if through_log_id is below the current checkpoint's
  // (those payloads are gone) or names a frame not logged yet.
  absl::Status WriteCheckpoint(const engine::MapSnapshot& snapshot,
                               int64_t through_log_id) override;
  // The same, writing only the rows of `delta` over the stored checkpoint
  // it is relative to (storage/checkpoint_io.h, WriteDeltaRows); the same
  // errors.
  absl::Status WriteCheckpointDelta(const engine::MapDelta& delta,
                                    int64_t through_log_id) override;

  // Ascending id.
  absl::StatusOr<std::vector<MapId>> ListMaps() override;
  // One read transaction (a consistent view).
  absl::StatusOr<engine::StoredMap> LoadMap(const MapId& id) override;

  // A consistent copy of the whole database at `destination_path`, taken
  // while writes continue. Uses VACUUM INTO on a connection of its own: it
  // reads one WAL snapshot, so it never blocks writers (the backup API
  // would restart whenever a writer changes a page, or hold the lock for
  // the whole copy), and the copy is compacted and self-contained (no WAL).
  // The copy is fsync'ed before returning. AlreadyExists if the
  // destination exists.
  absl::Status Backup(const std::string& destination_path);

  // A new database at `destination_path` with the same schema holding only
  // map `id` (all its rows, log ids preserved), copied in one transaction.
  // NotFound for an unknown map (no file is left behind); AlreadyExists if
  // the destination exists.
  absl::Status BackupMap(const MapId& id, const std::string& destination_path);

  // OK while the database file and its -wal and -shm files are still the
  // files at their paths (FileGuard); Unavailable, with what changed and
  // "restart topomapd", once one was unlinked, renamed or replaced. For a
  // store opened for writing, Unavailable too while the file or its folder
  // cannot be written (FileGuard::CheckWritable: a read-only remount, a
  // chmod for a user other than root). Every write checks it just before
  // its COMMIT, and backups before they start, so none goes to a file that
  // is no longer there or that health reports as not writable; reads keep
  // working.
  // A write that passed the check and then commits while the file is
  // removed is not caught (the window between a stat and a commit's
  // fsync, a few microseconds to milliseconds). Thread-safe; takes no lock.
  absl::Status CheckFiles() const;

  const StoreOptions& options() const { return options_; }

 private:
  SqliteStore(StoreOptions options, std::string open_path, Database db,
              bool read_only, std::optional<FileGuard> guard)
      : options_(std::move(options)),
        open_path_(std::move(open_path)),
        read_only_(read_only),
        guard_(std::move(guard)),
        db_(std::move(db)) {}

  absl::Status CheckWritable() const;
  // CheckFiles(), then txn.Commit(); the transaction rolls back on either
  // failure.
  absl::Status CheckedCommit(Transaction& txn);
  absl::Status CheckMapExists(const MapId& id)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // Inside a checkpoint's transaction: the map exists and through_log_id
  // is neither below the stored checkpoint's nor past its last logged
  // frame (FailedPrecondition). Returns the stored checkpoint's log id.
  absl::StatusOr<int64_t> CheckCheckpointRange(const MapId& id,
                                               int64_t through_log_id)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // One sensors row, inside the caller's transaction.
  absl::Status InsertSensorLocked(const MapId& id,
                                  const engine::SensorConfig& config,
                                  int64_t ordinal)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  absl::StatusOr<engine::StoredMap> LoadMapLocked(const MapId& id)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);

  const StoreOptions options_;
  // What SQLite opened: options_.path, or an "immutable" URI of it.
  std::string open_path_;
  const bool read_only_;
  // The files opened; none for a database without a file (":memory:").
  const std::optional<FileGuard> guard_;
  absl::Mutex mu_;
  Database db_ ABSL_GUARDED_BY(mu_);
};

}  // namespace topomap::storage

#endif  // TOPOMAP_STORAGE_SQLITE_STORE_H_
