#ifndef TOPOMAP_EVAL_SERVICE_RUNNER_H_
#define TOPOMAP_EVAL_SERVICE_RUNNER_H_

#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "client/topomap_client.h"
#include "core/common/pose2d.h"
#include "eval/scene/scenario.h"

namespace topomap::eval {

// Which of a scenario's cameras a map is built from.
struct SensorSetup {
  bool main = true;     // sensor "cam": the vehicle's camera
  bool second = false;  // sensor "cam2": the cheaper, noisier camera
  double main_trust = 0.8;
  double second_trust = 0.4;
  bool equalize_contrast = false;  // CLAHE before SIFT, both cameras
  // SensorSpec.gcs of both cameras: the set fields override the server's
  // camera defaults (the "nodes" experiment); nullopt = the defaults.
  std::optional<v1::GcsSpec> gcs;
  // CreateMap as a new user would call it: each camera's SensorSpec sets
  // only sensor_id, kind and the camera model, so trust, equalize_contrast
  // and gcs above are ignored and the server's defaults apply.
  bool server_defaults = false;
};

// What the server answered for one frame, beside the truth.
struct FrameRecord {
  int index = 0;
  Pose2d truth;
  Pose2d predicted;  // IngestResult.odometry_pose
  Pose2d corrected;  // IngestResult.corrected_pose
  bool localized = false;
  bool odometry_ok = false;
  v1::TrackingState tracking = v1::TRACKING_STATE_TRACKING;
  int keypoints = 0;
  int node_count = 0;  // all sensors, after the frame
  double confidence = 0.0;
  int odometry_inliers = 0;
  int localization_matches = 0;  // candidates, all sensors
  int localization_support = 0;  // agreeing, all sensors
  double latency_ms = 0.0;       // the IngestFrame call, as the client saw it
  int64_t place_id = 0;          // the place the frame created, 0 for none
  bool map_optimized = false;    // a loop closed after this frame
};

// One vehicle's run: its records in frame order.
struct VehicleRun {
  std::string vehicle;
  std::vector<FrameRecord> frames;
};

// What an experiment changes in a run beyond the sensors
// (eval/loop_closure_experiments.h).
struct RunOptions {
  // CreateMap's options; the fields left unset take the server's defaults.
  v1::MapOptions map_options;
  // Called on every frame once it is rendered (the first frame's prior
  // set), before any is sent: a frame spliced in, a wrong pose prior. May
  // run on two threads at once, for different frames.
  std::function<void(int vehicle, int index, v1::Frame* frame)> edit;
};

// Creates `map_id` with the sensors of `setup` (and `run`'s options), then
// ingests every frame of every vehicle of `scenario` through IngestFrame (one
// thread per vehicle, all at once), frames rendered beforehand so the timings
// are the server's. Each vehicle's first frame carries its true pose as a prior
// (a surface fix at launch) so the map's frame is the world's; nothing else of
// the truth reaches the server.
absl::StatusOr<std::vector<VehicleRun>> MapScenario(
    client::TopomapClient& client, const Scenario& scenario,
    const std::string& map_id, const SensorSetup& setup,
    const RunOptions& run = {});

// Read-only Localize of vehicle 0's frames [begin, end) against `map_id`
// with the chosen cameras only; nullopt where the server found no fix.
absl::StatusOr<std::vector<std::optional<Pose2d>>> LocalizeFrames(
    client::TopomapClient& client, const Scenario& scenario,
    const std::string& map_id, const SensorSetup& which, int begin, int end);

// The per-frame observations the server would get from `setup`'s cameras;
// Observation.altitude_m is set only when the scenario sends the altimeter.
v1::Frame MakeFrame(const Scenario& scenario, const SensorSetup& setup,
                    int vehicle, int index);

}  // namespace topomap::eval

#endif  // TOPOMAP_EVAL_SERVICE_RUNNER_H_
