#ifndef TOPOMAP_CORE_ENGINE_MAP_STATE_H_
#define TOPOMAP_CORE_ENGINE_MAP_STATE_H_

#include <atomic>
#include <deque>
#include <limits>
#include <map>
#include <memory>
#include <optional>
#include <utility>
#include <vector>

#include "absl/status/statusor.h"
#include "core/engine/engine_types.h"
#include "core/engine/loop_closer.h"
#include "core/engine/map_snapshot.h"
#include "core/engine/perception.h"
#include "core/engine/place_views.h"
#include "core/engine/tracking.h"
#include "core/features/visual_odometry.h"
#include "core/gcs/growing_cell_structures.h"
#include "core/localization/localizer.h"
#include "core/map/place_graph.h"

namespace topomap::engine {

// One sensor's map (second paper: sensorial space).
struct SensorMap {
  SensorConfig config;
  std::shared_ptr<const SensorPipeline> pipeline;
  gcs::GrowingCellStructures gcs;
};

// One vehicle mapping into a map: its odometry state and last place.
struct VehicleState {
  VehicleId id;
  bool placed = false;
  Pose2d pose;  // last corrected pose
  // Variances of `pose` (m^2 per axis, rad^2) for blending predictions with
  // localisations (MapOptions::odometry_sigma_m and friends).
  double position_variance = 0.0;
  double heading_variance = 0.0;
  TrackingMemory tracking;
  int64_t last_run = 0;
  int64_t last_sequence = -1;  // in last_run
  std::optional<PlaceId> last_place;
  std::deque<PlaceId> recent_places;  // newest last, revisit_skip_recent long
  // Visual odometry of the vehicle's first camera sensor, created on its
  // first camera frame.
  std::unique_ptr<features::VisualOdometry> odometry;
  SensorId odometry_sensor;
  // Every frame's result, ascending (run, sequence) (the trajectory:
  // odometry and corrected pose per frame, every run).
  std::vector<IngestResult> frames;

  const IngestResult* FindFrame(int64_t run, int64_t sequence) const;
  // What DescribeMap says of it.
  VehicleInfo Info() const;
};

// The algorithms of one map: several sensor maps, the place graph and the
// vehicles that add to them. MapState knows nothing of locks or storage;
// MapEngine guards it (one writer, or any number of readers) and persists
// what Apply() did.
//
// Thread-compatible: const methods may run concurrently; Apply, AddSensor
// need exclusive access.
class MapState {
 public:
  static absl::StatusOr<std::unique_ptr<MapState>> Create(
      const MapId& id, const MapOptions& options);

  // A map exactly as in `snapshot` (map_snapshot.h). InvalidArgument or
  // FailedPrecondition for an inconsistent snapshot.
  static absl::StatusOr<std::unique_ptr<MapState>> FromSnapshot(
      const MapSnapshot& snapshot);
  // Everything but the trajectories (VehicleState::frames), which the
  // frame log keeps.
  MapSnapshot Export() const;
  // A checkpoint: what changed since the last one taken (or since Create
  // or FromSnapshot, whose state the store holds), in time proportional
  // to the change; or the whole map (Export) when `full` is set or when
  // more than `max_delta_share` of the map's cells changed (then plain
  // inserts of every row are cheaper than updates of most of them).
  // Either way the next checkpoint is relative to this one: a caller that
  // fails to store it must ask for a full one next.
  MapCheckpoint TakeCheckpoint(bool full, double max_delta_share);
  // Appends a stored frame result to a vehicle's trajectory while loading.
  void RestoreFrameResult(const VehicleId& vehicle, const IngestResult& result);

  const MapId& id() const { return id_; }
  const MapOptions& options() const { return options_; }

  // AlreadyExists for a duplicate sensor id; InvalidArgument for a bad
  // config.
  absl::Status AddSensor(const SensorConfig& config);
  const SensorMap* sensor(const SensorId& id) const;
  const std::vector<std::unique_ptr<SensorMap>>& sensors() const {
    return sensors_;
  }

