#ifndef TOPOMAP_CORE_FUSION_INTEGRATION_FUNCTION_H_
#define TOPOMAP_CORE_FUSION_INTEGRATION_FUNCTION_H_

#include <Eigen/Core>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "core/common/ids.h"

namespace topomap::fusion {

// One sensor's view of one instant: where its own map puts the vehicle, how
// much the sensor is trusted, and the points of its map that the instant's
// perceptions were presented to.
struct SensorEstimate {
  SensorId sensor;
  Eigen::Vector2d position = Eigen::Vector2d::Zero();  // X_ic, Y_ic, metres
  double trust = 1.0;                                  // z_i in (0, 1]
  std::vector<NodeId> presented_nodes;
};

// The integration function's global step (second paper, section II.C, 2a-c).
struct Integration {
  // X_cR = sum(z_i X_ic) / sum(z_i), Y_cR likewise (step 2a).
  Eigen::Vector2d fused = Eigen::Vector2d::Zero();
  // Per estimate, in input order: the move applied to its presented points,
  // (X_cR - X_ic) * (1 - z_i) (steps 2b and 2c).
  std::vector<Eigen::Vector2d> point_moves;
};

// Computes the trust-weighted centroid of the sensors' position estimates
// and each sensor's point displacement. A fully trusted sensor (z = 1) does
// not move its points; a barely trusted one moves them almost all the way to
// the fused position.
//
// InvalidArgument for an empty list, a trust outside (0, 1] or a non-finite
// position. Pure function; thread-safe.
absl::StatusOr<Integration> Integrate(
    const std::vector<SensorEstimate>& estimates);

}  // namespace topomap::fusion

#endif  // TOPOMAP_CORE_FUSION_INTEGRATION_FUNCTION_H_
