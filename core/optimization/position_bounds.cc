#include "core/optimization/position_bounds.h"

#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <numbers>
#include <queue>
#include <utility>

#include "absl/container/flat_hash_map.h"

namespace topomap::optimization {
namespace {

constexpr double kMaxHeadingVariance = std::numbers::pi * std::numbers::pi;

}  // namespace

double ConstraintChi2(const PoseConstraint& c, const Pose2d& from,
                      const Pose2d& to) {
  // The optimiser's residual (se2_residual.h): the difference in `from`'s
  // frame, the heading's wrapped.
  const Pose2d seen = Between(from, to);
  const Eigen::Vector3d v(seen.x - c.measurement.x, seen.y - c.measurement.y,
                          WrapAngle(seen.heading - c.measurement.heading));
  return v.dot(c.information * v);
}

PositionBound Propagate(const PositionBound& from, const PoseConstraint& c) {
  if (!from.known()) return {};
  const Eigen::Matrix3d covariance = c.information.inverse();
  const double edge_position = std::max(covariance(0, 0), covariance(1, 1));
  const double edge_heading = std::min(covariance(2, 2), kMaxHeadingVariance);
  const double length2 =
      c.measurement.x * c.measurement.x + c.measurement.y * c.measurement.y;
  const double heading = std::min(from.heading_variance, kMaxHeadingVariance);
  PositionBound out;
  out.position_variance =
      from.position_variance + edge_position + heading * length2;
  out.heading_variance = std::min(heading + edge_heading, kMaxHeadingVariance);
  if (!std::isfinite(out.position_variance)) return {};
  return out;
}

std::vector<PositionBound> PositionBounds(
    const std::vector<PoseGraphNode>& nodes, const std::vector<bool>& roots,
    const std::vector<PoseConstraint>& constraints, double max_loop_chi2) {
  const int n = static_cast<int>(nodes.size());
  absl::flat_hash_map<int64_t, int> index;
  index.reserve(n);
  for (int i = 0; i < n; ++i) index.emplace(nodes[i].id.value(), i);
  // Arcs in both directions, in constraint order.
  std::vector<std::vector<std::pair<int, int>>> arcs(n);  // (to, constraint)
  for (int k = 0; k < static_cast<int>(constraints.size()); ++k) {
    const PoseConstraint& c = constraints[k];
    auto a = index.find(c.from.value());
    auto b = index.find(c.to.value());
    if (a == index.end() || b == index.end() || a->second == b->second) {
      continue;
    }
    if (c.kind == ConstraintKind::kLoop &&
        !(ConstraintChi2(c, nodes[a->second].pose, nodes[b->second].pose) <=
          max_loop_chi2)) {
      continue;
    }
    arcs[a->second].emplace_back(b->second, k);
    arcs[b->second].emplace_back(a->second, k);
  }
  std::vector<PositionBound> bound(n);
  using Entry = std::pair<double, int>;  // (position variance, node)
  std::priority_queue<Entry, std::vector<Entry>, std::greater<>> queue;
  for (int i = 0; i < n && i < static_cast<int>(roots.size()); ++i) {
    if (!roots[i]) continue;
    bound[i] = {0.0, 0.0};
    queue.emplace(0.0, i);
  }
  std::vector<bool> done(n, false);
  while (!queue.empty()) {
    const auto [variance, i] = queue.top();
    queue.pop();
    if (done[i]) continue;
    done[i] = true;
    for (const auto& [j, k] : arcs[i]) {
      if (done[j]) continue;
      const PositionBound next = Propagate(bound[i], constraints[k]);
      if (next.position_variance < bound[j].position_variance) {
        bound[j] = next;
        queue.emplace(next.position_variance, j);
      }
    }
  }
  return bound;
}

}  // namespace topomap::optimization
