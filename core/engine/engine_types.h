#ifndef TOPOMAP_CORE_ENGINE_ENGINE_TYPES_H_
#define TOPOMAP_CORE_ENGINE_ENGINE_TYPES_H_

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "core/common/camera_model.h"
#include "core/common/descriptors.h"
#include "core/common/ids.h"
#include "core/common/pose2d.h"
#include "core/features/dense_registration.h"
#include "core/features/image_gate.h"
#include "core/features/preprocessor.h"
#include "core/features/sift_extractor.h"
#include "core/features/visual_odometry.h"
#include "core/gcs/gcs_options.h"
#include "core/localization/localizer.h"
#include "core/map/place_graph.h"
#include "core/planning/planner.h"

namespace topomap::engine {

// What a sensor delivers.
enum class SensorKind {
  // A down-looking camera: encoded frames (JPEG/PNG) that the engine turns
  // into SIFT, or ready-made 128-D SIFT with keypoint image coordinates.
  // Drives the vehicle's visual odometry.
  kCamera,
  // Any other sensor: ready-made descriptors of its own dimension (a laser
  // scan signature, a sonar profile), optionally with image coordinates.
  kDescriptors,
};

// One sensor of a map: its own GCS network (second paper's sensorial space),
// its descriptor dimension and its trust z in (0, 1].
struct SensorConfig {
  SensorId id;
  SensorKind kind = SensorKind::kCamera;
  int descriptor_dimension = 128;
  double trust = 1.0;  // z of the integration function, in (0, 1]
  CameraModel camera;  // kCamera, or kDescriptors with keypoints
  features::PreprocessOptions preprocess;
  features::SiftOptions sift;
  gcs::GcsOptions gcs;
  localization::LocalizerOptions localizer;

  // A camera sensor with defaults tuned for 320 x 240 SIFT frames.
  static SensorConfig Camera(SensorId id, const CameraModel& camera);
  // A ready-made-descriptor sensor of dimension `dimension`.
  static SensorConfig Descriptors(SensorId id, int dimension, double trust);

  // OK, or InvalidArgument naming the bad field (gcs.dimension must equal
  // descriptor_dimension; a camera needs a valid camera model).
  absl::Status Validate() const;
};

// When the place graph is optimised as a pose graph (LoopCloser). Every
// place gets an odometry edge from its vehicle's previous place and, when its
// frame localised against the map, a loop edge to the place the matched
// cells are anchored to.
struct LoopClosureOptions {
  bool enabled = true;
  // An optimisation runs once the edges added since the last one disagree
  // with the graph by a chi^2 of at least this (e.g. one loop correction of
  // 5 sigma), after at least one loop edge ...
  double trigger_chi2 = 25.0;
  // ... and once at least this fraction of the map's places are new since
  // the last one: the solves then cost about the same per place however
  // large the map grows.
  double min_new_place_fraction = 0.05;

