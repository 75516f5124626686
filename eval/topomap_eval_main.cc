// topomap_eval: the papers' experiments through a running topomapd.
//
//   topomap_eval --server 127.0.0.1:50051 --size full --out eval-results
//
// writes one JSON file per experiment into --out; eval/plot_results.py
// turns them into the figures of docs/EVALUATION.md. eval/run_eval.sh
// starts a server on a temporary database and runs both.
#include <CLI/CLI.hpp>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <opencv2/core.hpp>

#include "client/topomap_client.h"
#include "eval/experiments.h"
#include "eval/generalise_experiment.h"
#include "eval/loop_closure_experiments.h"

namespace {

using topomap::eval::EvalConfig;
using Experiment = std::function<absl::StatusOr<nlohmann::json>(
    topomap::client::TopomapClient&, const EvalConfig&)>;

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"Runs topomap's evaluation against a running topomapd"};
  std::string server = "127.0.0.1:50051", size = "full", out = "eval-results";
  std::string data_dir = "/usr/share/doc/opencv-doc/examples/data";
  // "generalise" (the scene family, hours at full size), "falseloop" and
  // "area" (issue 15's loop closure) run only when asked for.
  std::vector<std::string> which = {"loop",    "robustness", "fusion", "cost",
                                    "quality", "nodes",      "survey"};
  int level = -1, width = 320;
  app.add_option("--server", server, "topomapd address")->capture_default_str();
  app.add_option("--size", size, "full (the papers' scale) or small (CI)")
      ->check(CLI::IsMember({"full", "small"}))
      ->capture_default_str();
  app.add_option("--experiments", which,
                 "Any of loop, robustness, fusion, cost, quality, nodes, "
                 "survey, generalise, falseloop, area")
      ->check(
          CLI::IsMember({"loop", "robustness", "fusion", "cost", "quality",
                         "nodes", "survey", "generalise", "falseloop", "area"}))
      ->capture_default_str();
  app.add_option("--out", out, "Folder for the JSON results")
      ->capture_default_str();
  app.add_option("--data-dir", data_dir, "opencv-doc photographs")
      ->capture_default_str();
  app.add_option("--level", level,
                 "Water level 0..4 for loop, fusion, cost, quality, nodes, "
                 "survey, area; generalise's and falseloop's only level "
                 "(default: the size's)")
      ->check(CLI::Range(0, 4));
  app.add_option("--width", width, "Camera width: 320 (x 240) or 640 (x 480)")
      ->check(CLI::IsMember({320, 640}))
      ->capture_default_str();
  std::vector<double> steps, turn_rates;
  std::vector<std::string> seabeds;
  std::vector<uint32_t> seeds;
  app.add_option("--steps", steps,
                 "generalise: frame steps, fractions of the footprint's "
                 "width, comma-separated (default: the size's)")
      ->delimiter(',')
      ->check(CLI::Range(0.01, 0.6));
  app.add_option("--turn-rates", turn_rates,
                 "generalise: the course's sharpest turn, degrees per frame, "
                 "comma-separated (default: the size's)")
      ->delimiter(',')
      ->check(CLI::Range(0.5, 45.0));
  app.add_option("--seabeds", seabeds,
                 "generalise, falseloop: seabed kinds, comma-separated, of "
                 "mixed, "
                 "textures, sand, dark (default: the size's)")
      ->delimiter(',')
      ->check(CLI::IsMember({"mixed", "textures", "sand", "dark"}));
  app.add_option("--seeds", seeds,
                 "generalise, falseloop, area: seabed seeds, comma-separated "
                 "(default: the "
                 "size's)")
      ->delimiter(',');
  CLI11_PARSE(app, argc, argv);

  cv::setNumThreads(1);
  EvalConfig config =
      size == "small" ? EvalConfig::Small() : EvalConfig::Full();
  config.data_dir = data_dir;
  config.image_width = width;
  if (level >= 0) config.level = level;

  topomap::client::ClientOptions options;
  options.server = server;
  options.deadline = std::chrono::minutes(5);
  auto client = topomap::client::TopomapClient::Create(options);
  if (!client.ok()) {
    std::fprintf(stderr, "%s\n", client.status().ToString().c_str());
    return 2;
  }
  const std::map<std::string, Experiment> experiments = {
      {"loop", topomap::eval::RunLoop},
      {"robustness", topomap::eval::RunRobustness},
      {"fusion", topomap::eval::RunFusion},
      {"cost", topomap::eval::RunCost},
      {"quality", topomap::eval::RunQuality},
      {"nodes", topomap::eval::RunNodes},
      {"survey", topomap::eval::RunSurvey},
      {"generalise",
       [&](topomap::client::TopomapClient& c, const EvalConfig& e) {
         topomap::eval::GeneraliseConfig g =
             size == "small" ? topomap::eval::GeneraliseConfig::Small()
                             : topomap::eval::GeneraliseConfig::Full();
         g.data_dir = e.data_dir;
         if (level >= 0) g.levels = {level};
         if (!steps.empty()) g.step_fractions = steps;
         if (!seeds.empty()) g.seeds = seeds;
         if (!turn_rates.empty()) g.turn_rates_deg = turn_rates;
         if (!seabeds.empty()) {
           g.seabeds.clear();
           for (const std::string& name : seabeds) {
             g.seabeds.push_back(*topomap::eval::SeabedKindFromName(name));
           }
         }
         return topomap::eval::RunGeneralise(c, g);
       }},
      {"falseloop",
       [&](topomap::client::TopomapClient& c, const EvalConfig& e) {
         topomap::eval::LoopClosureConfig l =
             size == "small" ? topomap::eval::LoopClosureConfig::Small()
                             : topomap::eval::LoopClosureConfig::Full();
         l.data_dir = e.data_dir;
         if (level >= 0) l.levels = {level};
         if (!seeds.empty()) l.seeds = seeds;
         if (!seabeds.empty()) {
           l.seabeds.clear();
           for (const std::string& name : seabeds) {
             l.seabeds.push_back(*topomap::eval::SeabedKindFromName(name));
           }
         }
         return topomap::eval::RunFalseLoop(c, l);
       }},
      {"area", [&](topomap::client::TopomapClient& c, const EvalConfig& e) {
         topomap::eval::LoopClosureConfig l =
             size == "small" ? topomap::eval::LoopClosureConfig::Small()
                             : topomap::eval::LoopClosureConfig::Full();
         l.data_dir = e.data_dir;
         if (level >= 0) l.area_level = level;
         if (!seeds.empty()) l.seeds = seeds;
         if (!seabeds.empty()) {
           l.area_seabed = *topomap::eval::SeabedKindFromName(seabeds[0]);
         }
         return topomap::eval::RunSurveyArea(c, l);
       }}};
  std::filesystem::create_directories(out);
  for (const std::string& name : which) {
    const auto start = std::chrono::steady_clock::now();
    auto result = experiments.at(name)(**client, config);
    if (!result.ok()) {
      std::fprintf(stderr, "%s: %s\n", name.c_str(),
                   result.status().ToString().c_str());
      return 1;
    }
    (*result)["size"] = size;
    (*result)["image_width"] = width;
    const std::string path = out + "/" + name + ".json";
    std::ofstream(path) << result->dump(1) << "\n";
    std::printf(
        "%s: %.0f s -> %s\n", name.c_str(),
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
            .count(),
        path.c_str());
    std::fflush(stdout);
  }
  return 0;
}
