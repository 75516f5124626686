#ifndef TOPOMAP_CORE_ENGINE_LOOP_CLOSER_H_
#define TOPOMAP_CORE_ENGINE_LOOP_CLOSER_H_

#include <Eigen/Core>
#include <algorithm>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <future>
#include <memory>
#include <mutex>
#include <optional>
#include <vector>

#include "absl/container/flat_hash_map.h"
#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "core/common/ids.h"
#include "core/common/pose2d.h"
#include "core/engine/engine_types.h"
#include "core/gcs/growing_cell_structures.h"
#include "core/map/place_graph.h"
#include "core/optimization/place_corrections.h"
#include "core/optimization/pose_graph_2d.h"
#include "core/optimization/position_bounds.h"

namespace topomap::engine {

// Everything of the loop closer that the next frame depends on: part of the
// map's snapshot. The cell anchors are not here: they follow from the
// places' node links (LoopCloser::RestoreAnchors).
// A solve running in the background (LoopCloser::Start): what it copied,
// and when its result is applied. Everything it solves is fixed by these
// numbers and the map's state (places do not move until it is applied, and
// constraints are only appended), so a restored map starts it again and
// gets the same result.
struct PendingSolve {
  int64_t started_frame = 0;  // MapState::frames() when it was copied
  // Applied at the start of the frame that finds this many frames applied
  // before it (the same frame on replay, whatever the solve's wall time).
  int64_t apply_frame = 0;
  int64_t place_bound = 0;  // the places below this id were copied ...
  int64_t constraints = 0;  // ... and the first this many constraints
};

struct LoopClosureState {
  std::vector<optimization::PoseConstraint> constraints;  // in added order
  // Since the last optimisation: the chi^2 of the edges added, against the
  // poses they were added at; loop edges and places added.
  double chi2_since = 0.0;
  int64_t loops_since = 0;
  int64_t places_since = 0;
  LoopClosureStats stats;
  std::optional<PendingSolve> pending;
};

// The place graph as a pose graph (issue 15): the relative-pose constraints
// of every place (odometry from the vehicle's previous place, a loop edge
// from each localisation against the map), when to optimise them, and which
// place each cell is tied to so that the cells move with the places.
//
// The solve runs off the map's lock: Start copies the graph and the cell
// anchors (under the caller's lock, O(places + constraints + cells), flat
// copies), or StartDeferred records it and CopyStep copies the same later,
// a step per reader-lock hold of the caller's, and solves it on a thread
// of its own while frames keep flowing,
// working out there the cells' moves too; the frame `apply_frame` collects
// it (Finish, waiting if it is not done yet) and MapState moves the map
// then, taking the prepared move of every cell still where it was.
// Both points are frame counts, so replaying the same frames gives the same
// map bit for bit. MapState owns one per map and applies the corrections
// (MapState::CloseLoops).
//
// Thread-compatible, like MapState (the background solve shares nothing).
// Move-only; destroying it waits for a running solve.
class LoopCloser {
 public:
  explicit LoopCloser(const LoopClosureOptions& options) : options_(options) {}
  LoopCloser(LoopCloser&&) = default;
  LoopCloser& operator=(LoopCloser&&) = default;
  ~LoopCloser();

  // Frames between a solve's start and its application: one, plus one per
  // this many places, so that a solve (about 60 us per place on this
  // project's 2-core machine) is done before the frame that applies it at
  // 20 frames a second with room to spare.
  static constexpr int64_t kPlacesPerDelayFrame = 250;

  // Records a constraint whose places exist in `places`; its chi^2 at the
  // present poses counts towards the next optimisation (Due).
  void Add(const optimization::PoseConstraint& constraint,
           const map::PlaceGraph& places);
  // A place was added (one per place, after its constraints).
  void PlaceAdded() { ++state_.places_since; }
  // No constraint leads into `place` (a vehicle's first place, or one laid
  // at a pose prior): a root of the position bounds, exact like the
  // optimiser's gauge.
  void AddRoot(PlaceId place) { bounds_[place.value()] = {0.0, 0.0}; }

  // The bound of `place`'s position standard deviation in the map's frame,
  // metres (optimization/position_bounds.h): recomputed over the whole graph
  // by each optimisation (off the lock, with the loops it rejected left out)
  // and on Restore, and carried along each constraint added in between.
  // nullopt when no chain of constraints joins the place to a root. Derived
  // state: never stored, and nothing of the map depends on it.
  std::optional<double> PositionSigma(PlaceId place) const;

  // Whether to optimise now: a loop edge arrived since the last
  // optimisation, the edges since then disagree with the graph by at least
  // options.trigger_chi2, and at least options.min_new_place_fraction of
  // the map's `places` are new since then (so the solves' cost per place
  // stays flat as the map grows).
  bool Due(int places) const;

  // Every sensor's cells as they are now (GrowingCellStructures::
  // ExportPositions, by sensor index), for the solve to work out their moves
  // with it; empty for none.
  using CellPositions =
      std::vector<std::vector<gcs::GrowingCellStructures::PositionMove>>;

