#ifndef TOPOMAP_SERVER_MAP_FRAMES_H_
#define TOPOMAP_SERVER_MAP_FRAMES_H_

#include <mutex>
#include <unordered_map>

#include "absl/status/statusor.h"
#include "core/common/ids.h"
#include "core/engine/engine_types.h"
#include "core/engine/map_engine.h"

namespace topomap::server {

// The API world frame (MapOptions.world_frame, server/world_frame.h) of
// each map this server answers for, remembered so that a call converts its
// poses without asking the engine (whose Describe takes the map's lock)
// every time. A map's frame is fixed at CreateMap; Forget() it when the map
// is deleted or leaves this replica, so that a map created again under the
// same id is read afresh.
//
// Thread-safe: every call may run at once (one mutex guards the table).
class MapFrames {
 public:
  // `engine` must outlive this; null: every map is in the image frame.
  explicit MapFrames(const engine::MapEngine* engine) : engine_(engine) {}

  // The map's frame, from the table or else from engine->Describe (whose
  // errors it returns: NotFound, FailedPrecondition). Call after the map is
  // served (CallScope::Begin), as any engine call.
  absl::StatusOr<engine::ApiFrame> Get(const MapId& map);
  // The frame in the table, without asking the engine: for the engine's
  // change listener, which must not call back into it. A map not in the
  // table (none of the ingests that reach the listener leaves it out: each
  // Get()s the frame first) is in the image frame.
  engine::ApiFrame Peek(const MapId& map) const;
  void Put(const MapId& map, engine::ApiFrame frame);
  void Forget(const MapId& map);

 private:
  const engine::MapEngine* const engine_;
  mutable std::mutex mu_;
  std::unordered_map<MapId, engine::ApiFrame> frames_;  // guarded by mu_
};

}  // namespace topomap::server

#endif  // TOPOMAP_SERVER_MAP_FRAMES_H_
