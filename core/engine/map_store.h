#ifndef TOPOMAP_CORE_ENGINE_MAP_STORE_H_
#define TOPOMAP_CORE_ENGINE_MAP_STORE_H_

#include <optional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "core/engine/engine_types.h"
#include "core/engine/map_snapshot.h"
#include "core/engine/perception.h"

namespace topomap::engine {

// A frame as the log holds it: the request's fields and, per sensor, the
// perception as ready-made descriptors (never the encoded image), so that
// replaying it through MapEngine gives the same result bit for bit (SIFT
// descriptors are whole numbers, so uint8 storage is lossless).
struct LoggedFrame {
  int64_t log_id = 0;  // commit order within the store, ascending
  FrameInput frame;    // observations hold descriptors + keypoints + altitude
  IngestResult result;
};

// What a store holds of one map.
struct StoredMap {
  MapId id;
  MapOptions options;
  std::vector<SensorConfig> sensors;  // in the order they were added
  // The newest checkpoint, if any, and the log id it includes.
  std::optional<MapSnapshot> checkpoint;
  int64_t checkpoint_log_id = 0;
  // Results of the frames the checkpoint includes, in log order, per
  // vehicle (the trajectories), and the frames after it, to replay.
  std::vector<std::pair<VehicleId, IngestResult>> history;
  std::vector<LoggedFrame> replay;
};

// Where MapEngine makes its maps durable. The engine calls the write
// methods one at a time per map, in the order the changes were applied
// (CommitFrame after the map's write lock is released, while the next frame
// may be applied), and acknowledges a change only after the call returned
// OK.
// On an error nothing of that call is stored (one transaction per call).
// storage/ implements it over SQLite.
//
// Implementations must be safe to call for different maps from different
// threads at once.
class MapStore {
 public:
  virtual ~MapStore() = default;

  virtual absl::Status CreateMap(const MapId& id,
                                 const MapOptions& options) = 0;
  virtual absl::Status AddSensor(const MapId& id,
                                 const SensorConfig& config) = 0;
  // A map with its first sensors (in this order), in one transaction: a
  // crash or an error leaves either all of it or nothing. AlreadyExists
  // for a taken id.
  virtual absl::Status CreateMapWithSensors(
      const MapId& id, const MapOptions& options,
      const std::vector<SensorConfig>& sensors) = 0;
  virtual absl::Status DeleteMap(const MapId& id) = 0;

  // Durable when it returns OK; returns the frame's log id. `perceptions`
  // are the frame's observations as the engine perceived them (one per
  // observation, same order); the store keeps their descriptors, keypoints
  // and the observation's altitude, not the image.
  virtual absl::StatusOr<int64_t> CommitFrame(
      const MapId& id, const FrameInput& frame,
      const std::vector<Perception>& perceptions,
      const IngestResult& result) = 0;

  // Replaces the map's checkpoint with `snapshot`, which includes every
  // frame up to `through_log_id`. The store may then drop those frames'
  // descriptors (their results stay for the trajectories and retries).
  virtual absl::Status WriteCheckpoint(const MapSnapshot& snapshot,
                                       int64_t through_log_id) = 0;

  // Writes `delta` (MapState::TakeCheckpoint) over the map's stored
  // checkpoint, which must be the one it is relative to (the state the map
  // was created or loaded with, then every checkpoint since that returned
  // OK), and records `through_log_id` as WriteCheckpoint does. The rows
  // written are those of the delta only, in one transaction.
  virtual absl::Status WriteCheckpointDelta(const MapDelta& delta,
                                            int64_t through_log_id) = 0;

  virtual absl::StatusOr<std::vector<MapId>> ListMaps() = 0;
  // NotFound for an unknown map.
  virtual absl::StatusOr<StoredMap> LoadMap(const MapId& id) = 0;
};

}  // namespace topomap::engine

#endif  // TOPOMAP_CORE_ENGINE_MAP_STORE_H_