  // Starts optimising every place of `places` against the constraints in
  // the background, `frame` frames into the map (MapState::frames()), and
  // resets the counters of Due. No-op while a solve is pending. With the
  // solve, the background thread works out every cell of `cells` that has
  // an anchor: its move by that anchor's correction (CellDelta), from its
  // position now, on a copy of the anchors taken here (Outcome::cells).
  void Start(const map::PlaceGraph& places, int64_t frame,
             CellPositions cells = {});
  // Start without the copies: only the pending solve's numbers are
  // recorded (what the solve sees is fixed by them and the map, whenever it
  // is copied: places do not move until it is applied, constraints are only
  // appended, and the cells' moves are a cache, see Outcome::cells). The
  // graph, the anchors and the cells of `sensors` sensors are then copied
  // by CopyStep, a step per call, each under a reader lock of the caller's
  // own (docs/ARCHITECTURE.md, "Off the write lock"); a Finish that comes
  // first copies the graph itself and takes the cells fed so far.
  void StartDeferred(const map::PlaceGraph& places, int64_t frame,
                     size_t sensors);
  // Whether a deferred solve's copy is not done (CopyStep has more to do).
  bool copy_pending() const;
  // One step of a deferred solve's copy, with the map under a reader lock
  // (or exclusive access): the first launches the solve on a copy of the
  // graph and the anchors, each later one appends a slice of up to
  // `max_cells` cells of one sensor to what its thread prepares moves for,
  // from `export_slice(sensor, first_slot, max_cells, out)` (which appends
  // the live cells from slot `first_slot` on to `out` and returns the slot
  // to go on from, -1 at the end: GrowingCellStructures::ExportPositions).
  // Returns true once nothing is left (or nothing was deferred). Const:
  // callers under one reader lock may call it concurrently (a mutex of its
  // own orders them); Finish waits for none of it. A slice is exported into
  // `*spare` when given (emptied first; its capacity, at least max_cells,
  // allocated and touched by the caller with no lock held, so that the
  // slice's hold does not page fresh memory in), which it takes.
  using ExportSlice = std::function<int(
      size_t sensor, int first_slot, int max_cells,
      std::vector<gcs::GrowingCellStructures::PositionMove>* out)>;
  bool CopyStep(const map::PlaceGraph& places, int max_cells,
                const ExportSlice& export_slice,
                std::vector<gcs::GrowingCellStructures::PositionMove>* spare =
                    nullptr) const;
  bool pending() const { return state_.pending.has_value(); }
  // Whether the pending solve has finished, so that Finish returns without
  // waiting (for benchmarks: nothing of the map may depend on it, as it
  // depends on wall time).
  bool solve_ready() const;
  // Whether the frame that finds `frames` applied before it collects the
  // pending solve.
  bool DueToApply(int64_t frames) const {
    return state_.pending && frames >= state_.pending->apply_frame;
  }
  // Waits for the pending solve and returns the corrections it gives, or
  // nullopt when there was nothing to optimise (fewer than two places, no
  // constraint between copied places) or the solver failed (the map stays
  // as it is; the next trigger tries again). Clears the pending solve and
  // updates stats().
  struct Outcome {
    PendingSolve solve;
    std::vector<optimization::PoseGraphNode> after;
    optimization::PlaceCorrections corrections;
    // The cells given to Start, each with its move `prepared` when it had
    // an anchor the solve corrects: a cache for GrowingCellStructures::
    // MovePositions, which takes a move only for a cell still where it was.
    CellPositions cells;
    // By sensor index as `cells`: the spatial grid of those cells at their
    // prepared positions (GrowingCellStructures::GridAfter, in the buckets
    // SetGridBucket gave), for MovePositions to swap in; none for a sensor
    // without cells or without a bucket.
    std::vector<std::optional<gcs::SpatialGrid>> grids;
  };
  // `places` (the map's) is needed only for a deferred solve whose copy
  // never started.
  std::optional<Outcome> Finish(const map::PlaceGraph* places = nullptr);

  // How a cell at `position` anchored at `anchor` moves: C_anchor x - x,
  // nullopt if `anchor` has no correction. The one formula for a move
  // prepared off the lock and one worked out under it, so that both give
  // the same bits.
  static std::optional<Eigen::Vector2d> CellDelta(
      const optimization::PlaceCorrections& corrections, PlaceId anchor,
      const Eigen::Vector2d& position);

  // The bucket size of the spatial grid of sensor `sensor`'s cells
  // (GrowingCellStructures::index_bucket()), for the solve's thread to
  // build the grid of the moved cells (Outcome::grids); a sensor without
  // one gets no grid. Derived state, like the grid.
  void SetGridBucket(size_t sensor, double bucket_m);

