#ifndef TOPOMAP_CORE_ENGINE_MAP_ENGINE_H_
#define TOPOMAP_CORE_ENGINE_MAP_ENGINE_H_

#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <shared_mutex>
#include <vector>

#include "absl/status/statusor.h"
#include "core/engine/engine_types.h"
#include "core/engine/map_state.h"
#include "core/engine/map_store.h"

namespace topomap::engine {

// The one entry point the server uses: owns the maps in memory, drives the
// algorithms of core/ and persists through a MapStore.
//
// Threading (every method is thread-safe):
//  * Different maps proceed in parallel.
//  * On one map, writers (Ingest, AddSensor) are serialised by the map's
//    lock; SIFT and image decoding run before it is taken, so vehicles of
//    one map still extract features in parallel.
//  * Readers (Describe, Localize, Plan, Read) hold the map's shared lock:
//    they wait at most for the one update in progress and never see half of
//    it.
//  * Frames of one vehicle must arrive in sequence order; a vehicle's
//    frames sent concurrently are applied in whatever order they take the
//    lock, and an older one than the last applied is refused.
class MapEngine {
 public:
  // `store` may be null (maps in memory only); otherwise it must outlive
  // the engine.
  explicit MapEngine(MapStore* store = nullptr);

  // InvalidArgument for a bad id or options, AlreadyExists for a taken id.
  absl::Status CreateMap(const MapId& id, const MapOptions& options);
  // NotFound for an unknown map.
  absl::Status DeleteMap(const MapId& id);
  // NotFound, AlreadyExists, InvalidArgument.
  absl::Status AddSensor(const MapId& id, const SensorConfig& config);
  std::vector<MapId> ListMaps() const;
  absl::StatusOr<MapInfo> Describe(const MapId& id) const;

  // Ingests one frame and returns what happened, after the store committed
  // it. The same (map, vehicle, sequence) again returns the stored result
  // with duplicate = true and changes nothing. Errors: NotFound (map,
  // sensor), InvalidArgument (bad observation, missing vehicle id, negative
  // sequence), FailedPrecondition (a sequence older than the vehicle's last
  // that was never ingested), and the store's status when it could not
  // commit (the frame is then not applied).
  absl::StatusOr<IngestResult> Ingest(const FrameInput& frame,
                                      FrameChanges* changes = nullptr);

  // Localises observations against a map without changing it. NotFound when
  // nothing matches (the message says why).
  absl::StatusOr<LocalizeResult> Localize(const LocalizeRequest& request) const;

  // A path over the place graph (Dijkstra or A*).
  absl::StatusOr<planning::PathResult> Plan(const PlanRequest& request) const;

  // Runs `reader` on a consistent view of the map under its shared lock (for
  // export, display and persistence). `reader` must not call back into the
  // engine for the same map.
  absl::Status Read(const MapId& id,
                    const std::function<void(const MapState&)>& reader) const;

 private:
  struct Slot {
    mutable std::shared_mutex mu;
    std::unique_ptr<MapState> state;  // guarded by mu
  };
  absl::StatusOr<std::shared_ptr<Slot>> Find(const MapId& id) const;
  // The observations' perceptions, computed outside the map's lock.
  absl::StatusOr<std::vector<Perception>> Perceive(
      const Slot& slot, const MapId& id,
      const std::vector<SensorObservation>& observations) const;

  MapStore* const store_;
  mutable std::mutex mu_;  // guards maps_ (the registry, not the maps)
  std::map<MapId, std::shared_ptr<Slot>> maps_;
};

}  // namespace topomap::engine

#endif  // TOPOMAP_CORE_ENGINE_MAP_ENGINE_H_
