#ifndef TOPOMAP_CORE_ENGINE_MAP_ENGINE_H_
#define TOPOMAP_CORE_ENGINE_MAP_ENGINE_H_

#include <atomic>
#include <condition_variable>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <set>
#include <shared_mutex>
#include <thread>
#include <vector>

#include "absl/status/statusor.h"
#include "core/common/memory_budget.h"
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
//  * A frame's store write runs after the map's lock is released, in
//    apply order, so the next frame is applied while this one is made
//    durable; the frame is acknowledged (Commit returns) after its write.
//    If a write fails, the frames applied after it fail too and the map
//    goes back to what the store holds.
//  * Every checkpoint_every_frames frames a checkpoint is copied under the
//    map's lock (what changed since the last one: MapState::TakeCheckpoint)
//    and written after it, like a frame, in apply order.
//  * A frame that starts a loop closure's solve copies what the solve
//    needs after its hold of the map's lock and its store write, in steps
//    under the shared lock (the graph, then slices of cells), before it
//    returns; the frame that applies the solve moves the map under a hold
//    of the map's lock of its own, then applies its frame.
//  * Readers (Describe, Localize, Plan, Read) hold the map's shared lock:
//    they wait at most for the one update in progress and its store write,
//    never see half of an update, and never see a frame that is not
//    durable.
//  * A map's global index (docs/ARCHITECTURE.md, "Global search") is
//    built on a thread of the map's own, started by the first search that
//    needs it (Prepare of a new or lost vehicle's frame, Localize): its
//    cells are copied in slices, each under a hold of the shared lock of
//    its own, the build runs with no lock,
//    and the index is caught up and swapped in under the map's lock,
//    briefly. Meanwhile those searches are exact. DeleteMap, UnloadMap and
//    the destructor stop it and wait for it to end.
//  * Frames of one vehicle must arrive in (run, sequence) order; a
//    vehicle's frames sent concurrently are applied in whatever order they
//    take the lock, and an older one than the last applied is refused.
struct EngineOptions {
  // A map's state is checkpointed to the store every this many frames (the
  // frame log is replayed from the last checkpoint on open). Larger: less
  // write work per frame, longer replay after a crash.
  int checkpoint_every_frames = 500;
  // A checkpoint writes what changed since the previous one (cells,
  // places, edges; MapState::TakeCheckpoint), unless more than this share
  // of the map's cells changed, when it rewrites the whole map. In [0, 1]:
  // 0 always rewrites the whole map, 1 writes a delta whenever it can.
  double checkpoint_delta_max_share = 0.5;
  // Most sensors one map may have (CreateMap and AddSensor refuse more).
  int max_sensors_per_map = 32;
  // Bytes that decoding and SIFT of encoded frames may take at once, over
  // every map and every call that perceives (Ingest, Prepare, Localize,
  // Plan's visual ends): each frame reserves kPerceptionBytesPerPixel x
  // its declared pixels (perception.h) before it is decoded, and a frame
  // that does not fit is ResourceExhausted at once. > 0. The default lets
  // one 2048 x 2048 frame or 102 of 320 x 240 run at once, and refuses a
  // 4096 x 4096 one (4.3 GiB).
  int64_t perception_memory_bytes = int64_t{2048} << 20;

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
  // Maps of the store that could not be loaded (a checkpoint or logged
  // frame that does not decode or validate), with the reason. The others
  // are loaded and served; these stay in the store, untouched, until
  // DeleteMap removes them.
  std::vector<std::pair<MapId, absl::Status>> unavailable;
};

class MapEngine {
 public:
  // Called after each committed frame (durable, when there is a store), in
  // commit order, while that map's next write waits: keep it quick (queue
  // the change and return). It must not call back into the engine.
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
  // status if it cannot list its maps. A map that fails to load does not
  // fail Open: it is listed in OpenSummary::unavailable and by
  // UnavailableMaps(), every call naming it is FailedPrecondition with the
  // reason (CreateMap AlreadyExists), and DeleteMap removes it from the
  // store.
  absl::StatusOr<OpenSummary> Open();

  // Loads one map of the store (its checkpoint, then the frames logged
  // after it, replayed), as Open() does for every map: for a server that
  // serves only some of the store's maps (a replica that took the map's
  // lease, server/map_ownership.h). AlreadyExists when the map is loaded
  // already; NotFound when the store does not hold it; FailedPrecondition
  // without a store; the store's status, or the reason the map does not
  // load (then nothing is loaded). Thread-safe; a concurrent call for the
  // same map gets AlreadyExists or the map.
  absl::Status LoadMap(const MapId& id);
  // Forgets a loaded map without touching the store (a replica that lost
  // the map's lease): the write in flight finishes first, then calls find
  // NotFound until LoadMap. Nothing is checkpointed. NotFound when not
  // loaded.
  absl::Status UnloadMap(const MapId& id);