  // Applies one frame of one vehicle (the caller checked its sequence):
  //  1. predict: visual odometry of the first camera perception, or the
  //     pose prior;
  //  2. localise every perception against its sensor's map (first paper,
  //     section 3), with the predicted heading as prior once placed;
  //  3. fuse: the trust-weighted centroid of the sensors' estimates, each
  //     sensor's supporting nodes moved by the displacement times (1 - z)
  //     (second paper, II.C);
  //  4. train every sensor map on its perception at the fused pose (eq. 4,
  //     eq. 5, deletion), which also retrains the neighbourhoods of the
  //     moved nodes;
  //  5. add a place when the vehicle moved or turned enough, joined to its
  //     last place and, after a localisation, to an earlier place nearby.
  // Step 2 searches a new or lost vehicle (or one whose position sigma is
  // over MapOptions::lost_sigma_footprints) over each sensor's whole map:
  // among the cells `frame.global_candidates` names for that observation
  // (SearchGlobally), scored exactly, when it names any; by the exact scan
  // otherwise. Apply never reads or builds a global index.
  // Deterministic: the same state and inputs give the same result and state.
  absl::StatusOr<IngestResult> Apply(const FrameInput& frame,
                                     const std::vector<Perception>& perceptions,
                                     FrameChanges* changes);

  const map::PlaceGraph& places() const { return places_; }
  const std::map<PlaceId, PlaceView>& place_views() const {
    return place_views_;
  }
  const LoopCloser& loops() const { return loops_; }
  // Whether the next Apply collects a loop closure's solve and moves the
  // map with it (LoopCloser::DueToApply).
  bool LoopClosureDue() const { return loops_.DueToApply(frames_); }
  // Collects that solve now, as the next Apply would, so that MapEngine can
  // hold the map's writer lock for the move alone and then again for the
  // frame, not for both at once (issue 15: the hold is the swap). The map
  // ends the same either way: the move depends on no frame. The next Apply
  // reports it (IngestResult::map_optimized); a checkpoint in between holds
  // the moved map with no solve pending, which replays the same. Returns
  // what the move leaves behind (the prepared moves and the cells' old
  // spatial grids, tens of MB at 1M cells; nullopt if nothing moved), for
  // the caller to destroy after releasing its lock.
  std::optional<LoopCloser::Outcome> CloseLoopsBeforeFrame();
  // Whether the solve that an Apply started still wants its copies of the
  // graph and the cells (a deferred start: SetLoopClosureCopiesDeferred).
  bool LoopClosureCopyPending() const { return loops_.copy_pending(); }
  // One step of that copy (LoopCloser::CopyStep): the first copies the
  // place graph and the anchors and starts the solve, each later one up to
  // `max_cells` cells' positions. For a caller that holds the map's reader
  // lock for one step at a time, so that writers run between them; returns
  // true once nothing is left. What the solve computes does not depend on
  // when the steps run, or whether they all do (a collected solve takes
  // the cells fed so far): Apply stays a function of the frames.
  // `spare`: as LoopCloser::CopyStep's.
  bool CopyForLoopClosure(int max_cells,
                          std::vector<gcs::GrowingCellStructures::PositionMove>*
                              spare = nullptr) const;
  // Whether the Apply that starts a loop closure's solve copies the graph
  // and the cells then, under the caller's exclusive access (off, the
  // default), or leaves them to CopyForLoopClosure (MapEngine). Derived
  // state, never stored: the map ends the same either way.
  void SetLoopClosureCopiesDeferred(bool on) { defer_loop_copies_ = on; }
  const std::map<VehicleId, VehicleState>& vehicles() const {
    return vehicles_;
  }
  int node_count() const;
  int64_t frames() const { return frames_; }

  // Read-only localisation of observations (already perceived), over each
  // sensor's whole map: through its global index (GlobalSearch::kIndexed)
  // from gcs::GrowingCellStructures::kAnnMinCells cells on, by the exact
  // scan below (docs/ARCHITECTURE.md, "Global search"). Never builds an
  // index: a map that large without one is scanned exactly, and
  // `*index_wanted` (when given) is set so that the caller can have it
  // built off the lock (GlobalIndexBuild).
  absl::StatusOr<LocalizeResult> Localize(
      const std::vector<Perception>& perceptions,
      std::optional<double> heading_prior, bool* index_wanted = nullptr) const;
  // The global search of a frame before Apply (docs/ARCHITECTURE.md,
  // "Global search"), for FrameInput::global_candidates: when the frame's
  // vehicle is new, unplaced or lost, or its position sigma is over half
  // the lost_sigma_footprints bound (Apply may then search it), and the
  // frame has no pose prior, each perception's descriptors are searched
  // through its sensor map's global index (FindBestMatchesIndexed, among
  // the cells before the vehicle's trail) on maps of at least
  // ann_min_cells() cells and whose index is built. nullopt when the
  // vehicle is tracked, lost with its odometry unbroken since its last fix
  // (Apply searches it within its odometry's reach), or no map is that
  // large and indexed. Read-only, like Localize: it never builds an index;
  // where one is missing the perception gets no cells (Apply scans that
  // map exactly) and `*index_wanted` (when given) is set.
  std::optional<GlobalCandidates> SearchGlobally(
      const FrameInput& frame, const std::vector<Perception>& perceptions,
      bool* index_wanted = nullptr) const;