  absl::Status Validate() const;
};

// The frame the API presents a map's poses in (topomap.proto WorldFrame).
// The engine never reads it: every pose inside core is in the frame of
// core/common/pose2d.h; it is stored with the map's options so that the
// server (server/world_frame.h) converts at the API's edge.
enum class ApiFrame { kImage = 0, kEnu = 1 };

// Options of one map. Plain value, validated once at CreateMap.
struct MapOptions {
  features::ImageGateOptions image_gate;
  features::VisualOdometryOptions odometry;
  map::PlaceGraphOptions place_graph;
  // A new place is added when the vehicle has moved more than this since its
  // last place, metres, or turned more than place_angle_rad.
  double place_distance_m = 0.25;
  double place_angle_rad = 0.5;
  // A localisation counts (corrects the pose) only at or above this
  // confidence (localization::Localization::confidence).
  double min_localization_confidence = 0.25;
  // Localize answers only where the map knows where it is: when the place
  // its matched cells are anchored at is placed in the map's frame to
  // within this standard deviation, metres (the bound of
  // optimization/position_bounds.h), so that an answer is within twice it
  // (0.5 m) at 95%. Seabed that joins the rest of the map only across a
  // stretch the camera could not see (a coast on the motion model) is
  // mapped in itself but not placed; a frame over it gets NOT_FOUND with
  // the reason. Infinity: no bound.
  double localize_max_map_sigma_m = 0.25;
  // How far to trust the prediction against a localisation. The corrected
  // pose is predicted + k (localised - predicted) with k = P / (P + R): P
  // grows by (odometry_sigma_m + odometry_sigma_fraction * step)^2 per
  // visual-odometry step (by lost_step_sigma_m^2 when a step failed) and
  // shrinks with each correction; R is the localisation's own standard
  // error, at least localization_sigma_floor_m. A vehicle's first placement
  // takes the localisation whole. Headings likewise, in radians: the
  // homography's heading step is good to about 0.03 degrees (the loop's
  // odometry RPE), so a larger odometry_sigma_rad lets every noisy
  // localisation turn the vehicle (0.002 doubled the heading RPE and cost
  // 25% of ATE on docs/EVALUATION.md's loop).
  double odometry_sigma_m = 0.0005;
  double odometry_sigma_fraction = 0.02;
  double odometry_sigma_rad = 0.0005;
  double lost_step_sigma_m = 0.1;
  double lost_step_sigma_rad = 0.1;
  double localization_sigma_floor_m = 0.002;
  double localization_sigma_floor_rad = 0.002;
  // Standard error of a pose prior, metres; 0 treats priors as exact.
  double pose_prior_sigma_m = 0.0;
  // A placed vehicle ignores localisations farther than this from its
  // predicted pose, metres (guards against perceptual aliasing); 0 = no
  // limit.
  double max_correction_m = 0.0;
  // Tracking (TrackingState). Every length here is a fraction of the
  // camera's footprint width (pixels x ground scale), so the defaults hold
  // for any camera; a map whose vehicles have no camera uses 1 m instead.
  // - A localisation farther from the prediction than
  //   max(correction_gate_footprints x footprint, 3 sigma of the pose) is a
  //   large correction, accepted only on strong support: at least
  //   strong_fix_support agreeing matches and strong_fix_confidence. A lost
  //   vehicle, and a new one on a non-empty map, is searched for over the
  //   whole map with no heading prior and is placed only on strong support.
  // - When a step's odometry fails the pose coasts on the motion model and
  //   its sigma grows by lost_step_sigma_m (+ half the modelled step).
  // - The vehicle is lost after more than max_coast_frames coasted frames in
  //   a row, or after max_rejected_fixes frames in a row whose localisations
  //   the gate refused. Once its position sigma passes lost_sigma_footprints
  //   x footprint it is searched for over the whole map like a lost one,
  //   but it keeps mapping: long odometry over new ground is uncertain, not
  //   lost.
  // - A vehicle localises only against cells laid down before the last
  //   trail_footprints x footprint of its own travel (one to two of those
  //   lengths back): its recent trail was placed by the very odometry it
  //   would check, so a match there is no fix.
  // - A frame not backed by a localisation moves the cells it trains by a
  //   weight min(1, untrusted_position_sigma_m^2 / variance of the pose), and
  //   a lost vehicle's frames do not train the map at all.
  double correction_gate_footprints = 0.1;
  int strong_fix_support = 20;
  double strong_fix_confidence = 0.3;
  int max_coast_frames = 8;
  double lost_sigma_footprints = 0.5;
  int max_rejected_fixes = 3;
  double untrusted_position_sigma_m = 0.02;
  double trail_footprints = 2.0;
  // A new place is joined to an earlier place within this distance when
  // localisation succeeded (a revisit), unless that place is one of the
  // vehicle's last `revisit_skip_recent` places.
  double revisit_radius_m = 0.25;
  int revisit_skip_recent = 8;
  // Most keypoints or descriptors accepted in one perception.
  int max_descriptors_per_frame = 4096;
  LoopClosureOptions loop_closure;
  // Not used by the engine (see ApiFrame).
  ApiFrame api_frame = ApiFrame::kImage;

