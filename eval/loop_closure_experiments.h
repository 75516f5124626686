#ifndef TOPOMAP_EVAL_LOOP_CLOSURE_EXPERIMENTS_H_
#define TOPOMAP_EVAL_LOOP_CLOSURE_EXPERIMENTS_H_

#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "client/topomap_client.h"
#include "eval/scene/scenario.h"

namespace topomap::eval {

// Issue 15's acceptance measurements that the generalise experiment does
// not make: a false loop closure injected into a real run, and a large
// survey with loop closing on and off. Both run through the real topomapd
// behind the client, a map of their own per run (removed afterwards), and
// score the map as it ends: each place where GetMapGraph puts it after
// every optimisation, against the true pose of the frame that laid it.
struct LoopClosureConfig {
  std::string data_dir;  // opencv-doc photographs
  std::vector<uint32_t> seeds = {1, 2, 3};

  // --- falseloop: the course of the generalise experiment (320 x 240 at 1 cm
  // per pixel, no altimeter, a 46 m lap flown 3 times, 20% steps, 10 deg a
  // frame), mapped once as it is and once per injection:
  //  - "splice": one frame of the second pass replaced by the frame of a
  //    place of the first pass `false_distance_m` away (the nearest to that
  //    distance), sent under the replaced frame's sequence number;
  //  - "prior": that frame of the second pass sent with a pose prior of
  //    the place `false_distance_m` away (its image labelled as another
  //    place).
  std::vector<Scenario::SeabedKind> seabeds = {Scenario::SeabedKind::kMixed,
                                               Scenario::SeabedKind::kTextures};
  std::vector<int> levels = {0, 1};
  double false_distance_m = 10.0;  // in [5, 20]
  // Where on the second pass the false frame is, as a share of the pass.
  double false_at = 0.5;

  // --- area: a lawnmower survey of an area_side_m square (lanes of that
  // length, as many 1.6 m apart as cover it, a third of the 2.4 m footprint
  // overlapping) with the same camera and no altimeter, flown twice (a
  // survey, a transit home, the re-survey), a frame every area_step_m; each
  // seed mapped with loop closing on and off (MapOptions.loop_closure),
  // beside the plain reference chain of the same frames.
  double area_side_m = 20.0;
  double area_step_m = 0.5;
  int area_level = 1;
  Scenario::SeabedKind area_seabed = Scenario::SeabedKind::kMixed;

  static LoopClosureConfig Full();
  // One seed, one seabed and level, and a 10 m area: a few minutes.
  static LoopClosureConfig Small();
};

// {"experiment": "falseloop", "scenes": [...], "summary": {...}}: per scene
// (seed, seabed, level) the final map's mean place error without the
// injection and with each, their relative change, and the loop closure
// counters; the summary has the spread {min, median, max} of the relative
// changes per injection. Documented in docs/EVALUATION.md.
absl::StatusOr<nlohmann::json> RunFalseLoop(client::TopomapClient& client,
                                            const LoopClosureConfig& config);

// {"experiment": "area", "runs": [...]}: per seed and loop-closing setting,
// the live corrected pose's error per pass and ATE, the final map's place
// error per pass and ATE of its places, the odometry alone and the plain
// chain beside them. Documented in docs/EVALUATION.md.
absl::StatusOr<nlohmann::json> RunSurveyArea(client::TopomapClient& client,
                                             const LoopClosureConfig& config);

}  // namespace topomap::eval

#endif  // TOPOMAP_EVAL_LOOP_CLOSURE_EXPERIMENTS_H_