  // The sensor maps' global indexes, built off the map's lock and swapped
  // in (docs/ARCHITECTURE.md, "Global search"; MapEngine runs it on a
  // thread of the map's own):
  //  1. StartGlobalIndexBuild, under the reader lock: the builds of every
  //     sensor map at or over its ann_min_cells() without an index, and a
  //     copy of up to `slice_cells` of their cells (flat rows); then
  //     CopyGlobalIndexCells, each call under a reader lock of its own,
  //     the next `slice_cells`, until it returns true (every cell copied).
  //     Writers may run between slices: what they change is caught up in
  //     steps 3 and 4 (gcs::GrowingCellStructures::CopyAnnCells).
  //  2. GlobalIndexBuild::Run, with no lock: the HNSW builds (seconds at
  //     100k cells, minutes at 1M), meanwhile frames are applied as usual.
  //  3. TakeGlobalIndexChanges under the reader lock, then
  //     GlobalIndexBuild::CatchUp with no lock, as often as wanted: the
  //     cells created, moved by eq. 4 or removed since.
  //  4. FinishGlobalIndexBuild, with exclusive access: the last changes and
  //     the swap; Train keeps each index up to date from then on.
  // AbandonGlobalIndexBuild (reader lock) for a build that will not be
  // finished. Apply never reads an index, so when the swap happens changes
  // no map: only which frames carry global candidates, which are logged.
  struct GlobalIndexBuild {
    std::vector<std::pair<SensorId, gcs::AnnBuild>> sensors;
    // False when `cancel` was seen set (the build must then be abandoned).
    bool Run(const std::atomic<bool>* cancel);
    void CatchUp(const std::vector<gcs::AnnChanges>& changes);
    // gcs::AnnBuild::Prefault of each, with no lock held.
    void Prefault();
  };
  // Whether a sensor map at or over its ann_min_cells() has no index.
  bool GlobalIndexWanted() const;
  GlobalIndexBuild StartGlobalIndexBuild(
      int slice_cells = std::numeric_limits<int>::max()) const;
  bool CopyGlobalIndexCells(GlobalIndexBuild& build, int slice_cells) const;
  // One per build.sensors entry; the total cell count in `*cells`.
  std::vector<gcs::AnnChanges> TakeGlobalIndexChanges(
      const GlobalIndexBuild& build, int* cells) const;
  // The number of indexes swapped in (a sensor map that got one meanwhile,
  // or a build of another state, is left as it is).
  int FinishGlobalIndexBuild(GlobalIndexBuild build);
  void AbandonGlobalIndexBuild(const GlobalIndexBuild& build) const;
  // Steps 1 to 4 on the calling thread, with exclusive access: for tests
  // and tools that use a MapState without an engine.
  void BuildGlobalIndexes();
  // Whether SearchGlobally leaves the vehicle's next frame alone: it is
  // placed, not lost, and its position sigma is under half the
  // lost_sigma_footprints bound. False for an unknown vehicle.
  bool Tracked(const VehicleId& vehicle) const;
  // Every sensor map uses its global index from `cells` cells on, in place
  // of kAnnMinCells: for tests on small maps.
  void SetAnnMinCellsForTesting(int cells);
  // Whether a loop closure's background thread works out the cells' moves
  // (default) or the frame that applies it does every one under the lock:
  // for tests that the two give the same map, bit for bit.
  void SetPreparedMovesForTesting(bool on) { prepare_moves_ = on; }

  absl::StatusOr<planning::PathResult> Plan(const PlanRequest& request) const;

  MapInfo Describe() const;

