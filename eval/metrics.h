#ifndef TOPOMAP_EVAL_METRICS_H_
#define TOPOMAP_EVAL_METRICS_H_

#include <vector>

#include "core/common/pose2d.h"

namespace topomap::eval {

// Trajectory error measures, after Sturm et al.'s TUM RGB-D benchmark
// (absolute trajectory error after alignment, relative pose error over a
// fixed frame gap) and the first paper's Table II (mean position error per
// pass, normalised by the largest).

// The visual odometry alone, rebuilt from the server's per-frame results:
// the server predicts each frame as `corrected[i-1]` composed with the
// odometry step, so step i = Between(corrected[i-1], predicted[i]) and
// chaining the steps from predicted[0] gives the trajectory odometry would
// have flown without the map. Sizes must match.
std::vector<Pose2d> ChainOdometry(const std::vector<Pose2d>& predicted,
                                  const std::vector<Pose2d>& corrected);

// Mean Euclidean position error over [begin, end).
double MeanPositionError(const std::vector<Pose2d>& estimate,
                         const std::vector<Pose2d>& truth, int begin, int end);

// ATE: RMSE of positions after the rigid 2-D motion (rotation and
// translation, no scale) that best aligns `estimate` to `truth` in the
// least-squares sense (Umeyama 1991, without scale).
double AbsoluteTrajectoryRmse(const std::vector<Pose2d>& estimate,
                              const std::vector<Pose2d>& truth);

struct RelativePoseError {
  double translation_rmse_m = 0.0;
  double rotation_rmse_rad = 0.0;
};
// RPE over a gap of `delta` frames: the error of Between(e[i], e[i+delta])
// against Between(t[i], t[i+delta]).
RelativePoseError RelativeError(const std::vector<Pose2d>& estimate,
                                const std::vector<Pose2d>& truth, int delta);

}  // namespace topomap::eval

#endif  // TOPOMAP_EVAL_METRICS_H_