  absl::Status Validate() const;
};

// One sensor's perception of one instant: an encoded image (camera) or
// ready-made descriptors, one per row, with optional keypoint pixels.
struct SensorObservation {
  SensorId sensor;
  std::vector<uint8_t> image;  // JPEG or PNG; empty when descriptors given
  DescriptorMatrix descriptors;
  KeypointMatrix keypoints;  // 0 rows, or one per descriptor
  // Altitude of the camera for this frame, metres (overrides the model's).
  std::optional<double> altitude_m;
  // With descriptors only: the frame's dense texture, as the frame log
  // stored it from the image (empty for frames sent as descriptors).
  features::DenseTexture texture;
};

// Where a vehicle's pose comes from (IngestResult, VehicleInfo).
enum class TrackingState {
  // The pose is backed by this frame's odometry or localisation.
  kTracking = 0,
  // Neither worked for this frame: the pose was predicted by the vehicle's
  // motion model (its recent velocity) and its uncertainty grew.
  kCoasting = 1,
  // Coasted too long, or its uncertainty passed the bound, or the map kept
  // disagreeing with it: the pose is not trusted, the map is not trained
  // from it, and every frame is searched for over the whole map.
  kLost = 2,
  // This frame found a lost vehicle again (global relocalisation on strong
  // geometric support); the pose jumped to where the map says.
  kRelocalized = 3,
};
const char* TrackingStateName(TrackingState state);

// A new or lost vehicle's frame searched through each sensor map's global
// index before Apply (MapState::SearchGlobally, read-only, outside the
// map's write lock; docs/ARCHITECTURE.md, "Global search"): per
// observation, each descriptor's best and second-best cells as the index
// found them. Apply scores exactly these cells, with the exact distance,
// instead of scanning the whole map, and the store logs them with the
// frame, so a replay scores the same cells and needs no index.
struct GlobalCandidates {
  // One entry per observation, in the frame's order. Empty where the
  // observation's sensor map was below its index's cell count (Apply scans
  // it exactly); otherwise two cells per descriptor row, row-major (best,
  // second; NodeId(-1) for none).
  std::vector<std::vector<NodeId>> cells;

  bool operator==(const GlobalCandidates&) const = default;
};

// One frame of one vehicle for one map.
struct FrameInput {
  MapId map;
  VehicleId vehicle;
  // The vehicle's run (a trajectory, as Cartographer's): >= 0, never lower
  // than the vehicle's newest run. A vehicle that counts its sequences from
  // 0 again (after a reboot) starts a new run; the earlier runs' frames
  // and trajectories are kept.
  int64_t run = 0;
  int64_t sequence = 0;      // per vehicle and run, strictly increasing, >= 0
  int64_t timestamp_us = 0;  // capture time, microseconds
  std::vector<SensorObservation> observations;
  // An absolute pose from another system (USBL, INS): replaces the visual
  // odometry's prediction for this frame.
  std::optional<Pose2d> pose_prior;
  // FrameDigest(observations): set by MapEngine::Prepare (whatever the
  // caller put here is replaced) and by the store for a logged frame, whose
  // image is not kept. Empty only for frames logged before digests existed.
  std::optional<uint64_t> content_digest;
  // Set by MapEngine::Prepare (whatever the caller put here is replaced)
  // for a vehicle it expects Apply to search for over the whole map, and by
  // the store for a logged frame. Without it such a frame is searched by
  // the exact scan.
  std::optional<GlobalCandidates> global_candidates;
};

// What the engine did with a frame. This is what an acknowledgement carries.
struct IngestResult {
  int64_t run = 0;
  int64_t sequence = 0;
  int64_t timestamp_us = 0;  // the frame's capture time, as it was sent
  // The frame's FrameDigest; tells a resent frame (same digest: answered
  // as a duplicate) from another frame under the same run and sequence
  // (refused). Empty for frames logged before digests (schema version 3).
  std::optional<uint64_t> content_digest;
  bool duplicate = false;  // already ingested: the stored result, unchanged
  // False while a new vehicle has not yet been located on a non-empty map:
  // its frames move its odometry but are not added to the map.
  bool placed = false;
  Pose2d odometry_pose;   // the prediction (visual odometry or prior)
  Pose2d corrected_pose;  // after localisation against the map and fusion
  bool odometry_ok = false;
  int keypoints = 0;  // descriptors presented, all sensors
  int odometry_matches = 0;
  int odometry_inliers = 0;
  bool localized = false;
  TrackingState tracking = TrackingState::kTracking;
  int localization_matches = 0;          // candidates, all sensors
  int localization_support = 0;          // agreeing matches, all sensors
  double localization_confidence = 0.0;  // best over sensors
  int nodes_added = 0;
  int nodes_removed = 0;
  int node_count = 0;            // all sensors, after the frame
  std::optional<PlaceId> place;  // place created by this frame
  bool revisit = false;          // that place was joined to an earlier one
  // After this frame the place graph was optimised (a loop closed): places,
  // cells and every vehicle's pose moved; corrected_pose is the pose after.
  bool map_optimized = false;
};

// What one frame changed, for watchers (not stored).
struct FrameChanges {
  std::vector<std::pair<SensorId, NodeId>> nodes_added;
  std::vector<std::pair<SensorId, NodeId>> nodes_removed;
  std::vector<map::PlaceEdge> edges_added;
  // The place graph was optimised: every place, cell and vehicle may have
  // moved (re-read the map).
  bool map_optimized = false;
};

// Where a path starts or ends.
struct PathEndpoint {
  enum class Kind { kPlace, kPosition, kVehicle, kVisual };
  Kind kind = Kind::kPlace;
  PlaceId place;
  Eigen::Vector2d position = Eigen::Vector2d::Zero();
  VehicleId vehicle;
  std::vector<SensorObservation> observations;  // kVisual: the goal's look

