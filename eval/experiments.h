#ifndef TOPOMAP_EVAL_EXPERIMENTS_H_
#define TOPOMAP_EVAL_EXPERIMENTS_H_

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "client/topomap_client.h"

namespace topomap::eval {

// One camera GCS configuration of the "nodes" experiment: the SensorSpec.gcs
// fields set in `gcs` override the server's camera defaults.
struct GcsSetting {
  std::string name;  // as the report shows it
  v1::GcsSpec gcs;
};

// Sizes of the evaluation. Full() is the papers' scale (1026 frames on the
// loop, as in the first paper's Table I); Small() is the configuration the
// test suite runs, a few minutes on two cores.
struct EvalConfig {
  std::string data_dir;       // opencv-doc photographs
  int image_width = 320;      // 320 x 240 or 640 x 480
  int frames_per_loop = 342;  // loop flown `loops` times
  int loops = 3;
  int level = 1;  // water for the loop, fusion and cost runs
  std::vector<int> robustness_levels = {0, 1, 2, 3, 4};
  int robustness_frames_per_loop = 120;
  int fusion_frames_per_loop = 171;
  std::vector<int> vehicle_counts = {1, 2, 4};
  int cost_frames_per_loop = 120;
  int quality_frames = 60;          // the stretch whose map k-means is run on
  int kmeans_iterations = 20;       // Lloyd iterations
  std::string backup_dir = "/tmp";  // where the quality run's map lands
  // The survey: four lanes 0.8 m apart of this length, frames this far
  // apart along the path, the whole survey flown this many times.
  double survey_lane_length_m = 4.0;
  double survey_step_m = 0.03;
  int survey_passes = 2;
  // The "nodes" experiment's camera settings, each mapped on the loop
  // (frames_per_loop x loops at `level`); Full() and Small() fill it.
  std::vector<GcsSetting> gcs_settings;

  static EvalConfig Full();
  static EvalConfig Small();
};

// Each experiment runs through the real topomapd behind `client` (a fresh
// map of its own, removed afterwards) and returns its numbers and series
// as JSON (the format is documented in docs/EVALUATION.md).

// Experiments 1 and 2 (first paper, Tables I and II, Figure 9): the loop
// flown three times; map growth at the paper's frame counts (scaled to the
// run's length) and per-pass error of odometry and of the corrected pose.
absl::StatusOr<nlohmann::json> RunLoop(client::TopomapClient& client,
                                       const EvalConfig& config);
// Experiment 3: the loop at each water level.
absl::StatusOr<nlohmann::json> RunRobustness(client::TopomapClient& client,
                                             const EvalConfig& config);
// Experiment 4 (second paper, Tables I and II): two cameras of different
// quality, mapped alone and fused.
absl::StatusOr<nlohmann::json> RunFusion(client::TopomapClient& client,
                                         const EvalConfig& config);
// Experiment 5 (second paper, Figure 11): time per frame as the map grows,
// and frames per second with 1, 2 and 4 vehicles sharing one map.
absl::StatusOr<nlohmann::json> RunCost(client::TopomapClient& client,
                                       const EvalConfig& config);
// Experiment 6: the camera map's quantisation error, read back from a
// backup of the served map, against k-means with as many centres on the
// same descriptors.
absl::StatusOr<nlohmann::json> RunQuality(client::TopomapClient& client,
                                          const EvalConfig& config);

// Experiment 7: the node count against accuracy. The loop of RunLoop mapped
// once per config.gcs_settings entry; per setting the camera nodes and key
// points after each pass, odometry and corrected error per pass, and how
// much of the first pass the final map still localises (read-only).
// InvalidArgument when gcs_settings is empty.
absl::StatusOr<nlohmann::json> RunNodes(client::TopomapClient& client,
                                        const EvalConfig& config);

// Experiment 8: a lawnmower survey at `level`, flown survey_passes times
// (a survey, then a re-survey of the same lanes after a transit home). Per
// pass and per lane of each pass: odometry and corrected error, their
// ratio and the share localised; per pass the nodes after it and nodes per
// key point; ATE and RPE over the run; the trajectories for a plot.
absl::StatusOr<nlohmann::json> RunSurvey(client::TopomapClient& client,
                                         const EvalConfig& config);

}  // namespace topomap::eval

#endif  // TOPOMAP_EVAL_EXPERIMENTS_H_