  // The maps Open() could not load, with the reason, in id order.
  std::vector<std::pair<MapId, absl::Status>> UnavailableMaps() const;

  // Writes a checkpoint of every map (e.g. at shutdown, so the next Open
  // replays nothing). Returns the first error but tries every map.
  absl::Status CheckpointAll();

  // Set before serving; not synchronised with calls in flight.
  void SetListener(ChangeListener listener) { listener_ = std::move(listener); }

  const EngineOptions& options() const { return options_; }
  // The perception memory budget (EngineOptions::perception_memory_bytes).
  const MemoryBudget& perception_budget() const { return perception_budget_; }

  // A map with its first sensors, stored in one transaction (all or
  // nothing). InvalidArgument for a bad id, options or sensor, a duplicate
  // sensor id or more than EngineOptions::max_sensors_per_map sensors;
  // AlreadyExists for a taken id.
  absl::Status CreateMap(const MapId& id, const MapOptions& options,
                         const std::vector<SensorConfig>& sensors = {});
  // NotFound for an unknown map.
  absl::Status DeleteMap(const MapId& id);
  // NotFound, AlreadyExists, InvalidArgument; ResourceExhausted when the
  // map has max_sensors_per_map sensors already.
  absl::Status AddSensor(const MapId& id, const SensorConfig& config);
  std::vector<MapId> ListMaps() const;
  absl::StatusOr<MapInfo> Describe(const MapId& id) const;

  // Ingests one frame and returns what happened, after the store committed
  // it. The same (map, vehicle, run, sequence) again with the same
  // observations (FrameDigest) returns the stored result with duplicate =
  // true and changes nothing. Errors: NotFound (map, sensor),
  // InvalidArgument (bad observation, missing vehicle id, negative sequence
  // or run), FailedPrecondition (the same run and sequence with other
  // observations: "... was already used for a different frame; start a new
  // run"; a sequence older than the vehicle's last in its run that was
  // never ingested; a run older than the vehicle's newest),
  // ResourceExhausted (its images do not fit in the perception memory budget
  // now: nothing was decoded; retry later), and the store's status when it
  // could not commit (the frame is then not applied). Same as
  // Commit(Prepare(frame)).
  absl::StatusOr<IngestResult> Ingest(const FrameInput& frame,
                                      FrameChanges* changes = nullptr);

  // Ingest in two steps, so that a caller can perceive the next frame of a
  // stream while the previous one is applied:
  //
  //   absl::StatusOr<PreparedFrame> p = engine.Prepare(frame);  // no lock
  //   ... (in order, per vehicle)
  //   absl::StatusOr<IngestResult> r = engine.Commit(*std::move(p));
  //
  // Prepare checks the frame, answers a retry from the stored result and
  // runs the perception (decoding, SIFT) outside the map's lock. For a
  // vehicle that Apply may search for over the whole map (new or lost) it
  // then searches the global index under the map's reader lock
  // (MapState::SearchGlobally) and sets FrameInput::global_candidates. A
  // large sensor map whose index is not built yet gives no candidates
  // (Apply scans it exactly) and has its index built off the map's lock
  // (seconds at 100k cells, minutes at 1M, while frames flow as usual). It
  // never changes the map.
  class PreparedFrame;
  // `frame` is taken by value: move it in to spare a copy of its image.
  absl::StatusOr<PreparedFrame> Prepare(FrameInput frame) const;

  // Applies a prepared frame under the map's write lock, then writes it to
  // the store after that lock is released (in apply order) and returns
  // once it is durable. If `still_wanted` is given, it is called under the
  // lock just before the frame is applied; a non-OK status (the caller
  // gave up, say) is returned and nothing changes. Errors as for Ingest;
  // NotFound if the map was deleted since Prepare; Unavailable if an
  // earlier frame's write failed after this one was applied on top of it
  // (nothing of it stays: send it again).
  using StillWanted = std::function<absl::Status()>;
  absl::StatusOr<IngestResult> Commit(PreparedFrame prepared,
                                      FrameChanges* changes = nullptr,
                                      const StillWanted& still_wanted = {});

  // Localises observations against a map without changing it. NotFound when
  // nothing matches (the message says why); ResourceExhausted as for Ingest.
  // A large sensor map whose global index is not built yet is scanned
  // exactly, and its index build is started off the lock (as by Prepare).
  absl::StatusOr<LocalizeResult> Localize(const LocalizeRequest& request) const;

  // A path over the place graph (Dijkstra or A*).
  absl::StatusOr<planning::PathResult> Plan(const PlanRequest& request) const;

