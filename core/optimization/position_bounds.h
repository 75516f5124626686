#ifndef TOPOMAP_CORE_OPTIMIZATION_POSITION_BOUNDS_H_
#define TOPOMAP_CORE_OPTIMIZATION_POSITION_BOUNDS_H_

#include <limits>
#include <vector>

#include "core/optimization/pose_graph_2d.h"

namespace topomap::optimization {

// How well the pose graph places one node relative to the map's frame: an
// upper bound of its position and heading variances, carried along the one
// chain of constraints that places it best.
//
// A map's frame is fixed by the first place of its first vehicle; a place
// is known only as well as the constraints that join it to there. Where a
// vehicle flew over seabed its camera could not see (murky sand: no key
// points and no texture for many frames), the only constraint across the
// gap is the motion model's coast, whose variance is large: the seabed
// beyond is mapped in itself (its cells agree with each other) but its
// place in the map is uncertain by as much as the coast. A localisation
// against those cells is then exact relative to them and as wrong as the
// map there; this bound is what tells the two apart (MapState::Localize).
//
// Along a chain the variances add, and the heading's variance swings the
// position over each step's length (first order):
//   var_p' = var_p + var_p(edge) + var_h * |t(edge)|^2
//   var_h' = var_h + var_h(edge),
// with the edge's variances from the inverse of its information matrix
// (the larger of x and y; the heading's at most pi^2, an unobserved one).
// A single chain's variance bounds the graph's marginal from above
// (independent chains in parallel only shrink it), so the bound is
// conservative where several passes overlap.
struct PositionBound {
  static constexpr double kUnknown = std::numeric_limits<double>::infinity();
  double position_variance = kUnknown;  // m^2
  double heading_variance = kUnknown;   // rad^2

  bool known() const { return position_variance < kUnknown; }
};

// e^T information e of `c` at the poses of `from` and `to` (the optimiser's
// residual, se2_residual.h: the difference in `from`'s frame, the heading's
// wrapped).
double ConstraintChi2(const PoseConstraint& c, const Pose2d& from,
                      const Pose2d& to);

// `from`'s bound carried along `c`, in either direction.
PositionBound Propagate(const PositionBound& from, const PoseConstraint& c);

// The bound of every node (in input order) over the constraints, from the
// roots (roots[i]: node i is placed exactly, variance 0, like the gauge of
// OptimizePoseGraph), by Dijkstra's algorithm on the position variance. A
// loop whose chi^2 at the nodes' poses exceeds `max_loop_chi2` is left out
// (after a solve, the loops it rejected); odometry is always used. Nodes no
// chain reaches stay unknown; constraints naming unknown ids are skipped.
// Deterministic; O((nodes + constraints) log nodes).
std::vector<PositionBound> PositionBounds(
    const std::vector<PoseGraphNode>& nodes, const std::vector<bool>& roots,
    const std::vector<PoseConstraint>& constraints, double max_loop_chi2);

}  // namespace topomap::optimization

#endif  // TOPOMAP_CORE_OPTIMIZATION_POSITION_BOUNDS_H_
