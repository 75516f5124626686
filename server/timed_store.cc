#include "server/timed_store.h"

#include <chrono>

namespace topomap::server {
namespace {

thread_local double commit_seconds = 0.0;

double Since(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t)
      .count();
}

}  // namespace

TimedStore::TimedStore(std::unique_ptr<engine::MapStore> store,
                       ServerMetrics* metrics)
    : store_(std::move(store)), metrics_(metrics) {}

double TimedStore::TakeThreadCommitSeconds() {
  const double s = commit_seconds;
  commit_seconds = 0.0;
  return s;
}

absl::Status TimedStore::CreateMap(const MapId& id,
                                   const engine::MapOptions& options) {
  return store_->CreateMap(id, options);
}

absl::Status TimedStore::AddSensor(const MapId& id,
                                   const engine::SensorConfig& config) {
  return store_->AddSensor(id, config);
}

absl::Status TimedStore::CreateMapWithSensors(
    const MapId& id, const engine::MapOptions& options,
    const std::vector<engine::SensorConfig>& sensors) {
  return store_->CreateMapWithSensors(id, options, sensors);
}

absl::Status TimedStore::DeleteMap(const MapId& id) {
  return store_->DeleteMap(id);
}

absl::StatusOr<int64_t> TimedStore::CommitFrame(
    const MapId& id, const engine::FrameInput& frame,
    const std::vector<engine::Perception>& perceptions,
    const engine::IngestResult& result) {
  const auto start = std::chrono::steady_clock::now();
  absl::StatusOr<int64_t> r =
      store_->CommitFrame(id, frame, perceptions, result);
  commit_seconds += Since(start);
  return r;
}

absl::Status TimedStore::WriteCheckpoint(const engine::MapSnapshot& snapshot,
                                         int64_t through_log_id) {
  const auto start = std::chrono::steady_clock::now();
  absl::Status s = store_->WriteCheckpoint(snapshot, through_log_id);
  if (s.ok()) metrics_->ObserveCheckpoint(Since(start));
  return s;
}

absl::Status TimedStore::WriteCheckpointDelta(const engine::MapDelta& delta,
                                              int64_t through_log_id) {
  const auto start = std::chrono::steady_clock::now();
  absl::Status s = store_->WriteCheckpointDelta(delta, through_log_id);
  if (s.ok()) metrics_->ObserveCheckpoint(Since(start));
  return s;
}

absl::StatusOr<std::vector<MapId>> TimedStore::ListMaps() {
  return store_->ListMaps();
}

absl::StatusOr<engine::StoredMap> TimedStore::LoadMap(const MapId& id) {
  return store_->LoadMap(id);
}

}  // namespace topomap::server
