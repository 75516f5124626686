#include "core/engine/tracking.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"

namespace topomap::engine {
namespace {
constexpr int kEncodedSize = 10;
}  // namespace

const char* TrackingStateName(TrackingState state) {
  switch (state) {
    case TrackingState::kTracking:
      return "tracking";
    case TrackingState::kCoasting:
      return "coasting";
    case TrackingState::kLost:
      return "lost";
    case TrackingState::kRelocalized:
      return "relocalised";
  }
  return "unknown";
}

std::vector<double> TrackingMemory::Encode() const {
  return {static_cast<double>(state),
          has_velocity ? 1.0 : 0.0,
          velocity.x,
          velocity.y,
          velocity.heading,
          static_cast<double>(velocity_dt_us),
          static_cast<double>(last_timestamp_us),
          static_cast<double>(coasted),
          static_cast<double>(rejected_fixes),
          metres_per_pixel};
}

absl::StatusOr<TrackingMemory> TrackingMemory::Decode(
    absl::Span<const double> v) {
  if (v.size() != kEncodedSize) {
    return absl::InvalidArgumentError(absl::StrCat(
        "tracking state has ", v.size(), " values, not ", kEncodedSize));
  }
  for (double x : v) {
    if (!std::isfinite(x)) {
      return absl::InvalidArgumentError("tracking state is not finite");
    }
  }
  if (v[0] < 0 || v[0] > 3 || v[7] < 0 || v[8] < 0 || v[9] < 0) {
    return absl::InvalidArgumentError("tracking state out of range");
  }
  TrackingMemory m;
  m.state = static_cast<TrackingState>(static_cast<int>(v[0]));
  m.has_velocity = v[1] != 0.0;
  m.velocity = {v[2], v[3], v[4]};
  m.velocity_dt_us = static_cast<int64_t>(v[5]);
  m.last_timestamp_us = static_cast<int64_t>(v[6]);
  m.coasted = static_cast<int>(v[7]);
  m.rejected_fixes = static_cast<int>(v[8]);
  m.metres_per_pixel = v[9];
  return m;
}

void RecordStep(const Pose2d& delta, int64_t timestamp_us, TrackingMemory* m) {
  if (!m->has_velocity) {
    m->velocity = delta;
    m->has_velocity = true;
  } else {
    m->velocity = {0.5 * (m->velocity.x + delta.x),
                   0.5 * (m->velocity.y + delta.y),
                   0.5 * (m->velocity.heading + delta.heading)};
  }
  m->velocity_dt_us = m->last_timestamp_us > 0 && timestamp_us > 0
                          ? timestamp_us - m->last_timestamp_us
                          : 0;
  if (m->velocity_dt_us <= 0) m->velocity_dt_us = 0;
}

Pose2d Coast(const TrackingMemory& m, const Pose2d& pose,
             int64_t timestamp_us) {
  if (!m.has_velocity) return pose;
  double factor = 1.0;
  if (m.velocity_dt_us > 0 && m.last_timestamp_us > 0 &&
      timestamp_us > m.last_timestamp_us) {
    factor =
        std::min(5.0, static_cast<double>(timestamp_us - m.last_timestamp_us) /
                          m.velocity_dt_us);
  }
  return Compose(pose, {factor * m.velocity.x, factor * m.velocity.y,
                        factor * m.velocity.heading});
}

}  // namespace topomap::engine
