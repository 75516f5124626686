#ifndef TOPOMAP_CORE_OPTIMIZATION_POSE_GRAPH_2D_H_
#define TOPOMAP_CORE_OPTIMIZATION_POSE_GRAPH_2D_H_

#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "absl/status/statusor.h"
#include "core/common/ids.h"
#include "core/common/pose2d.h"
#include "core/optimization/pose_graph_options.h"

namespace topomap::optimization {

// The place graph (the localisation space of Leivas et al., "Sensor Fusion
// based on Multi-Self-Organizing Maps for SLAM", section II.B) seen as a 2D
// pose graph: every place is an SE(2) pose, every edge a relative-pose
// measurement with its information matrix. OptimizePoseGraph finds the poses
// that best agree with all measurements (maximum likelihood under Gaussian
// noise, Kümmerle et al., "g2o", ICRA 2011), with Ceres Solver, while an
// odometry consistency check, a switch per loop edge (Suenderhauf and
// Protzel, "Switchable Constraints for Robust Pose Graph SLAM", IROS 2012)
// and a robust loss keep one wrong loop closure from folding the map.

// A place to optimise. `fixed` poses are held constant; see OptimizePoseGraph
// for the gauge.
struct PoseGraphNode {
  PlaceId id;
  Pose2d pose;
  bool fixed = false;
};

enum class ConstraintKind : uint8_t {
  kOdometry,  // consecutive places of one vehicle: trusted, never switched
  kLoop,      // a revisit (same or another vehicle): may be wrong
};

// A measurement of `to`'s pose in the body frame of `from`, i.e. of
// Between(pose(from), pose(to)) (core/common/pose2d.h), with the inverse of
// its covariance. Information is ordered (x, y, heading), in 1/m^2, 1/(m
// rad) and 1/rad^2; it must be finite, symmetric and positive definite.
struct PoseConstraint {
  PlaceId from;
  PlaceId to;
  Pose2d measurement;
  Eigen::Matrix3d information = Eigen::Matrix3d::Identity();
  ConstraintKind kind = ConstraintKind::kOdometry;
};

// What became of one loop edge.
struct LoopClosureReport {
  int constraint_index = -1;  // into the input's constraints
  // chi^2 of the loop against the odometry chain joining its two places
  // (odometry_chain_check.h), before any solve; -1 when no chain of one
  // vehicle's forward odometry edges joins them (e.g. two vehicles).
  double odometry_chi2 = -1.0;
  // The switch where the loop was judged (the switched solve's solution),
  // in [0, 1]; 1 when switches are off, 0 when the odometry ruled it out.
  double switch_value = 1.0;
  // e^T information e of the loop's own (unswitched) error, where it was
  // judged and at the returned poses.
  double chi2_judged = 0.0;
  double chi2_final = 0.0;
  bool accepted = false;
};

struct PoseGraphSummary {
  double initial_cost = 0.0;  // of the first solve: half the sum of squares
  double final_cost = 0.0;    // of the last solve
  int iterations = 0;         // over all solves
  int solves = 0;             // warm start steps, switched, refinement
  bool converged = false;     // the last solve met a tolerance
  int loops_accepted = 0;
  int loops_rejected = 0;
  // Wall time of the solves. The only field that differs between runs.
  double solve_seconds = 0.0;
};

struct PoseGraphResult {
  // The optimised poses, in the input order of the nodes, headings wrapped
  // to (-pi, pi].
  std::vector<PoseGraphNode> nodes;
  // One per loop edge, in the input order of the constraints.
  std::vector<LoopClosureReport> loops;
  PoseGraphSummary summary;
};

// Optimises `nodes` against `constraints`.
//
// Gauge: the nodes marked fixed stay where they are; in every connected
// component (over the constraints used by a solve) without a fixed node, the
// component's first node in input order is held. With no node marked, that is
// the first node, and each separate vehicle's first place until loops join it
// to the others.
//
// False loops (see PoseGraphOptions for each knob and why):
//  0. each loop between places of one vehicle is checked against the
//     odometry chain between them; one it makes impossible is left out;
//  1. a graduated warm start: solves with a Cauchy loss on the loops, its
//     scale shrinking from 81 to 3 sigma, from the input poses;
//  2. the switched solve from there (a switch per loop, Suenderhauf and
//     Protzel 2012), where each loop is judged: accepted when its switch
//     stayed on and its error is within the chi^2 gate;
//  3. with refine_without_rejected (default), the graph without the rejected
//     loops solved again from there: that is what is returned.
// Without switchable_loops, only one solve with the loop loss.
//
// Determinism: the same input and options give the same result bit for bit
// (single thread, fixed ordering, no BLAS), except summary.solve_seconds, in
// one binary: like GCS replay (TOPOMAP_NATIVE_ARCH in CMakeLists.txt), a
// build for another CPU may round differently.
//
// Errors, all InvalidArgument unless stated:
//  * `options` does not validate;
//  * no nodes; two nodes with the same id; a non-finite pose;
//  * a constraint naming an unknown node, or the same node twice; a
//    non-finite measurement; an information matrix that is not finite,
//    symmetric (to 1e-9 relative) and positive definite;
//  * FailedPrecondition: no constraints (nothing to optimise, e.g. a map of
//    one place);
//  * Internal: Ceres reported a failure (a numerical breakdown).
//
// Pure function; thread-safe. Cost: about linear in nodes + constraints for
// graphs of chains with sparse loops (sparse Cholesky, AMD ordering).
absl::StatusOr<PoseGraphResult> OptimizePoseGraph(
    const std::vector<PoseGraphNode>& nodes,
    const std::vector<PoseConstraint>& constraints,
    const PoseGraphOptions& options = {});

}  // namespace topomap::optimization

#endif  // TOPOMAP_CORE_OPTIMIZATION_POSE_GRAPH_2D_H_