  // Runs `reader` on a consistent view of the map under its shared lock (for
  // export, display and persistence). `reader` must not call back into the
  // engine for the same map.
  absl::Status Read(const MapId& id,
                    const std::function<void(const MapState&)>& reader) const;

  // MapState::SetAnnMinCellsForTesting on a loaded map's sensors (under its
  // write lock): for tests of the global index on small maps. Not stored;
  // a reloaded map has the default again. NotFound for an unknown map.
  absl::Status SetAnnMinCellsForTesting(const MapId& id, int cells);

  // Called on a map's index builder thread once the cells are copied, with
  // no lock held, before the build (MapState::GlobalIndexBuild), with the
  // flag that DeleteMap, UnloadMap and the destructor set to stop it: for
  // tests that hold a build back. Set before use; not synchronised.
  using IndexBuildHook =
      std::function<void(const MapId&, const std::atomic<bool>& cancel)>;
  void SetIndexBuildHookForTesting(IndexBuildHook hook) {
    index_build_hook_ = std::move(hook);
  }
  // The index build copies the cells kIndexCopySliceCells at a time, each
  // slice under a hold of the reader lock of its own
  // (MapState::CopyGlobalIndexCells): at 1M cells one copy held it 1.6 s.
  static constexpr int kIndexCopySliceCells = 16384;
  // A loop closure's solve started by a frame copies the place graph and
  // the anchors, then this many cells' positions at a time, each step under
  // a hold of the reader lock of its own, after the frame's hold and its
  // store write (MapState::CopyForLoopClosure; the frame is acknowledged
  // after the copy).
  static constexpr int kLoopCopySliceCells = 65536;
  // Copies `cells` per slice instead, and calls `hook` on the builder
  // thread between two slices, with no lock held (it may apply frames
  // through this engine): for tests of what changes between slices. Set
  // before use; not synchronised.
  void SetIndexCopySlicesForTesting(int cells, IndexBuildHook hook) {
    index_slice_cells_ = cells;
    index_slice_hook_ = std::move(hook);
  }
  // Waits until no index build runs for the map (returns at once when none
  // does); NotFound for an unknown map. For tests and benchmarks.
  absl::Status WaitForIndexBuildForTesting(const MapId& id) const;
  // Whether a build of the map's global index is running.
  bool IndexBuildRunningForTesting(const MapId& id) const;

  // Stops every map's index build (the writes in flight are the callers').
  ~MapEngine();

