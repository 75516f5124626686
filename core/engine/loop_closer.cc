#include "core/engine/loop_closer.h"

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"

namespace topomap::engine {

double ConstraintChi2(const optimization::PoseConstraint& c, const Pose2d& from,
                      const Pose2d& to) {
  // The optimiser's residual (core/optimization/se2_residual.h): the
  // difference in `from`'s frame, the heading's wrapped.
  const Pose2d seen = Between(from, to);
  const Eigen::Vector3d v(seen.x - c.measurement.x, seen.y - c.measurement.y,
                          WrapAngle(seen.heading - c.measurement.heading));
  return v.dot(c.information * v);
}

namespace {
constexpr double kFormat = 1.0;
constexpr size_t kHeader = 12;         // format, counters, stats, count
constexpr size_t kPerConstraint = 12;  // ids, kind, measurement, upper info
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
                           static_cast<double>(st.frame),
                           static_cast<double>(state.constraints.size())};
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
  state_.chi2_since += ConstraintChi2(constraint, from->pose, to->pose);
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

absl::StatusOr<std::optional<LoopCloser::Outcome>> LoopCloser::Optimize(
    const map::PlaceGraph& places, int64_t frame) {
  state_.chi2_since = 0.0;
  state_.loops_since = 0;
  state_.places_since = 0;
  // Places in ascending id: the problem is built in one order, so the solve
  // is the same on replay.
  std::vector<PlaceId> ids;
  ids.reserve(places.size());
  for (int s = 0; s < places.size(); ++s) ids.push_back(places.IdAt(s));
  std::sort(ids.begin(), ids.end(),
            [](PlaceId a, PlaceId b) { return a.value() < b.value(); });
  std::vector<optimization::PoseGraphNode> nodes;
  nodes.reserve(ids.size());
  for (PlaceId id : ids) nodes.push_back({id, places.place(id)->pose, false});
  std::vector<optimization::PoseConstraint> constraints;
  constraints.reserve(state_.constraints.size());
  for (const auto& c : state_.constraints) {
    if (places.place(c.from) != nullptr && places.place(c.to) != nullptr) {
      constraints.push_back(c);
    }
  }
  if (nodes.size() < 2 || constraints.empty()) return std::nullopt;

  auto solved = optimization::OptimizePoseGraph(nodes, constraints);
  if (!solved.ok()) {
    return absl::InternalError(absl::StrCat(
        "loop closure: the pose graph of ", nodes.size(), " places and ",
        constraints.size(),
        " constraints did not solve: ", solved.status().message()));
  }
  LoopClosureStats& stats = state_.stats;
  ++stats.optimizations;
  stats.loops_accepted = solved->summary.loops_accepted;
  stats.loops_rejected = solved->summary.loops_rejected;
  stats.final_cost = solved->summary.final_cost;
  stats.places_optimized = static_cast<int64_t>(nodes.size());
  stats.frame = frame;
  stats.solve_seconds = solved->summary.solve_seconds;
  auto corrections =
      optimization::PlaceCorrections::Create(nodes, solved->nodes);
  if (!corrections.ok()) return corrections.status();
  return Outcome{std::move(nodes), std::move(solved->nodes),
                 *std::move(corrections)};
}

void LoopCloser::Anchor(size_t sensor, NodeId node, PlaceId place) {
  if (anchors_.size() <= sensor) anchors_.resize(sensor + 1);
  anchors_[sensor].try_emplace(node.value(), place);
}

void LoopCloser::Forget(size_t sensor, NodeId node) {
  if (sensor < anchors_.size()) anchors_[sensor].erase(node.value());
}

std::optional<PlaceId> LoopCloser::AnchorOf(size_t sensor, NodeId node) const {
  if (sensor >= anchors_.size()) return std::nullopt;
  auto it = anchors_[sensor].find(node.value());
  if (it == anchors_[sensor].end()) return std::nullopt;
  return it->second;
}

}  // namespace topomap::engine
