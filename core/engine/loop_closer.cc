#include "core/engine/loop_closer.h"

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>

#include "absl/container/flat_hash_set.h"
#include "absl/strings/str_cat.h"
#include "core/common/status_macros.h"

namespace topomap::engine {

namespace {
constexpr double kFormat = 1.0;
constexpr size_t kHeader = 17;  // format, counters, stats, pending, count
constexpr size_t kPerConstraint = 12;  // ids, kind, measurement, upper info

// The places of `places` below `bound`, ascending, as optimiser nodes, and
// which of them are roots of the position bounds: the places no constraint
// of `constraints` leads into (each constraint goes from an older place to
// the one it was added with), whose pose came from outside the graph: a
// vehicle's first place, or one laid at a pose prior.
void CopyPlaces(const map::PlaceGraph& places, int64_t bound,
                absl::Span<const optimization::PoseConstraint> constraints,
                std::vector<optimization::PoseGraphNode>* nodes,
                std::vector<bool>* roots) {
  std::vector<PlaceId> ids;
  ids.reserve(places.size());
  for (int s = 0; s < places.size(); ++s) {
    if (places.IdAt(s).value() < bound) ids.push_back(places.IdAt(s));
  }
  std::sort(ids.begin(), ids.end(),
            [](PlaceId a, PlaceId b) { return a.value() < b.value(); });
  absl::flat_hash_set<int64_t> joined;
  for (const auto& c : constraints) joined.insert(c.to.value());
  nodes->clear();
  nodes->reserve(ids.size());
  roots->assign(ids.size(), false);
  for (size_t i = 0; i < ids.size(); ++i) {
    nodes->push_back({ids[i], places.place(ids[i])->pose, false});
    (*roots)[i] = !joined.contains(ids[i].value());
  }
}

}  // namespace

std::vector<double> EncodeLoopClosureState(const LoopClosureState& state) {
  const LoopClosureStats& st = state.stats;
  std::vector<double> v = {kFormat,
                           state.chi2_since,
                           static_cast<double>(state.loops_since),
                           static_cast<double>(state.places_since),
                           static_cast<double>(st.optimizations),
                           static_cast<double>(st.loop_constraints),
                           static_cast<double>(st.loops_accepted),
                           static_cast<double>(st.loops_rejected),
                           st.final_cost,
                           static_cast<double>(st.places_optimized),
                           static_cast<double>(st.frame)};
  const PendingSolve pending = state.pending.value_or(PendingSolve{});
  v.insert(v.end(), {state.pending ? 1.0 : 0.0,
                     static_cast<double>(pending.started_frame),
                     static_cast<double>(pending.apply_frame),
                     static_cast<double>(pending.place_bound),
                     static_cast<double>(pending.constraints),
                     static_cast<double>(state.constraints.size())});
  v.reserve(kHeader + kPerConstraint * state.constraints.size());
  for (const auto& c : state.constraints) {
    const Eigen::Matrix3d& i = c.information;
    v.insert(v.end(),
             {static_cast<double>(c.from.value()),
              static_cast<double>(c.to.value()), static_cast<double>(c.kind),
              c.measurement.x, c.measurement.y, c.measurement.heading, i(0, 0),
              i(0, 1), i(0, 2), i(1, 1), i(1, 2), i(2, 2)});
  }
  return v;
}

absl::StatusOr<LoopClosureState> DecodeLoopClosureState(
    absl::Span<const double> v) {
  if (v.size() < kHeader || v[0] != kFormat) {
    return absl::InvalidArgumentError(
        "loop closure state: not a format-1 array");
  }
  for (double x : v) {
    if (!std::isfinite(x)) {
      return absl::InvalidArgumentError("loop closure state is not finite");
    }
  }
  const double count = v[kHeader - 1];
  if (count < 0 || v.size() != kHeader + kPerConstraint * count) {
    return absl::InvalidArgumentError(absl::StrCat("loop closure state has ",
                                                   v.size(), " values for ",
                                                   count, " constraints"));
  }
  for (size_t k = 1; k < kHeader; ++k) {
    if (v[k] < 0) {
      return absl::InvalidArgumentError("loop closure counter out of range");
    }
  }
  LoopClosureState state;
  state.chi2_since = v[1];
  state.loops_since = static_cast<int64_t>(v[2]);
  state.places_since = static_cast<int64_t>(v[3]);
  LoopClosureStats& st = state.stats;
  st.optimizations = static_cast<int64_t>(v[4]);
  st.loop_constraints = static_cast<int64_t>(v[5]);
  st.loops_accepted = static_cast<int64_t>(v[6]);
  st.loops_rejected = static_cast<int64_t>(v[7]);
  st.final_cost = v[8];
  st.places_optimized = static_cast<int64_t>(v[9]);
  st.frame = static_cast<int64_t>(v[10]);
  if (v[11] != 0.0) {
    PendingSolve& p = state.pending.emplace();
    p.started_frame = static_cast<int64_t>(v[12]);
    p.apply_frame = static_cast<int64_t>(v[13]);
    p.place_bound = static_cast<int64_t>(v[14]);
    p.constraints = static_cast<int64_t>(v[15]);
    if (p.apply_frame <= p.started_frame || p.constraints > count) {
      return absl::InvalidArgumentError(
          "loop closure state: a pending solve out of range");
    }
  }
  for (size_t at = kHeader; at < v.size(); at += kPerConstraint) {
    const double* p = v.data() + at;
    if (p[0] < 1 || p[1] < 1 || p[0] == p[1] || (p[2] != 0 && p[2] != 1)) {
      return absl::InvalidArgumentError(absl::StrCat(
          "loop closure constraint ", (at - kHeader) / kPerConstraint,
          " has bad places or kind"));
    }
    optimization::PoseConstraint c;
    c.from = PlaceId(static_cast<int64_t>(p[0]));
    c.to = PlaceId(static_cast<int64_t>(p[1]));
    c.kind = static_cast<optimization::ConstraintKind>(static_cast<int>(p[2]));
    c.measurement = {p[3], p[4], p[5]};
    c.information << p[6], p[7], p[8], p[7], p[9], p[10], p[8], p[10], p[11];
    Eigen::LLT<Eigen::Matrix3d> llt(c.information);
    if (llt.info() != Eigen::Success) {
      return absl::InvalidArgumentError(absl::StrCat(
          "loop closure constraint ", (at - kHeader) / kPerConstraint,
          " has an information matrix that is not positive definite"));
    }
    state.constraints.push_back(c);
  }
  return state;
}

void LoopCloser::Add(const optimization::PoseConstraint& constraint,
                     const map::PlaceGraph& places) {
  const map::Place* from = places.place(constraint.from);
  const map::Place* to = places.place(constraint.to);
  if (from == nullptr || to == nullptr) return;
  state_.constraints.push_back(constraint);
  state_.chi2_since +=
      optimization::ConstraintChi2(constraint, from->pose, to->pose);
  Relax(constraint);
  if (constraint.kind == optimization::ConstraintKind::kLoop) {
    ++state_.loops_since;
    ++state_.stats.loop_constraints;
  }
}

bool LoopCloser::Due(int places) const {
  if (!options_.enabled || state_.loops_since == 0) return false;
  if (state_.chi2_since < options_.trigger_chi2) return false;
  const double needed =
      std::max(1.0, std::floor(options_.min_new_place_fraction * places));
  return static_cast<double>(state_.places_since) >= needed;
}

LoopCloser::~LoopCloser() {
  if (launch_ != nullptr) Settle();
}

LoopCloser::Launcher::~Launcher() {
  if (feed == nullptr) return;
  std::lock_guard lock(feed->mu);
  feed->closed = true;
  feed->cv.notify_all();
}

void LoopCloser::Settle() const {
  std::lock_guard lock(launch_->mu);
  if (launch_->feed != nullptr) {
    std::lock_guard feed_lock(launch_->feed->mu);
    launch_->feed->closed = true;
    launch_->feed->cv.notify_all();
  }
  if (launch_->job.valid()) launch_->job.wait();
}

namespace {
// A feed already closed, holding `cells` (every one the solve gets).
template <typename Feed, typename Cells>
std::shared_ptr<Feed> ClosedFeed(Cells cells) {
  auto feed = std::make_shared<Feed>();
  feed->cells = std::move(cells);
  feed->closed = true;
  return feed;
}
}  // namespace

void LoopCloser::Start(const map::PlaceGraph& places, int64_t frame,
                       CellPositions cells) {
  if (state_.pending) return;
  StartDeferred(places, frame, 0);
  const size_t sensors = cells.size();
  std::lock_guard lock(launch_->mu);
  launch_->deferred = false;
  Launch(places, sensors, ClosedFeed<CellFeed>(std::move(cells)));
}

void LoopCloser::StartDeferred(const map::PlaceGraph& places, int64_t frame,
                               size_t sensors) {
  if (state_.pending) return;
  state_.chi2_since = 0.0;
  state_.loops_since = 0;
  state_.places_since = 0;
  PendingSolve solve;
  solve.started_frame = frame;
  solve.apply_frame = frame + 1 + places.size() / kPlacesPerDelayFrame;
  solve.place_bound = places.next_id();
  solve.constraints = static_cast<int64_t>(state_.constraints.size());
  state_.pending = solve;
  std::lock_guard lock(launch_->mu);
  launch_->deferred = true;
  launch_->sensors = sensors;
}

bool LoopCloser::copy_pending() const {
  std::lock_guard lock(launch_->mu);
  if (!state_.pending) return false;
  if (launch_->deferred) return true;
  if (launch_->feed == nullptr) return false;
  std::lock_guard feed_lock(launch_->feed->mu);
  return !launch_->feed->closed;
}

bool LoopCloser::CopyStep(
    const map::PlaceGraph& places, int max_cells,
    const ExportSlice& export_slice,
    std::vector<gcs::GrowingCellStructures::PositionMove>* spare) const {
  std::lock_guard lock(launch_->mu);
  if (!state_.pending) return true;
  if (launch_->deferred) {
    // The graph and the anchors: O(places + constraints + cells / 8 bytes),
    // flat copies. The cells follow a slice per call.
    launch_->deferred = false;
    auto feed = std::make_shared<CellFeed>();
    feed->cells.resize(launch_->sensors);
    feed->slices.resize(launch_->sensors);
    feed->closed = launch_->sensors == 0;
    Launch(places, launch_->sensors, feed);
    return feed->closed;
  }
  if (launch_->feed == nullptr) return true;
  CellFeed& feed = *launch_->feed;
  std::lock_guard feed_lock(feed.mu);
  if (feed.closed) return true;
  if (feed.sensor < feed.cells.size()) {
    std::vector<gcs::GrowingCellStructures::PositionMove> slice;
    if (spare != nullptr) slice = std::move(*spare);
    slice.clear();
    const int next =
        export_slice(feed.sensor, feed.next_slot, max_cells, &slice);
    feed.slices[feed.sensor].push_back(std::move(slice));
    if (next < 0) {
      ++feed.sensor;
      feed.next_slot = 0;
    } else {
      feed.next_slot = next;
    }
  }
  if (feed.sensor >= feed.cells.size()) {
    feed.closed = true;
    feed.cv.notify_all();
  }
  return feed.closed;
}

bool LoopCloser::solve_ready() const {
  std::lock_guard lock(launch_->mu);
  return launch_->job.valid() &&
         launch_->job.wait_for(std::chrono::seconds(0)) ==
             std::future_status::ready;
}

std::optional<Eigen::Vector2d> LoopCloser::CellDelta(
    const optimization::PlaceCorrections& corrections, PlaceId anchor,
    const Eigen::Vector2d& position) {
  auto moved = corrections.Apply(anchor, position);
  if (!moved.ok()) return std::nullopt;
  return Eigen::Vector2d(*moved - position);
}

void LoopCloser::Launch(const map::PlaceGraph& places, size_t sensors,
                        std::shared_ptr<CellFeed> feed) const {
  const PendingSolve& solve = *state_.pending;
  // Places in ascending id and constraints in added order: the problem is
  // built in one order, so the solve is the same on replay.
  std::vector<optimization::PoseConstraint> constraints;
  constraints.reserve(solve.constraints);
  for (int64_t k = 0; k < solve.constraints; ++k) {
    const auto& c = state_.constraints[k];
    if (c.from.value() < solve.place_bound &&
        c.to.value() < solve.place_bound && places.place(c.from) != nullptr &&
        places.place(c.to) != nullptr) {
      constraints.push_back(c);
    }
  }
  std::vector<optimization::PoseGraphNode> nodes;
  std::vector<bool> roots;
  CopyPlaces(places, solve.place_bound, constraints, &nodes, &roots);
  // The anchors of the sensors whose cells come along: a copy, since the
  // frames go on anchoring cells while it solves.
  std::vector<std::vector<int64_t>> anchors(
      anchors_.begin(), anchors_.begin() + std::min(anchors_.size(), sensors));
  std::vector<double> buckets(
      grid_buckets_.begin(),
      grid_buckets_.begin() + std::min(grid_buckets_.size(), sensors));
  launch_->feed = feed;
  launch_->job = std::async(
      std::launch::async,
      [nodes = std::move(nodes), roots = std::move(roots),
       constraints = std::move(constraints), anchors = std::move(anchors),
       buckets = std::move(buckets),
       feed = std::move(feed)]() mutable -> absl::StatusOr<Solved> {
        // The cells, once every slice is in or Finish gave up waiting for
        // the rest: whichever cells came, a prepared move is only a cache.
        auto take_cells = [&feed] {
          std::unique_lock lock(feed->mu);
          feed->cv.wait(lock, [&] { return feed->closed; });
          CellPositions cells = std::move(feed->cells);
          for (size_t i = 0; i < feed->slices.size() && i < cells.size(); ++i) {
            size_t total = cells[i].size();
            for (const auto& slice : feed->slices[i]) total += slice.size();
            cells[i].reserve(total);
            for (const auto& slice : feed->slices[i]) {
              cells[i].insert(cells[i].end(), slice.begin(), slice.end());
            }
          }
          feed->slices.clear();
          return cells;
        };
        if (nodes.size() < 2 || constraints.empty()) {
          take_cells();
          return absl::FailedPreconditionError("nothing to optimise");
        }
        absl::StatusOr<optimization::PoseGraphResult> optimized =
            optimization::OptimizePoseGraph(nodes, constraints);
        CellPositions cells = take_cells();
        if (!optimized.ok()) return optimized.status();
        optimization::PoseGraphResult& solved = *optimized;
        auto corrections =
            optimization::PlaceCorrections::Create(nodes, solved.nodes);
        // At the solution, the loops it rejected disagree with the poses by
        // more than the gate it judged them by.
        auto bounds = optimization::PositionBounds(
            solved.nodes, roots, constraints,
            optimization::PoseGraphOptions{}.loop_chi2_gate);
        // Each anchored cell's move from where it was at the start; a cell
        // without an anchor goes to the place nearest it when the result is
        // applied (among the places there are then), under the lock.
        if (corrections.ok()) {
          for (size_t i = 0; i < anchors.size() && i < cells.size(); ++i) {
            const std::vector<int64_t>& anchor = anchors[i];
            for (auto& m : cells[i]) {
              const size_t id = static_cast<size_t>(m.id.value());
              if (id >= anchor.size() || anchor[id] == kNoAnchor) continue;
              if (auto delta =
                      CellDelta(*corrections, PlaceId(anchor[id]), m.from)) {
                m.delta = *delta;
                m.prepared = true;
              }
            }
          }
        }
        // The cells' spatial grid after the move, so that the frame that
        // applies it swaps the grid in instead of re-filing every cell
        // (most of them change buckets) under the lock.
        std::vector<std::optional<gcs::SpatialGrid>> grids(cells.size());
        if (corrections.ok()) {
          for (size_t i = 0; i < cells.size() && i < buckets.size(); ++i) {
            if (buckets[i] > 0.0 && !cells[i].empty()) {
              grids[i] =
                  gcs::GrowingCellStructures::GridAfter(cells[i], buckets[i]);
            }
          }
        }
        return Solved{std::move(solved.nodes), std::move(bounds),
                      std::move(corrections),  solved.summary,
                      std::move(cells),        std::move(grids)};
      });
}

std::optional<LoopCloser::Outcome> LoopCloser::Finish(
    const map::PlaceGraph* places) {
  if (!state_.pending) return std::nullopt;
  {
    std::lock_guard lock(launch_->mu);
    if (launch_->deferred) {
      // Nobody copied it yet: the graph now, no cells (all worked out by
      // the caller). The same solve as a copy taken earlier.
      launch_->deferred = false;
      if (places == nullptr) std::abort();  // a deferred solve needs them
      Launch(*places, launch_->sensors, ClosedFeed<CellFeed>(CellPositions()));
    }
  }
  Settle();  // the slices not fed are given up
  const PendingSolve solve = *state_.pending;
  state_.pending.reset();
  absl::StatusOr<Solved> solved;
  {
    std::lock_guard lock(launch_->mu);
    solved = launch_->job.get();
    launch_->feed.reset();
  }
  if (!solved.ok() || !solved->corrections.ok()) return std::nullopt;
  LoopClosureStats& stats = state_.stats;
  ++stats.optimizations;
  stats.loops_accepted = solved->summary.loops_accepted;
  stats.loops_rejected = solved->summary.loops_rejected;
  stats.final_cost = solved->summary.final_cost;
  stats.places_optimized = static_cast<int64_t>(solved->after.size());
  stats.frame = solve.started_frame;
  stats.solve_seconds = solved->summary.solve_seconds;
  // The solve's bounds for the places it saw, then what was added since.
  for (size_t i = 0; i < solved->after.size(); ++i) {
    bounds_[solved->after[i].id.value()] = solved->bounds[i];
  }
  for (size_t k = solve.constraints; k < state_.constraints.size(); ++k) {
    Relax(state_.constraints[k]);
  }
  return Outcome{solve, std::move(solved->after),
                 *std::move(solved->corrections), std::move(solved->cells),
                 std::move(solved->grids)};
}

void LoopCloser::Restore(LoopClosureState state, const map::PlaceGraph& places,
                         CellPositions cells) {
  Settle();
  state_ = std::move(state);
  RecomputeBounds(places);
  std::lock_guard lock(launch_->mu);
  launch_->deferred = false;
  launch_->feed.reset();
  if (state_.pending) {
    const size_t sensors = cells.size();
    Launch(places, sensors, ClosedFeed<CellFeed>(std::move(cells)));
  }
}

void LoopCloser::Relax(const optimization::PoseConstraint& c) {
  auto from = bounds_.find(c.from.value());
  auto to = bounds_.find(c.to.value());
  const optimization::PositionBound a =
      from == bounds_.end() ? optimization::PositionBound{} : from->second;
  const optimization::PositionBound b =
      to == bounds_.end() ? optimization::PositionBound{} : to->second;
  const optimization::PositionBound forward = optimization::Propagate(a, c);
  const optimization::PositionBound backward = optimization::Propagate(b, c);
  if (forward.position_variance < b.position_variance) {
    bounds_[c.to.value()] = forward;
  }
  if (backward.position_variance < a.position_variance) {
    bounds_[c.from.value()] = backward;
  }
}

void LoopCloser::RecomputeBounds(const map::PlaceGraph& places) {
  std::vector<optimization::PoseGraphNode> nodes;
  std::vector<bool> roots;
  CopyPlaces(places, places.next_id(), state_.constraints, &nodes, &roots);
  const auto bounds = optimization::PositionBounds(
      nodes, roots, state_.constraints,
      optimization::PoseGraphOptions{}.loop_chi2_gate);
  bounds_.clear();
  bounds_.reserve(nodes.size());
  for (size_t i = 0; i < nodes.size(); ++i) {
    if (bounds[i].known()) bounds_[nodes[i].id.value()] = bounds[i];
  }
}

std::optional<double> LoopCloser::PositionSigma(PlaceId place) const {
  auto it = bounds_.find(place.value());
  if (it == bounds_.end() || !it->second.known()) return std::nullopt;
  return std::sqrt(it->second.position_variance);
}

void LoopCloser::SetGridBucket(size_t sensor, double bucket_m) {
  if (grid_buckets_.size() <= sensor) grid_buckets_.resize(sensor + 1, 0.0);
  grid_buckets_[sensor] = bucket_m;
}

void LoopCloser::Anchor(size_t sensor, NodeId node, PlaceId place) {
  if (node.value() < 0) return;
  if (anchors_.size() <= sensor) anchors_.resize(sensor + 1);
  std::vector<int64_t>& anchors = anchors_[sensor];
  const size_t id = static_cast<size_t>(node.value());
  if (anchors.size() <= id) {
    // Geometric growth: cells are anchored in about ascending id.
    anchors.reserve(std::max(id + 1, 2 * anchors.size()));
    anchors.resize(id + 1, kNoAnchor);
  }
  if (anchors[id] == kNoAnchor) anchors[id] = place.value();
}

void LoopCloser::Forget(size_t sensor, NodeId node) {
  if (sensor >= anchors_.size() || node.value() < 0) return;
  const size_t id = static_cast<size_t>(node.value());
  if (id < anchors_[sensor].size()) anchors_[sensor][id] = kNoAnchor;
}

std::optional<PlaceId> LoopCloser::AnchorOf(size_t sensor, NodeId node) const {
  if (sensor >= anchors_.size() || node.value() < 0) return std::nullopt;
  const size_t id = static_cast<size_t>(node.value());
  if (id >= anchors_[sensor].size() || anchors_[sensor][id] == kNoAnchor) {
    return std::nullopt;
  }
  return PlaceId(anchors_[sensor][id]);
}

}  // namespace topomap::engine
