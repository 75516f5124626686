#ifndef TOPOMAP_CORE_ENGINE_TRACKING_H_
#define TOPOMAP_CORE_ENGINE_TRACKING_H_

#include <cstdint>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "core/common/pose2d.h"
#include "core/engine/engine_types.h"

namespace topomap::engine {

// What a vehicle's tracking remembers between frames, beside its pose and
// variances (VehicleState): its state, its motion model and the counters
// that decide when it is lost. Plain value; part of the map's snapshot.
struct TrackingMemory {
  TrackingState state = TrackingState::kTracking;
  // The motion model: the last odometry steps (body frame of the earlier
  // frame), exponentially smoothed, and the frame interval they took.
  bool has_velocity = false;
  Pose2d velocity;
  int64_t velocity_dt_us = 0;  // 0 when the frames carry no timestamps
  int64_t last_timestamp_us = 0;
  int coasted = 0;         // consecutive frames predicted by the motion model
  int rejected_fixes = 0;  // consecutive frames whose fixes the gate refused
  // The odometry's ground scale, metres per pixel (0 = the camera's).
  double metres_per_pixel = 0.0;

  // A flat array for the store, and back (InvalidArgument for a wrong
  // length or a value out of range).
  std::vector<double> Encode() const;
  static absl::StatusOr<TrackingMemory> Decode(absl::Span<const double> v);
};

// Folds one odometry step into the motion model: velocity <- (velocity +
// delta) / 2 (the first step is taken whole).
void RecordStep(const Pose2d& delta, int64_t timestamp_us, TrackingMemory* m);

// Constant-velocity prediction from `pose` for a frame at `timestamp_us`:
// the model's step, scaled by this frame's interval over the model's when
// both are known (at most 5x). `pose` itself when there is no model yet.
Pose2d Coast(const TrackingMemory& m, const Pose2d& pose, int64_t timestamp_us);

}  // namespace topomap::engine

#endif  // TOPOMAP_CORE_ENGINE_TRACKING_H_
