#ifndef TOPOMAP_SERVER_OBSERVED_STORE_H_
#define TOPOMAP_SERVER_OBSERVED_STORE_H_

#include <functional>
#include <memory>
#include <mutex>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "core/engine/map_store.h"

namespace topomap::server {

// A MapStore that forwards every call to another store and remembers
// whether the newest database write failed for want of a writable
// database, so that health can say NOT_SERVING when writes really fail
// (disk full, a file-size limit, an I/O error, a lock held elsewhere), not
// only when permissions say so (which, for root, they never do).
//
// A write is one of CreateMap, AddSensor, DeleteMap, CommitFrame and
// WriteCheckpoint and WriteCheckpointDelta. Its outcome counts as:
//   * a database failure: Unavailable, ResourceExhausted, DataLoss,
//     Internal, Unknown. An Internal/Unknown one (SQLite's "disk I/O
//     error") becomes Unavailable: the client may retry once the disk is
//     fixed, which INTERNAL would tell it not to. The message starts with
//     kNothingStored for Unavailable and ResourceExhausted (refused or
//     rolled back before anything reached the disk) and with kMaybeStored
//     for I/O errors and DataLoss, after which the commit may be on disk
//     (an fsync that failed after the WAL was written): send it again,
//     which frame sequences make safe;
//   * a success: OK, which ends an earlier failure;
//   * neither: every other code (NotFound, AlreadyExists, ...), which is
//     about the request, not the database, and changes nothing here.
// Reads (ListMaps, LoadMap) pass through untouched.
//
// Thread-safe as the wrapped store is; the bookkeeping has its own mutex.
class ObservedStore final : public engine::MapStore {
 public:
  // `store` must not be null.
  explicit ObservedStore(std::unique_ptr<engine::MapStore> store);
  ~ObservedStore() override = default;

  // The prefixes of a database failure's message (see above).
  static const char kNothingStored[];
  static const char kMaybeStored[];

  // OK when no write failed since the last successful one; otherwise the
  // newest failure.
  absl::Status last_write_failure() const;
  // Called (on the writing thread, outside any lock of this class) each
  // time last_write_failure() turns from OK to failed or back. Must be
  // cheap: the engine holds the map's write lock. Null to clear.
  void set_on_change(std::function<void()> on_change);

  absl::Status CreateMap(const MapId& id,
                         const engine::MapOptions& options) override;
  absl::Status AddSensor(const MapId& id,
                         const engine::SensorConfig& config) override;
  absl::Status CreateMapWithSensors(
      const MapId& id, const engine::MapOptions& options,
      const std::vector<engine::SensorConfig>& sensors) override;
  absl::Status DeleteMap(const MapId& id) override;
  absl::StatusOr<int64_t> CommitFrame(
      const MapId& id, const engine::FrameInput& frame,
      const std::vector<engine::Perception>& perceptions,
      const engine::IngestResult& result) override;
  absl::Status WriteCheckpoint(const engine::MapSnapshot& snapshot,
                               int64_t through_log_id) override;
  absl::Status WriteCheckpointDelta(const engine::MapDelta& delta,
                                    int64_t through_log_id) override;
  absl::StatusOr<std::vector<MapId>> ListMaps() override;
  absl::StatusOr<engine::StoredMap> LoadMap(const MapId& id) override;

 private:
  // Records a write's outcome; returns the status to hand back.
  absl::Status Observe(const absl::Status& status);

  const std::unique_ptr<engine::MapStore> store_;
  mutable std::mutex mu_;
  absl::Status failure_;             // guarded by mu_
  std::function<void()> on_change_;  // guarded by mu_
};

}  // namespace topomap::server

#endif  // TOPOMAP_SERVER_OBSERVED_STORE_H_