  // Cell anchors, per sensor index: the first place that observed the cell
  // (it shares the drift of the poses it was laid from). Anchor keeps an
  // existing anchor.
  void Anchor(size_t sensor, NodeId node, PlaceId place);
  void Forget(size_t sensor, NodeId node);
  std::optional<PlaceId> AnchorOf(size_t sensor, NodeId node) const;
  // Rebuilds the anchors from the places' node links (ascending place id),
  // keeping only cells for which `exists(sensor, node)`.
  template <typename Exists>
  void RestoreAnchors(const map::PlaceGraph& places,
                      const std::vector<SensorId>& sensor_ids, Exists exists);

  const LoopClosureState& state() const { return state_; }
  // The state of a snapshot; a pending solve in it starts again from
  // `places` (the restored map's, with the same places and poses as when
  // it was first started), preparing the moves of `cells` (as Start) with
  // the anchors as they are (RestoreAnchors first).
  void Restore(LoopClosureState state, const map::PlaceGraph& places,
               CellPositions cells = {});
  const LoopClosureOptions& options() const { return options_; }

 private:
  struct Solved {
    std::vector<optimization::PoseGraphNode> after;
    std::vector<optimization::PositionBound> bounds;  // as `after`
    absl::StatusOr<optimization::PlaceCorrections> corrections;
    optimization::PoseGraphSummary summary;
    CellPositions cells;  // with their moves prepared
    std::vector<std::optional<gcs::SpatialGrid>> grids;  // as Outcome's
  };
  // The cells a solve prepares moves for, fed by CopyStep while it runs:
  // its thread takes them once `closed` (every slice in, or Finish came).
  struct CellFeed {
    std::mutex mu;
    std::condition_variable cv;
    CellPositions cells;  // by sensor index
    // CopyStep's slices by sensor, in order; the solve's thread appends
    // them to `cells` (off the lock: the copy under it is only the slice).
    std::vector<
        std::vector<std::vector<gcs::GrowingCellStructures::PositionMove>>>
        slices;
    size_t sensor = 0;  // the next slice's sensor and first slot
    int next_slot = 0;
    bool closed = false;
  };
  // What a deferred solve's copy has done, guarded by `mu` (CopyStep runs
  // under the caller's reader lock, so it is const and this mutable).
  struct Launcher {
    std::mutex mu;
    bool deferred = false;  // StartDeferred, not launched yet
    size_t sensors = 0;     // whose cells to feed
    std::shared_ptr<CellFeed> feed;
    std::future<absl::StatusOr<Solved>> job;
    // Closes the feed, so that the job (whose future waits for it) ends.
    ~Launcher();
  };
  // Copies what `state_.pending` names (and the anchors of `sensors`
  // sensors' cells) and solves it on its own thread, which prepares the
  // moves of the cells in `feed` once it is closed.
  void Launch(const map::PlaceGraph& places, size_t sensors,
              std::shared_ptr<CellFeed> feed) const;
  // Closes the feed and waits for the solve, if one runs.
  void Settle() const;
  // Extends the bounds of c's places by c (one step each way).
  void Relax(const optimization::PoseConstraint& c);
  // Every place's bound over the whole graph.
  void RecomputeBounds(const map::PlaceGraph& places);

  LoopClosureOptions options_;
  LoopClosureState state_;
  // The running solve (its job valid while pending) and a deferred copy's
  // progress; a pointer so that LoopCloser stays movable.
  std::unique_ptr<Launcher> launch_ = std::make_unique<Launcher>();
  // By sensor, then by cell id (ids are dense: a counter, never reused),
  // the anchor's place id or kNoAnchor: an array, so that a solve's copy
  // is one memcpy and a look-up one index.
  static constexpr int64_t kNoAnchor = -1;
  std::vector<std::vector<int64_t>> anchors_;
  std::vector<double> grid_buckets_;  // by sensor, 0 for none
  absl::flat_hash_map<int64_t, optimization::PositionBound> bounds_;
};

// A flat array for the store, and back: InvalidArgument for a wrong length,
// a non-finite value or a bad constraint (ids, kind, information that is
// not symmetric positive definite).
std::vector<double> EncodeLoopClosureState(const LoopClosureState& state);
absl::StatusOr<LoopClosureState> DecodeLoopClosureState(
    absl::Span<const double> v);

template <typename Exists>
void LoopCloser::RestoreAnchors(const map::PlaceGraph& places,
                                const std::vector<SensorId>& sensor_ids,
                                Exists exists) {
  anchors_.assign(sensor_ids.size(), {});
  std::vector<PlaceId> ids;
  ids.reserve(places.size());
  for (int s = 0; s < places.size(); ++s) ids.push_back(places.IdAt(s));
  std::sort(ids.begin(), ids.end(),
            [](PlaceId a, PlaceId b) { return a.value() < b.value(); });
  for (PlaceId id : ids) {
    for (const auto& [sensor, node] : places.place(id)->observed_nodes) {
      for (size_t i = 0; i < sensor_ids.size(); ++i) {
        if (sensor_ids[i] == sensor && exists(i, node)) Anchor(i, node, id);
      }
    }
  }
}

}  // namespace topomap::engine

#endif  // TOPOMAP_CORE_ENGINE_LOOP_CLOSER_H_