 private:
  struct Slot {
    mutable std::shared_mutex mu;
    std::unique_ptr<MapState> state;  // guarded by mu
    // The sensors' perception pipelines, a copy of state's, behind a lock
    // of their own: perceiving a frame (SIFT) must not wait for the update
    // in progress, or a stream could not perceive its next frame while the
    // previous one is applied. Written under mu too (unique) and
    // pipelines_mu.
    mutable std::mutex pipelines_mu;
    std::map<SensorId, std::shared_ptr<const SensorPipeline>>
        pipelines;      // guarded by pipelines_mu
    bool live = false;  // state != nullptr; guarded by pipelines_mu
    // Vehicles whose last applied frame left them tracked
    // (MapState::Tracked): Prepare does not wait for the map's lock to
    // search their next frame globally. A stale entry only means a frame
    // without global candidates, which Apply then scans exactly. Written
    // under mu (unique) after each Apply; guarded by pipelines_mu.
    std::set<VehicleId> tracked;
    // The map's store writes, one at a time in apply order: a committer
    // takes it before it releases mu and writes after, so the next frame
    // is applied meanwhile. Lock order: mu, then store_mu; never mu while
    // holding store_mu.
    std::mutex store_mu;
    // A write failed: the state holds frames the store does not. Later
    // writes are skipped until RecoverLocked. Set under store_mu, read
    // under either lock.
    std::atomic<bool> store_failed{false};
    int64_t last_log_id = 0;  // newest frame in the store; under store_mu
    // Under mu, or store_mu while a checkpoint is written without mu.
    std::atomic<int> frames_since_checkpoint{0};
    // The next checkpoint must rewrite the whole map: the last one failed,
    // so the store may not hold what the changes since are relative to.
    // Under store_mu.
    bool full_checkpoint_next = false;
    // Set when the map could not be reloaded after a failed write: the
    // memory is ahead of the store, so writes are refused. Under both.
    bool diverged = false;
    // The map's global index builder (MapState::GlobalIndexBuild), one
    // build at a time on a thread of its own: started by a search that
    // found a large sensor map without its index (StartIndexBuild), it
    // copies the cells in slices under the reader lock, builds with no lock,
    // catches up under the reader lock and swaps the index in under the writer
    // lock, briefly. Stopped for good (cancelled, joined) by DeleteMap,
    // UnloadMap, the engine's destructor and the slot's. The thread uses
    // the slot only, never the engine. Guarded by index_mu, except the
    // cancel flag.
    std::mutex index_mu;
    std::condition_variable index_cv;  // index_running went false
    std::thread index_thread;
    bool index_running = false;
    bool index_stopped = false;
    std::atomic<bool> index_cancel{false};
    ~Slot() { StopIndexBuild(*this); }
  };
  static void CopyForLoopClosure(Slot& slot);
  // Empties `spare` with room for `cells` moves, every page of it written.
  static void TouchSpare(
      std::vector<gcs::GrowingCellStructures::PositionMove>& spare, int cells);
  // Starts `slot`'s index build unless one runs or the slot is stopped.
  // Call without slot.mu held.
  void StartIndexBuild(Slot& slot, const MapId& id) const;
  // The test hooks and slice size, as set when a build starts.
  struct IndexHooks {
    IndexBuildHook after_copy;
    IndexBuildHook between_slices;
    int slice_cells = kIndexCopySliceCells;
  };
  // The build (thread body).
  static void BuildIndex(Slot& slot, const MapId& id, IndexHooks hooks);
  // Cancels and joins the build, and refuses new ones. Call without
  // slot.mu held.
  static void StopIndexBuild(Slot& slot);
  static absl::Status NoMap(const MapId& id);  // NotFound, naming the map
  // FailedPrecondition for a map that failed to load, with `why`.
  static absl::Status Unloadable(const MapId& id, const absl::Status& why);
  // A map rebuilt from what the store holds (checkpoint + replay).
  absl::StatusOr<std::unique_ptr<MapState>> Rebuild(const StoredMap& stored,
                                                    OpenSummary* summary,
                                                    int64_t* last_log_id) const;
  // A checkpoint of the state (what changed since the last one, or the
  // whole map), taken with slot.mu (unique) and slot.store_mu held, in time
  // proportional to the change; written by WriteCheckpoint with only
  // store_mu held, once every frame it includes is durable, so the next
  // frame is applied meanwhile (docs/STORAGE.md, "Incremental checkpoints").
  MapCheckpoint TakeCheckpointLocked(Slot& slot) const;
  absl::Status WriteCheckpoint(Slot& slot, const MapCheckpoint& checkpoint,
                               int64_t through_log_id) const;
  // Takes slot.mu (unique) and slot.store_mu held.
  // The state rebuilt from what the store holds, after a failed write (or
  // an Apply that stopped half-way); diverged if that fails too.
  void RecoverLocked(Slot& slot) const;
  // With slot.mu held (unique): waits for the store write in flight and,
  // if a write failed, recovers. Afterwards the whole state is durable.
  void SettleLocked(Slot& slot) const;
  // slot.mu shared, once every frame in the state is durable (see Slot).
  absl::StatusOr<std::shared_lock<std::shared_mutex>> ReadLock(
      Slot& slot, const MapId& id) const;
  absl::StatusOr<std::shared_ptr<Slot>> Find(const MapId& id) const;
  // Copies the state's pipelines into slot.pipelines; call with slot.mu
  // held (unique) after the state or its sensors changed.
  static void PublishPipelines(Slot& slot);
  // The observations' perceptions, computed outside the map's lock.
  absl::StatusOr<std::vector<Perception>> Perceive(
      const Slot& slot, const MapId& id,
      const std::vector<SensorObservation>& observations) const;

  MapStore* const store_;
  const EngineOptions options_;
  mutable MemoryBudget perception_budget_;
  ChangeListener listener_;
  mutable std::mutex mu_;  // guards maps_ (the registry, not the maps)
  std::map<MapId, std::shared_ptr<Slot>> maps_;
  // Maps of the store that failed to load, and why; guarded by mu_.
  std::map<MapId, absl::Status> unavailable_;
  IndexBuildHook index_build_hook_;
  IndexBuildHook index_slice_hook_;
  int index_slice_cells_ = kIndexCopySliceCells;
};

// A frame that went through MapEngine::Prepare: its perceptions, or the
// stored result of a retry. Move-only; hand it to Commit of the engine that
// made it.
class MapEngine::PreparedFrame {
 public:
  PreparedFrame(PreparedFrame&&) = default;
  PreparedFrame& operator=(PreparedFrame&&) = default;

  const FrameInput& frame() const { return frame_; }

 private:
  friend class MapEngine;
  PreparedFrame() = default;

  std::shared_ptr<Slot> slot_;  // the map as it was found by Prepare
  FrameInput frame_;
  std::vector<Perception> perceptions_;
  std::optional<IngestResult> stored_;  // a retry: the stored result
};

}  // namespace topomap::engine

#endif  // TOPOMAP_CORE_ENGINE_MAP_ENGINE_H_
