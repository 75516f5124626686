#include "core/gcs/gcs_options.h"

#include <cmath>

#include "absl/strings/str_cat.h"

namespace topomap::gcs {
namespace {

// Written so that NaN fails every range check.
bool InRange(double v, double lo, double hi) { return v >= lo && v <= hi; }

absl::Status Bad(const char* field, double value, const char* rule) {
  return absl::InvalidArgumentError(
      absl::StrCat("GcsOptions.", field, " = ", value, ": must be ", rule));
}

}  // namespace

absl::Status GcsOptions::Validate() const {
  if (dimension < 1) return Bad("dimension", dimension, ">= 1");
  if (!(eps_b > 0.0 && eps_b <= 1.0)) return Bad("eps_b", eps_b, "in (0, 1]");
  if (!InRange(eps_n, 0.0, 1.0)) return Bad("eps_n", eps_n, "in [0, 1]");
  if (!(gaussian_sigma_hops > 0.0) || std::isinf(gaussian_sigma_hops)) {
    return Bad("gaussian_sigma_hops", gaussian_sigma_hops, "finite and > 0");
  }
  if (gaussian_radius_hops < 1) {
    return Bad("gaussian_radius_hops", gaussian_radius_hops, ">= 1");
  }
  if (lambda < 0) return Bad("lambda", lambda, ">= 0");
  if (!(insertion_distance >= 0.0) || std::isinf(insertion_distance)) {
    return Bad("insertion_distance", insertion_distance, "finite and >= 0");
  }
  if (!InRange(alpha, 0.0, 1.0)) return Bad("alpha", alpha, "in [0, 1]");
  if (!(beta >= 0.0 && beta < 1.0)) return Bad("beta", beta, "in [0, 1)");
  if (deletion_interval < 0) {
    return Bad("deletion_interval", deletion_interval, ">= 0");
  }
  if (max_nodes != 0 && max_nodes < 3) {
    return Bad("max_nodes", max_nodes, "0 (no cap) or >= 3");
  }
  if (!(position_rate > 0.0 && position_rate <= 1.0)) {
    return Bad("position_rate", position_rate, "in (0, 1]");
  }
  if (precision != PrototypePrecision::kFloat32 &&
      precision != PrototypePrecision::kFloat16 &&
      precision != PrototypePrecision::kUint8) {
    return Bad("precision", static_cast<int>(precision),
               "a PrototypePrecision");
  }
  if (rounding != PrototypeRounding::kNearest &&
      rounding != PrototypeRounding::kDithered) {
    return Bad("rounding", static_cast<int>(rounding), "a PrototypeRounding");
  }
  return absl::OkStatus();
}

}  // namespace topomap::gcs
