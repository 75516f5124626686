#ifndef TOPOMAP_CORE_OPTIMIZATION_POSE_GRAPH_TEST_UTIL_H_
#define TOPOMAP_CORE_OPTIMIZATION_POSE_GRAPH_TEST_UTIL_H_

#include <cstdint>
#include <vector>

#include "core/common/pose2d.h"
#include "core/optimization/pose_graph_2d.h"

// Synthetic pose graphs for the optimiser's tests and benchmark: a true
// trajectory, odometry measured from it with a bias and noise, and the
// dead-reckoned initial guess a vehicle would have.
namespace topomap::optimization::testing {

// A closed square walked anticlockwise on screen (headings 0, pi/2, pi,
// -pi/2: the wrap at pi is crossed), `per_side` places a side, starting at
// `origin` with heading 0. The last place is one step before the first.
std::vector<Pose2d> SquareLoop(int per_side, double side_m,
                               const Pose2d& origin = {});

// A lawn-mower survey: `lanes` lanes of `per_lane` places `step_m` apart,
// lanes `spacing_m` apart, each U-turn a single 90-degree step pair.
std::vector<Pose2d> Lawnmower(int lanes, int per_lane, double step_m,
                              double spacing_m);

// The noise drawn, and the covariance the vehicle states for each step. The
// stated sigmas cover the noise and the bias (a heading bias of 0.004 rad a
// step is 1.6 stated sigma after 40 steps), as a calibrated odometry's
// would: switchable constraints weigh a loop against the odometry's own
// covariance, and an odometry that claims to be five times better than it
// is makes every true loop look false.
struct OdometryNoise {
  double sigma_xy = 0.02;              // metres per step, drawn
  double sigma_heading = 0.005;        // radians per step, drawn
  double heading_bias = 0.004;         // radians per step, the drift
  double scale_bias = 0.01;            // fraction of each step's length
  double stated_sigma_xy = 0.03;       // metres per step
  double stated_sigma_heading = 0.01;  // radians per step
  uint32_t seed = 1;
};

// A chain of one vehicle: nodes ids first_id, first_id + 1, ... at the
// dead-reckoned poses (starting at `start`, the truth's first pose unless
// given), odometry constraints with information diag(1/stated_sigma^2).
struct Chain {
  std::vector<PoseGraphNode> nodes;
  std::vector<PoseConstraint> odometry;
};
Chain DriftedChain(const std::vector<Pose2d>& truth, int64_t first_id,
                   const OdometryNoise& noise);
Chain DriftedChain(const std::vector<Pose2d>& truth, int64_t first_id,
                   const OdometryNoise& noise, const Pose2d& start);

// A loop edge measuring Between(from_pose, to_pose) exactly, with
// information diag(1/sigma_xy^2, 1/sigma_xy^2, 1/sigma_heading^2).
PoseConstraint LoopEdge(int64_t from, int64_t to, const Pose2d& from_pose,
                        const Pose2d& to_pose, double sigma_xy = 0.02,
                        double sigma_heading = 0.005);

// Mean position error of `nodes` (ids first_id + i) against truth[i].
double MeanError(const std::vector<PoseGraphNode>& nodes,
                 const std::vector<Pose2d>& truth, int64_t first_id = 1);

}  // namespace topomap::optimization::testing

#endif  // TOPOMAP_CORE_OPTIMIZATION_POSE_GRAPH_TEST_UTIL_H_
