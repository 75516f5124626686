#include "core/fusion/integration_function.h"

#include <cmath>

#include "absl/strings/str_cat.h"

namespace topomap::fusion {

absl::StatusOr<Integration> Integrate(
    const std::vector<SensorEstimate>& estimates) {
  if (estimates.empty()) {
    return absl::InvalidArgumentError("no sensor estimates to integrate");
  }
  double trust_sum = 0.0;
  Eigen::Vector2d weighted = Eigen::Vector2d::Zero();
  for (const SensorEstimate& e : estimates) {
    if (!(e.trust > 0.0 && e.trust <= 1.0)) {
      return absl::InvalidArgumentError(
          absl::StrCat("sensor '", e.sensor.value(), "' has trust ", e.trust,
                       "; trust must be in (0, 1]"));
    }
    if (!e.position.allFinite()) {
      return absl::InvalidArgumentError(absl::StrCat(
          "sensor '", e.sensor.value(), "' gave a non-finite position"));
    }
    trust_sum += e.trust;
    weighted += e.trust * e.position;
  }
  Integration out;
  out.fused = weighted / trust_sum;
  out.point_moves.reserve(estimates.size());
  for (const SensorEstimate& e : estimates) {
    out.point_moves.push_back((out.fused - e.position) * (1.0 - e.trust));
  }
  return out;
}

}  // namespace topomap::fusion