 private:
  MapState(const MapId& id, const MapOptions& options);
  std::vector<VehicleSnapshot> ExportVehicles() const;
  SensorMap* mutable_sensor(const SensorId& id);
  // Step 1 of Apply: the prediction (odometry, motion model or prior), the
  // pose's variance grown with it, and `offsets` (one per perception) at
  // the tracked ground scale. Sets `*coasted` when the motion model had to
  // stand in for the odometry.
  absl::StatusOr<Pose2d> Predict(
      VehicleState& vehicle, const FrameInput& frame,
      const std::vector<Perception>& perceptions,
      std::vector<localization::OffsetMatrix>* offsets, bool* coasted,
      IngestResult* result);
  // The camera footprint's width that the tracking lengths are fractions
  // of (MapOptions), metres.
  double FootprintWidth(const VehicleState& vehicle) const;
  // A fix of the odometry's camera measured the ground scale as `ratio`
  // times the tracked one (a Localization::scale, or a place view's), its
  // fit good to `fix_sigma` (of the log): the odometry's tracked scale, and
  // this frame's camera offsets, move toward it, as far as the scale's
  // filter trusts it, when the frame had no altimeter.
  void RescaleGround(VehicleState& vehicle,
                     const std::vector<Perception>& perceptions, double ratio,
                     double fix_sigma,
                     std::vector<localization::OffsetMatrix>* offsets);
  // Step 2b of Apply: the frame registered to the view of a place near its
  // prediction that is the map to this vehicle (another vehicle's, or one
  // older than its trail), within a turn of 3 heading sigmas and the
  // guessed scale. `within_gate`: the match is within the correction
  // `gate` of the prediction (a fix of the vehicle); otherwise it is within
  // kPlaceViewRadiusFootprints and says that the place, not the vehicle,
  // may be off (a loop constraint only). A match within the gate is
  // preferred. nullopt when none registers.
  struct ViewMatch {
    PlaceMatch match;
    bool within_gate = false;
  };
  std::optional<ViewMatch> MatchPlaces(const VehicleState& vehicle,
                                       const Perception& perception,
                                       const Pose2d& predicted, double gate,
                                       double heading_sigma,
                                       double footprint) const;
  absl::StatusOr<PlaceId> ResolveEndpoint(const PathEndpoint& endpoint) const;
  // Index of `s` in sensors_, or -1.
  int SensorIndex(const SensorMap* s) const;
  // A frame's fused localisation, as a loop edge will measure it.
  struct LoopFix {
    Pose2d pose;
    double position_variance = 0.0;
    double heading_variance = 0.0;  // 0 when no sensor observed the heading
    std::vector<std::pair<int, NodeId>> support;  // (sensor index, cell)
    std::optional<PlaceId> anchor;                // a place view's place
  };
  void UpdatePlaces(
      VehicleState& vehicle, const IngestResult& result, int64_t timestamp_us,
      const std::vector<std::pair<SensorId, std::vector<NodeId>>>& observed,
      const std::optional<LoopFix>& fix, const std::optional<PlaceView>& view,
      IngestResult* out, FrameChanges* changes);
  // The position bound (LoopCloser::PositionSigma) of the place most of
  // `nodes` (cells of the sensor at `sensor_index`) are anchored at, or of
  // the place nearest `position` when none of them is anchored.
  std::optional<double> MapSigmaAt(int sensor_index,
                                   absl::Span<const NodeId> nodes,
                                   const Eigen::Vector2d& position) const;
  // The loop edge of a new place `id` from `fix`: to the place that most of
  // the matched cells are anchored to. nullopt when none is.
  std::optional<optimization::PoseConstraint> LoopEdge(
      PlaceId id, const LoopFix& fix) const;
  // Collects the pending pose-graph solve (LoopCloser::Finish) and moves
  // every place, cell and vehicle pose with it; returns the spent outcome
  // (see CloseLoopsBeforeFrame).
  std::optional<LoopCloser::Outcome> CloseLoops(IngestResult* result,
                                                FrameChanges* changes);
  // Every sensor's cells for a solve to prepare their moves with
  // (LoopCloser::Start); none when prepare_moves_ is off.
  LoopCloser::CellPositions ExportCellPositions() const;

  MapId id_;
  MapOptions options_;
  std::vector<std::unique_ptr<SensorMap>> sensors_;
  map::PlaceGraph places_;
  std::map<PlaceId, PlaceView> place_views_;  // places with a camera view
  LoopCloser loops_;
  std::map<VehicleId, VehicleState> vehicles_;
  int64_t frames_ = 0;
  bool prepare_moves_ = true;       // derived-state switch, never stored
  bool defer_loop_copies_ = false;  // the same
  // CloseLoopsBeforeFrame moved the map; the next Apply says so. Never
  // stored (a checkpoint is taken after a frame, which clears it).
  bool optimized_before_frame_ = false;
};

}  // namespace topomap::engine

#endif  // TOPOMAP_CORE_ENGINE_MAP_STATE_H_
