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
struct EngineOptions {
  // A map's state is checkpointed to the store every this many frames (the
  // frame log is replayed from the last checkpoint on open). Larger: less
  // write work per frame, longer replay after a crash.
  int checkpoint_every_frames = 500;

  absl::Status Validate() const;
};

// What Open() found.
struct OpenSummary {
  int maps = 0;
  int64_t frames_replayed = 0;
  // Replayed frames whose result differs from the one acknowledged (0 when
  // the binary that wrote the log replays it: GCS updates are
  // deterministic).
  int64_t replay_mismatches = 0;
};

class MapEngine {
 public:
  // Called after each committed frame, under that map's write lock, in
  // commit order: keep it quick (queue the change and return).
  using ChangeListener =
      std::function<void(const MapId&, const VehicleId&, const IngestResult&,
                         const FrameChanges&)>;

  // `store` may be null (maps in memory only); otherwise it must outlive
  // the engine. `options` must be valid.
  explicit MapEngine(MapStore* store = nullptr,
                     const EngineOptions& options = {});

  // Loads every map of the store: its last checkpoint, then the frames
  // logged after it, replayed through the same code as Ingest. Call once,
  // before anything else. FailedPrecondition without a store; the store's
  // status (e.g. DataLoss) if a map cannot be read.
  absl::StatusOr<OpenSummary> Open();

  // Writes a checkpoint of every map (e.g. at shutdown, so the next Open
  // replays nothing). Returns the first error but tries every map.
  absl::Status CheckpointAll();

  // Set before serving; not synchronised with calls in flight.
  void SetListener(ChangeListener listener) { listener_ = std::move(listener); }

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
    int64_t last_log_id = 0;          // newest frame in the store
    int frames_since_checkpoint = 0;
    // Set when a commit failed and the map could not be reloaded: the
    // memory is ahead of the store, so writes are refused.
    bool diverged = false;
  };
  // A map rebuilt from what the store holds (checkpoint + replay).
  absl::StatusOr<std::unique_ptr<MapState>> Rebuild(const StoredMap& stored,
                                                    OpenSummary* summary,
                                                    int64_t* last_log_id) const;
  absl::Status CheckpointLocked(Slot& slot);
  absl::StatusOr<std::shared_ptr<Slot>> Find(const MapId& id) const;
  // The observations' perceptions, computed outside the map's lock.
  absl::StatusOr<std::vector<Perception>> Perceive(
      const Slot& slot, const MapId& id,
      const std::vector<SensorObservation>& observations) const;

  MapStore* const store_;
  const EngineOptions options_;
  ChangeListener listener_;
  mutable std::mutex mu_;  // guards maps_ (the registry, not the maps)
  std::map<MapId, std::shared_ptr<Slot>> maps_;
};

}  // namespace topomap::engine

#endif  // TOPOMAP_CORE_ENGINE_MAP_ENGINE_H_
