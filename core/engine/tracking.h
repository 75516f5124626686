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
  // The vehicle's own recent trail, per sensor of the map (in sensor
  // order): cells with an id at or above trail_start[i] were laid down
  // within the last one to two `trail` lengths of the vehicle's travel, at
  // poses that share its present drift, so a fix against them says nothing
  // about where the vehicle is. trail_next[i] is where the start moves to
  // once trail_travelled_m reaches a trail length (AdvanceTrail). Empty
  // until the vehicle's first frame.
  std::vector<int64_t> trail_start;
  std::vector<int64_t> trail_next;
  double trail_travelled_m = 0.0;
  // The same window over the map's places: this vehicle's places with an
  // id at or above place_trail_start are its recent trail (0 until the
  // vehicle's first frame).
  int64_t place_trail_start = 0;
  int64_t place_trail_next = 0;
  // The odometry since the vehicle's last place, which measures the next
  // place's odometry edge (LoopCloser): the frames' predicted steps
  // composed, the variance they added (position per axis, m^2; heading,
  // rad^2), and whether a pose prior broke the chain.
  Pose2d since_place;
  double since_place_position_variance = 0.0;
  double since_place_heading_variance = 0.0;
  bool since_place_broken = false;
  // A jump the last frame's fix asked for (a search's find or a large
  // correction), waiting for this frame's fix to confirm it.
  bool has_candidate = false;
  Pose2d candidate;
  // The tracked ground scale's uncertainty (FilterGroundScale): the
  // variance of its log, and the running mean and mean square of the
  // map's scale innovations (what the fixes said minus what was tracked):
  // their spread tells how well this vehicle's fixes know the scale, their
  // mean how far the tracked scale is off. 0 = none yet.
  double scale_variance = 0.0;
  double scale_innovation = 0.0;
  double scale_innovation2 = 0.0;
  // Metres travelled on unbroken visual odometry since the last accepted
  // fix or pose prior; < 0 when a step failed since, or before the first.
  // It bounds where a lost vehicle can be (MapState::Apply, step 2).
  double chain_m = -1.0;

  // A flat array for the store, and back (InvalidArgument for a wrong
  // length or a value out of range).
  std::vector<double> Encode() const;
  static absl::StatusOr<TrackingMemory> Decode(absl::Span<const double> v);
};

// Moves the trail window (TrackingMemory::trail_start) along by one frame
// that travelled `step_m`; `next_ids[i]` is sensor i's next cell id now and
// `next_place_id` the map's next place id (the place window).
// Every `trail_m` of travel the window's start moves to where its middle
// was, so cells older than one to two trail lengths count as the map. The
// first call (or a map that gained sensors) starts the window at
// `next_ids`: everything laid down before the vehicle came is the map.
void AdvanceTrail(const std::vector<int64_t>& next_ids, int64_t next_place_id,
                  double step_m, double trail_m, TrackingMemory* m);

// The ground scale's filter: a Kalman filter on the log of the scale
// (metres per pixel) a camera without an altimeter is tracked at. The
// odometry follows the swell from the images and drifts a little each frame
// (GrowGroundScaleVariance, once per frame); a fix against the map measures
// the true scale as `ratio` times the tracked one, its fit good to
// `fix_sigma` (of the log). A fix is trusted as well as this vehicle's fixes
// have been: the spread of their innovations (running mean square less the
// squared running mean) less the filter's own share, at least
// `floor_sigma`^2, plus the fit's own variance. A fix farther than three
// sigmas counts as three sigmas (the pose fix still stands whole), so one
// wild fix moves the scale little; innovations that keep one sign (their
// running mean) say the tracked scale is off by that much, and the
// scale's variance is at least its square, so a lasting difference is
// caught up with. Returns the factor to multiply the tracked scale by and
// updates `m`'s scale_variance, scale_innovation and scale_innovation2.
// Taking half of every fix, as the engine did, let a few fixes in a row
// against cells laid at a wrong scale carry the scale 8% off, and the
// vehicle then lost the map (docs/EVALUATION.md, "A long survey").
double FilterGroundScale(double ratio, double fix_sigma, double floor_sigma,
                         TrackingMemory* m);
// How the frame's odometry measured the ground scale's change: against a
// keyframe on key points (0.05% a frame), by dense registration (0.5%: on
// murky seabeds, where the swell must be followed through it), or not at all
// (the step failed: 1%, the swell goes on unseen).
enum class ScaleStep { kKeyPoints, kDense, kNone };
void GrowGroundScaleVariance(ScaleStep step, TrackingMemory* m);

// Folds one odometry step into the motion model: velocity <- (velocity +
// delta) / 2 (the first step is taken whole).
void RecordStep(const Pose2d& delta, int64_t timestamp_us, TrackingMemory* m);

// Folds one frame's predicted step (in the earlier pose's frame) and the
// variance it added into the odometry since the last place. The heading's
// uncertainty so far turns into position uncertainty over the step.
void RecordSincePlace(const Pose2d& step, double position_variance,
                      double heading_variance, TrackingMemory* m);
// A place was laid: the next edge starts from it.
void ResetSincePlace(TrackingMemory* m);

// Constant-velocity prediction from `pose` for a frame at `timestamp_us`:
// the model's step, scaled by this frame's interval over the model's when
// both are known (at most 5x). `pose` itself when there is no model yet.
Pose2d Coast(const TrackingMemory& m, const Pose2d& pose, int64_t timestamp_us);

}  // namespace topomap::engine

#endif  // TOPOMAP_CORE_ENGINE_TRACKING_H_
