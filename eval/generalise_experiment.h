#ifndef TOPOMAP_EVAL_GENERALISE_EXPERIMENT_H_
#define TOPOMAP_EVAL_GENERALISE_EXPERIMENT_H_

#include <cstdint>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "client/topomap_client.h"
#include "eval/scene/scenario.h"

namespace topomap::eval {

// The scene family of issue 13: a grid of Scenario::Path::kCourse scenes
// (seeds x seabed kinds x water levels x frame steps x turn rates), every
// scene the same size and camera. Full() is the whole grid (600 scenes,
// many hours); Small() is every level at 20% steps over a sandy seabed and
// a held-out kind (10 scenes, 3.5 minutes on two busy cores).
struct GeneraliseConfig {
  std::string data_dir;  // opencv-doc photographs
  std::vector<uint32_t> seeds = {1, 2, 3};
  std::vector<Scenario::SeabedKind> seabeds = {
      Scenario::SeabedKind::kMixed, Scenario::SeabedKind::kTextures,
      Scenario::SeabedKind::kSand, Scenario::SeabedKind::kDark};
  std::vector<int> levels = {0, 1, 2, 3, 4};
  // Scenario::Options::step_fraction and turn_rate_deg.
  std::vector<double> step_fractions = {0.05, 0.1, 0.2, 0.3, 0.5};
  std::vector<double> turn_rates_deg = {3.0, 10.0};
  // Every scene: the outside tester's camera and seabed (320 x 240 at 1 cm
  // per pixel, a 3.2 x 2.4 m footprint, 21 x 21 m of seabed, a 46 m lap
  // flown 3 times), no altimeter, and an altitude swell of at least
  // min_altitude_variation (the water level's when larger).
  double metres_per_pixel = 0.01;
  double seabed_side_m = 21.0;
  double loop_length_m = 46.0;
  int loops = 3;
  bool send_altimeter = false;
  double min_altitude_variation = 0.03;
  // Held-out Localize calls: every heldout_every-th frame of the last pass,
  // seen from that pose shifted by heldout_offset_fraction of the
  // footprint's width to the side and turned by heldout_turn_deg, with
  // another sensor-noise seed: views the server was never sent.
  int heldout_every = 5;
  double heldout_offset_fraction = 0.1;
  double heldout_turn_deg = 15.0;
  uint64_t heldout_noise_seed = 97;

  static GeneraliseConfig Full();
  static GeneraliseConfig Small();
};

// The name the report gives a seabed kind: mixed, textures, sand, dark;
// and back (nullopt for another name).
std::string SeabedKindName(Scenario::SeabedKind kind);
std::optional<Scenario::SeabedKind> SeabedKindFromName(const std::string& name);

// Maps every scene of the grid through the real topomapd behind `client`
// with the server's default options (CreateMap with only the camera model;
// a map of its own per scene, removed afterwards), and scores it against
// the truth beside the plain reference chain (ReferenceChain) over the same
// frames. Returns {"experiment": "generalise", "scenes": [...],
// "summary": [...]}, documented in docs/EVALUATION.md. InvalidArgument for
// heldout_every < 1 or a grid whose scenes do not fit; scene errors and RPC
// errors other than a Localize NOT_FOUND end the run.
absl::StatusOr<nlohmann::json> RunGeneralise(client::TopomapClient& client,
                                             const GeneraliseConfig& config);

// The summary of RunGeneralise from its "scenes": one row per (level,
// step_fraction) with the spread {min, median, max} over the other axes of
// each metric. Exposed for tests.
nlohmann::json SummariseGeneralise(const nlohmann::json& scenes);

}  // namespace topomap::eval

#endif  // TOPOMAP_EVAL_GENERALISE_EXPERIMENT_H_
