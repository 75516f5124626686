#ifndef TOPOMAP_CORE_ENGINE_MAP_STORE_H_
#define TOPOMAP_CORE_ENGINE_MAP_STORE_H_

#include <vector>

#include "absl/status/status.h"
#include "core/engine/engine_types.h"
#include "core/engine/perception.h"

namespace topomap::engine {

// Where MapEngine makes its maps durable. The engine calls these while it
// holds the map's write lock, in the order the changes were applied, and
// acknowledges a change to its caller only after the call returned OK. The
// storage layer (storage/) implements it over SQLite; MapEngine works
// without one (maps in memory only).
//
// A frame is recorded by its perceptions (descriptors and keypoints, not
// the encoded image) together with the request's fields and the result, so
// that the GCS updates, which are deterministic, can be replayed exactly.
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
  virtual absl::Status DeleteMap(const MapId& id) = 0;
  // Durable when it returns OK. On error nothing of the frame is stored.
  virtual absl::Status CommitFrame(const MapId& id, const FrameInput& frame,
                                   const std::vector<Perception>& perceptions,
                                   const IngestResult& result) = 0;
};

}  // namespace topomap::engine

#endif  // TOPOMAP_CORE_ENGINE_MAP_STORE_H_
