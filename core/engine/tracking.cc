#include "core/engine/tracking.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "absl/strings/str_cat.h"

namespace topomap::engine {
namespace {
constexpr size_t kEncodedSize = 10;
constexpr size_t kSincePlaceSize = 10;  // and the candidate jump
constexpr size_t kPlaceTrailSize = 2;
constexpr size_t kScaleSize = 4;  // and the odometry chain

// The ground scale's filter (FilterGroundScale), on the log of the
// tracked scale of a camera without an altimeter. The odometry measures
// each frame's scale against a keyframe: over the long survey's first lane,
// 300 frames with no fix, it kept within 0.6% of the truth, about 0.05% a
// frame as a random walk.
constexpr double kScaleStepSigma = 0.0005;
// A dense registration's scale change (sand, silt, murky water) is far
// less sure, and a failed step sees none of the swell's: at level 4 the
// swell moves the scale by up to 0.5% a frame.
constexpr double kDenseScaleStepSigma = 0.005;
constexpr double kBlindScaleStepSigma = 0.01;
// Before any fix a vehicle's scale is the camera model's nominal altitude
// followed through the swell: known to a few percent.
constexpr double kScaleSigma0 = 0.05;
// A fix's scale is taken to be good to this until the vehicle's own
// innovations measure it: the long survey's fixes were 1-2% off the true
// scale (rms), twenty times their fits' own standard error, since the
// cells' positions, laid down at earlier frames' scales, limit them, not the
// votes' noise. Never below localization_sigma_floor_rad (a similarity's
// rotation and log-scale have the same standard error).
constexpr double kFixScaleSigma0 = 0.01;
// The running mean of the innovations' squares forgets at this rate.
constexpr double kScaleInnovationWeight = 1.0 / 32.0;
// A fix's scale innovation counts at most this many sigmas, in the update
// and in the running mean square.
constexpr double kScaleGateSigmas = 3.0;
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
  std::vector<double> v = {static_cast<double>(state),
                           has_velocity ? 1.0 : 0.0,
                           velocity.x,
                           velocity.y,
                           velocity.heading,
                           static_cast<double>(velocity_dt_us),
                           static_cast<double>(last_timestamp_us),
                           static_cast<double>(coasted),
                           static_cast<double>(rejected_fixes),
                           metres_per_pixel};
  // Then the trail: travelled, the sensor count, starts, nexts (ids are
  // far below 2^53, so doubles hold them exactly).
  v.push_back(trail_travelled_m);
  v.push_back(static_cast<double>(trail_start.size()));
  for (int64_t id : trail_start) v.push_back(static_cast<double>(id));
  for (int64_t id : trail_next) v.push_back(static_cast<double>(id));
  // Then the odometry since the last place, and the candidate jump.
  v.insert(v.end(),
           {since_place.x, since_place.y, since_place.heading,
            since_place_position_variance, since_place_heading_variance,
            since_place_broken ? 1.0 : 0.0, has_candidate ? 1.0 : 0.0,
            candidate.x, candidate.y, candidate.heading});
  // Then the place window.
  v.push_back(static_cast<double>(place_trail_start));
  v.push_back(static_cast<double>(place_trail_next));
  // Then the ground scale's filter and the odometry chain.
  v.insert(v.end(),
           {scale_variance, scale_innovation, scale_innovation2, chain_m});
  return v;
}

absl::StatusOr<TrackingMemory> TrackingMemory::Decode(
    absl::Span<const double> v) {
  // Maps written before the trail existed have the first kEncodedSize.
  const size_t sensors = v.size() >= kEncodedSize + 2 &&
                                 v[kEncodedSize + 1] >= 0 &&
                                 v[kEncodedSize + 1] <= 1e6
                             ? static_cast<size_t>(v[kEncodedSize + 1])
                             : 0;
  // ... and before loop closure the trail without the odometry since the
  // last place.
  const size_t trail_end = kEncodedSize + 2 + 2 * sensors;
  const size_t since_end = trail_end + kSincePlaceSize;
  // ... and before place views the odometry without the place window.
  const size_t windowed = since_end + kPlaceTrailSize;
  // ... and before the ground scale's filter the place window.
  const size_t full = windowed + kScaleSize;
  if (v.size() != kEncodedSize && v.size() != trail_end &&
      v.size() != since_end && v.size() != windowed && v.size() != full) {
    return absl::InvalidArgumentError(absl::StrCat(
        "tracking state has ", v.size(), " values, not ", kEncodedSize, ", ",
        trail_end, ", ", since_end, ", ", windowed, " or ", full));
  }
  for (double x : v) {
    if (!std::isfinite(x)) {
      return absl::InvalidArgumentError("tracking state is not finite");
    }
  }
  // The casts below are undefined outside the integers' range (a damaged
  // checkpoint held -4.6e158 as a timestamp; stored_map_fuzzer).
  constexpr double kInt64Bound = 9.2e18;  // just below 2^63
  constexpr double kIntMax = std::numeric_limits<int>::max();
  if (v[0] < 0 || v[0] > 3 || v[7] < 0 || v[8] < 0 || v[9] < 0 ||
      std::abs(v[5]) > kInt64Bound || std::abs(v[6]) > kInt64Bound ||
      v[7] > kIntMax || v[8] > kIntMax) {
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
  if (v.size() > kEncodedSize) {
    m.trail_travelled_m = v[kEncodedSize];
    for (size_t i = 0; i < sensors; ++i) {
      const double start = v[kEncodedSize + 2 + i];
      const double next = v[kEncodedSize + 2 + sensors + i];
      if (start < 0 || next < start || m.trail_travelled_m < 0) {
        return absl::InvalidArgumentError("tracking trail out of range");
      }
      m.trail_start.push_back(static_cast<int64_t>(start));
      m.trail_next.push_back(static_cast<int64_t>(next));
    }
  }
  if (v.size() >= since_end) {
    const double* p = v.data() + trail_end;
    if (p[3] < 0 || p[4] < 0) {
      return absl::InvalidArgumentError(
          "tracking odometry since the last place out of range");
    }
    m.since_place = {p[0], p[1], p[2]};
    m.since_place_position_variance = p[3];
    m.since_place_heading_variance = p[4];
    m.since_place_broken = p[5] != 0.0;
    m.has_candidate = p[6] != 0.0;
    m.candidate = {p[7], p[8], p[9]};
  }
  if (v.size() >= windowed) {
    const double start = v[since_end], next = v[since_end + 1];
    if (start < 0 || next < start) {
      return absl::InvalidArgumentError("tracking place window out of range");
    }
    m.place_trail_start = static_cast<int64_t>(start);
    m.place_trail_next = static_cast<int64_t>(next);
  }
  if (v.size() == full) {
    const double* p = v.data() + windowed;
    if (p[0] < 0 || p[2] < 0) {
      return absl::InvalidArgumentError("tracking ground scale out of range");
    }
    m.scale_variance = p[0];
    m.scale_innovation = p[1];
    m.scale_innovation2 = p[2];
    m.chain_m = p[3];
  }
  return m;
}

void GrowGroundScaleVariance(ScaleStep step, TrackingMemory* m) {
  const double sigma = step == ScaleStep::kKeyPoints ? kScaleStepSigma
                       : step == ScaleStep::kDense   ? kDenseScaleStepSigma
                                                     : kBlindScaleStepSigma;
  m->scale_variance = (m->scale_variance > 0.0 ? m->scale_variance
                                               : kScaleSigma0 * kScaleSigma0) +
                      sigma * sigma;
}

double FilterGroundScale(double ratio, double fix_sigma, double floor_sigma,
                         TrackingMemory* m) {
  if (!std::isfinite(ratio) || !(ratio > 0.0) || !std::isfinite(fix_sigma)) {
    return 1.0;
  }
  const bool first = m->scale_innovation2 <= 0.0;
  const double bias2 = m->scale_innovation * m->scale_innovation;
  const double p = std::max(
      m->scale_variance > 0.0 ? m->scale_variance : kScaleSigma0 * kScaleSigma0,
      bias2);
  const double map_variance = first ? kFixScaleSigma0 * kFixScaleSigma0
                                    : std::max(m->scale_innovation2 - bias2 - p,
                                               floor_sigma * floor_sigma);
  const double s2 = p + map_variance + fix_sigma * fix_sigma;
  const double bound = kScaleGateSigmas * std::sqrt(s2);
  const double innovation = std::clamp(std::log(ratio), -bound, bound);
  const double k = p / s2;
  // The running means, of what the innovation will be once the scale has
  // moved by this fix's share.
  const double left = (1.0 - k) * innovation;
  const double mean2 = first ? s2 : m->scale_innovation2;
  m->scale_innovation = (1.0 - kScaleInnovationWeight) * m->scale_innovation +
                        kScaleInnovationWeight * left;
  m->scale_innovation2 = (1.0 - kScaleInnovationWeight) * mean2 +
                         kScaleInnovationWeight * innovation * innovation;
  m->scale_variance = (1.0 - k) * p;
  return std::exp(k * innovation);
}

void AdvanceTrail(const std::vector<int64_t>& next_ids, int64_t next_place_id,
                  double step_m, double trail_m, TrackingMemory* m) {
  while (m->trail_start.size() < next_ids.size()) {
    m->trail_start.push_back(next_ids[m->trail_start.size()]);
    m->trail_next.push_back(next_ids[m->trail_next.size()]);
  }
  if (m->place_trail_start == 0) {
    m->place_trail_start = m->place_trail_next = next_place_id;
  }
  m->trail_travelled_m += std::max(0.0, step_m);
  if (m->trail_travelled_m < trail_m) return;
  m->trail_start = m->trail_next;
  m->trail_next = next_ids;
  m->place_trail_start = m->place_trail_next;
  m->place_trail_next = next_place_id;
  m->trail_travelled_m = 0.0;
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

void RecordSincePlace(const Pose2d& step, double position_variance,
                      double heading_variance, TrackingMemory* m) {
  const double lever = step.translation().squaredNorm();
  m->since_place_position_variance +=
      position_variance + m->since_place_heading_variance * lever;
  m->since_place_heading_variance += heading_variance;
  m->since_place = Compose(m->since_place, step);
}

void ResetSincePlace(TrackingMemory* m) {
  m->since_place = Pose2d();
  m->since_place_position_variance = 0.0;
  m->since_place_heading_variance = 0.0;
  m->since_place_broken = false;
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
