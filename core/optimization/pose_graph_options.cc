#include "core/optimization/pose_graph_options.h"

#include <cmath>

#include "absl/strings/str_cat.h"
#include "core/common/status_macros.h"

namespace topomap::optimization {
namespace {

// NaN fails every comparison, so `!(x > 0)` also rejects it.
absl::Status Positive(const char* name, double value) {
  if (!(value > 0.0)) {
    return absl::InvalidArgumentError(
        absl::StrCat("PoseGraphOptions.", name, " must be > 0, got ", value));
  }
  return absl::OkStatus();
}

}  // namespace

absl::Status PoseGraphOptions::Validate() const {
  if (!(switch_prior_information > 0.0) ||
      !std::isfinite(switch_prior_information)) {
    return absl::InvalidArgumentError(
        absl::StrCat("PoseGraphOptions.switch_prior_information must be "
                     "finite and > 0, got ",
                     switch_prior_information));
  }
  if (!(min_switch_to_accept >= 0.0 && min_switch_to_accept <= 1.0)) {
    return absl::InvalidArgumentError(
        absl::StrCat("PoseGraphOptions.min_switch_to_accept must be in "
                     "[0, 1], got ",
                     min_switch_to_accept));
  }
  TOPOMAP_RETURN_IF_ERROR(Positive("loop_chi2_gate", loop_chi2_gate));
  TOPOMAP_RETURN_IF_ERROR(Positive("odometry_chi2_gate", odometry_chi2_gate));
  TOPOMAP_RETURN_IF_ERROR(
      Positive("warm_start_loss_scale", warm_start_loss_scale));
  if (!std::isfinite(warm_start_loss_scale)) {
    return absl::InvalidArgumentError(
        "PoseGraphOptions.warm_start_loss_scale must be finite");
  }
  if (!std::isfinite(loop_loss_scale)) {
    return absl::InvalidArgumentError(
        "PoseGraphOptions.loop_loss_scale must be finite");
  }
  TOPOMAP_RETURN_IF_ERROR(Positive("loop_loss_scale", loop_loss_scale));
  if (warm_start_steps < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("PoseGraphOptions.warm_start_steps must be >= 1, got ",
                     warm_start_steps));
  }
  if (max_iterations < 1) {
    return absl::InvalidArgumentError(absl::StrCat(
        "PoseGraphOptions.max_iterations must be >= 1, got ", max_iterations));
  }
  TOPOMAP_RETURN_IF_ERROR(Positive("function_tolerance", function_tolerance));
  TOPOMAP_RETURN_IF_ERROR(Positive("parameter_tolerance", parameter_tolerance));
  return Positive("gradient_tolerance", gradient_tolerance);
}

}  // namespace topomap::optimization
