#ifndef TOPOMAP_SERVER_TIMED_STORE_H_
#define TOPOMAP_SERVER_TIMED_STORE_H_

#include <memory>

#include "core/engine/map_store.h"
#include "server/server_metrics.h"

namespace topomap::server {

// A MapStore that forwards every call to another store and times the two
// that matter for throughput: CommitFrame (a frame's "store" stage) and
// WriteCheckpoint and WriteCheckpointDelta
// (ServerMetrics::ObserveCheckpoint).
//
// The engine commits a frame on the thread that called MapEngine::Commit,
// so the commit's time is also left for that thread to take
// (TakeThreadCommitSeconds), which lets the ingest path split Commit into
// "apply" and "store". Thread-safe as the wrapped store is.
class TimedStore final : public engine::MapStore {
 public:
  // `store` must not be null; `metrics` must outlive this object.
  TimedStore(std::unique_ptr<engine::MapStore> store, ServerMetrics* metrics);
  ~TimedStore() override = default;

  // Seconds spent in CommitFrame on this thread since the last call; 0 if
  // none. Resets.
  static double TakeThreadCommitSeconds();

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
  const std::unique_ptr<engine::MapStore> store_;
  ServerMetrics* const metrics_;
};

}  // namespace topomap::server

#endif  // TOPOMAP_SERVER_TIMED_STORE_H_