  static PathEndpoint AtPlace(PlaceId id) {
    PathEndpoint e;
    e.kind = Kind::kPlace;
    e.place = id;
    return e;
  }
  static PathEndpoint AtPosition(const Eigen::Vector2d& p) {
    PathEndpoint e;
    e.kind = Kind::kPosition;
    e.position = p;
    return e;
  }
  static PathEndpoint AtView(std::vector<SensorObservation> look) {
    PathEndpoint e;
    e.kind = Kind::kVisual;
    e.observations = std::move(look);
    return e;
  }
  static PathEndpoint AtVehicle(const VehicleId& v) {
    PathEndpoint e;
    e.kind = Kind::kVehicle;
    e.vehicle = v;
    return e;
  }
};

struct PlanRequest {
  MapId map;
  PathEndpoint from;
  PathEndpoint to;
  planning::PlanOptions options;
};

struct LocalizeRequest {
  MapId map;
  std::vector<SensorObservation> observations;
  std::optional<double> heading_prior;
};

struct LocalizeResult {
  Pose2d pose;
  int supporting_matches = 0;
  int candidate_matches = 0;
  double confidence = 0.0;
  std::vector<std::pair<SensorId, NodeId>> support_nodes;
  std::optional<PlaceId> nearest_place;
  // The bound of the map's own position error where the answer matched
  // (MapOptions::localize_max_map_sigma_m), metres; the largest over the
  // sensors that answered.
  double map_position_sigma_m = 0.0;
};

struct SensorInfo {
  SensorConfig config;
  int nodes = 0;
};

struct VehicleInfo {
  VehicleId id;
  bool placed = false;
  TrackingState tracking = TrackingState::kTracking;
  // Standard deviation of the position, metres (the pose filter's).
  double position_sigma_m = 0.0;
  Pose2d pose;
  int64_t last_run = 0;
  int64_t last_sequence = -1;  // in last_run
  std::optional<PlaceId> last_place;
  int frames = 0;
};

// What the map's loop closures have done so far (MapInfo, DescribeMap).
struct LoopClosureStats {
  int64_t optimizations = 0;
  int64_t loop_constraints = 0;  // loop edges added, ever
  // The last optimisation's verdicts on every loop edge it saw, and its
  // final cost (half the sum of squared whitened residuals).
  int64_t loops_accepted = 0;
  int64_t loops_rejected = 0;
  double final_cost = 0.0;
  int64_t places_optimized = 0;
  int64_t frame = 0;  // MapState::frames() when it ran
  // Wall time of the last solve: the one field a replay does not reproduce,
  // so it is not part of the snapshot.
  double solve_seconds = 0.0;
};

struct MapInfo {
  MapId id;
  MapOptions options;
  std::vector<SensorInfo> sensors;
  int nodes = 0;
  int places = 0;
  int place_edges = 0;
  std::vector<VehicleInfo> vehicles;
  int64_t frames = 0;
  LoopClosureStats loop_closure;
};

}  // namespace topomap::engine

#endif  // TOPOMAP_CORE_ENGINE_ENGINE_TYPES_H_
