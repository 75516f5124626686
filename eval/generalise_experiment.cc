#include "eval/generalise_experiment.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <functional>
#include <map>
#include <numbers>
#include <optional>
#include <thread>
#include <utility>

#include "absl/strings/str_cat.h"
#include "core/testing/trajectories.h"
#include "eval/experiment_util.h"
#include "eval/metrics.h"
#include "eval/reference_chain.h"
#include "eval/revisit_oracle.h"
#include "eval/service_runner.h"

namespace topomap::eval {
namespace {

using nlohmann::json;

constexpr double kDegree = std::numbers::pi / 180.0;

Scenario::Options SceneOptions(const GeneraliseConfig& c, uint32_t seed,
                               Scenario::SeabedKind seabed, int level,
                               double step, double turn) {
  Scenario::Options o;
  o.path = Scenario::Path::kCourse;
  o.data_dir = c.data_dir;
  o.seed = seed;
  o.seabed = seabed;
  o.level = level;
  o.step_fraction = step;
  o.turn_rate_deg = turn;
  o.metres_per_pixel = c.metres_per_pixel;
  o.seabed_side_m = c.seabed_side_m;
  o.loop_length_m = c.loop_length_m;
  o.loops = c.loops;
  o.send_altimeter = c.send_altimeter;
  o.altitude_variation =
      std::max(c.min_altitude_variation,
               WaterConditions::Level(level).altitude_variation);
  return o;
}

// Read-only Localize of held-out views of the last pass (see
// GeneraliseConfig), each scored against the pose it was rendered at.
absl::StatusOr<json> LocalizeHeldOut(client::TopomapClient& client,
                                     const Scenario& scenario,
                                     const std::string& map,
                                     const GeneraliseConfig& c) {
  const VehicleTrack& t = scenario.vehicles()[0];
  const int last = t.pass.back();
  const double side = c.heldout_offset_fraction * scenario.FootprintWidthM();
  const Pose2d offset{0.0, side, c.heldout_turn_deg * kDegree};
  int asked = 0, ok = 0, not_found = 0, k = 0;
  std::vector<double> errors;
  json answers = json::array();
  for (int i = 0; i < t.frames(); ++i) {
    if (t.pass[i] != last || k++ % c.heldout_every != 0) continue;
    auto frame = scenario.MainFrameAt(0, i, offset, c.heldout_noise_seed);
    if (!frame.ok()) continue;  // off the seabed: not asked
    v1::LocalizeRequest req;
    req.set_map_id(map);
    v1::Observation* o = req.add_observations();
    o->set_sensor_id("cam");
    o->set_image(std::string(frame->jpeg.begin(), frame->jpeg.end()));
    if (scenario.options().send_altimeter) {
      o->set_altitude_m(frame->altimeter_m);
    }
    ++asked;
    auto r = client.Localize(req);
    if (r.ok()) {
      ++ok;
      const Pose2d got{r->pose().x(), r->pose().y(), r->pose().heading()};
      errors.push_back(Distance(got, Compose(t.poses[i], offset)));
      answers.push_back({{"i", i},
                         {"error_m", errors.back()},
                         {"confidence", r->confidence()},
                         {"support", r->supporting_matches()},
                         {"candidates", r->candidate_matches()},
                         {"map_sigma_m", r->map_position_sigma_m()}});
    } else if (r.status().code() == absl::StatusCode::kNotFound) {
      ++not_found;
      answers.push_back({{"i", i},
                         {"not_found", true},
                         {"reason", std::string(r.status().message())}});
    } else {
      return r.status();
    }
  }
  return json{
      {"frames", asked},
      {"ok", ok},
      {"not_found", not_found},
      {"ok_share", asked > 0 ? double(ok) / asked : 0.0},
      {"max_ok_error_m",
       errors.empty() ? 0.0 : *std::max_element(errors.begin(), errors.end())},
      {"median_ok_error_m", Median(errors)},
      {"answers", answers}};
}

// One scene through the server and the reference chain.
absl::StatusOr<json> RunScene(client::TopomapClient& client,
                              const GeneraliseConfig& c,
                              const Scenario::Options& o,
                              const std::string& map) {
  const auto start = std::chrono::steady_clock::now();
  auto scenario = Scenario::Create(o);
  if (!scenario.ok()) return scenario.status();
  const Scenario& s = **scenario;
  const VehicleTrack& t = s.vehicles()[0];

  // The reference chain renders the same bytes on its own thread while the
  // server maps them.
  absl::StatusOr<std::vector<ReferenceChain::Step>> reference =
      absl::UnknownError("not run");
  absl::StatusOr<std::vector<bool>> seeable = absl::UnknownError("not run");
  std::thread chain([&] {
    reference = RunReferenceChain(s, 0);
    seeable = SeeableRevisits(s, 0);
  });
  SensorSetup setup;
  setup.server_defaults = true;
  auto runs = MapScenario(client, s, map, setup);
  chain.join();
  if (!runs.ok()) return runs.status();
  if (!reference.ok()) return reference.status();
  if (!seeable.ok()) return seeable.status();
  const VehicleRun& run = (*runs)[0];

  std::vector<Pose2d> predicted, corrected, chained;
  std::vector<double> keypoints, reference_keypoints;
  for (const FrameRecord& f : run.frames) {
    predicted.push_back(f.predicted);
    corrected.push_back(f.corrected);
    keypoints.push_back(f.keypoints);
  }
  for (const ReferenceChain::Step& r : *reference) {
    chained.push_back(r.pose);
    reference_keypoints.push_back(r.keypoints);
  }
  const std::vector<Pose2d> odometry = ChainOdometry(predicted, corrected);

  json passes = json::array();
  int revisits = 0, revisits_localized = 0, lost = 0, relocalized = 0;
  int seeable_revisits = 0, seeable_localized = 0;
  for (const FrameRecord& f : run.frames) {
    lost += f.tracking == v1::TRACKING_STATE_LOST;
    relocalized += f.tracking == v1::TRACKING_STATE_RELOCALIZED;
  }
  for (int p = 0; p <= t.pass.back(); ++p) {
    int begin = t.frames(), end = 0, localized = 0, odometry_ok = 0,
        reference_ok = 0;
    for (int i = 0; i < t.frames(); ++i) {
      if (t.pass[i] != p) continue;
      begin = std::min(begin, i);
      end = i + 1;
      localized += run.frames[i].localized;
      odometry_ok += run.frames[i].odometry_ok;
      reference_ok += (*reference)[i].ok;
      if (p > 0) {
        ++revisits;
        revisits_localized += run.frames[i].localized;
        if ((*seeable)[i]) {
          ++seeable_revisits;
          seeable_localized += run.frames[i].localized;
        }
      }
    }
    const double n = std::max(1, end - begin);
    passes.push_back(
        {{"pass", p + 1},
         {"service_error_m", MeanPositionError(corrected, t.poses, begin, end)},
         {"odometry_error_m", MeanPositionError(odometry, t.poses, begin, end)},
         {"reference_error_m", MeanPositionError(chained, t.poses, begin, end)},
         {"localized_share", localized / n},
         {"odometry_ok_share", odometry_ok / n},
         {"reference_ok_share", reference_ok / n}});
  }
  // The per-frame trace: what the server said about each frame, beside
  // the truth and the plain chain, for reading a scene's failures.
  json trace = json::array();
  for (int i = 0; i < t.frames(); ++i) {
    const FrameRecord& f = run.frames[i];
    trace.push_back(
        {{"i", i},
         {"seeable", static_cast<bool>((*seeable)[i])},
         {"pass", t.pass[i] + 1},
         {"error_m", Distance(f.corrected, t.poses[i])},
         {"predicted_error_m", Distance(f.predicted, t.poses[i])},
         {"reference_error_m", Distance((*reference)[i].pose, t.poses[i])},
         {"heading_error_deg",
          std::abs(WrapAngle(f.corrected.heading - t.poses[i].heading)) /
              kDegree},
         {"state", v1::TrackingState_Name(f.tracking)},
         {"localized", f.localized},
         {"odometry_ok", f.odometry_ok},
         {"odometry_inliers", f.odometry_inliers},
         {"keypoints", f.keypoints},
         {"matches", f.localization_matches},
         {"support", f.localization_support},
         {"confidence", f.confidence}});
  }
  auto heldout = LocalizeHeldOut(client, s, map, c);
  // The map as it ends: each pass's places where they are now (moved by
  // every loop closure since), against the truth of the frame that laid
  // them.
  auto graph = client.GetMapGraph(map, /*include_trajectories=*/false);
  auto description = client.DescribeMap(map);
  (void)client.DeleteMap(map);
  if (!heldout.ok()) return heldout.status();
  if (!graph.ok()) return graph.status();
  if (!description.ok()) return description.status();
  std::map<int64_t, Pose2d> place_at;
  for (const v1::PlaceMsg& pm : graph->places) {
    place_at[pm.place_id()] = {pm.pose().x(), pm.pose().y(),
                               pm.pose().heading()};
  }
  std::vector<double> place_error_sum(passes.size(), 0.0);
  std::vector<int> place_count(passes.size(), 0);
  int optimized_frames = 0;
  for (int i = 0; i < t.frames(); ++i) {
    const FrameRecord& f = run.frames[i];
    optimized_frames += f.map_optimized;
    auto it = place_at.find(f.place_id);
    if (f.place_id == 0 || it == place_at.end()) continue;
    place_error_sum[t.pass[i]] += Distance(it->second, t.poses[i]);
    ++place_count[t.pass[i]];
  }
  for (size_t p = 0; p < passes.size(); ++p) {
    passes[p]["map_place_error_m"] =
        place_count[p] > 0 ? place_error_sum[p] / place_count[p] : 0.0;
  }
  const v1::LoopClosureDescription& lc = description->loop_closure();
  const json loop_closure = {{"optimizations", lc.optimizations()},
                             {"loop_constraints", lc.loop_constraints()},
                             {"loops_accepted", lc.loops_accepted()},
                             {"loops_rejected", lc.loops_rejected()},
                             {"optimized_frames", optimized_frames}};
  return json{
      {"seed", o.seed},
      {"seabed", SeabedKindName(o.seabed)},
      {"level", o.level},
      {"step_fraction", o.step_fraction},
      {"step_m", testing::PathLength(t.poses) / std::max(1, t.frames() - 1)},
      {"turn_rate_deg", o.turn_rate_deg},
      {"max_turn_deg", testing::MaxHeadingChange(t.poses) / kDegree},
      {"send_altimeter", o.send_altimeter},
      {"altitude_variation", o.altitude_variation},
      {"frames", t.frames()},
      {"passes", passes},
      {"revisit_localized_share",
       revisits > 0 ? double(revisits_localized) / revisits : 0.0},
      // Revisit frames an oracle that knows where they are can register
      // (revisit_oracle.h), and the share of those the service localised.
      {"revisit_seeable_share",
       revisits > 0 ? double(seeable_revisits) / revisits : 0.0},
      {"seeable_revisit_localized_share",
       seeable_revisits > 0 ? double(seeable_localized) / seeable_revisits
                            : 0.0},
      {"lost_share", double(lost) / std::max(1, t.frames())},
      {"relocalized", relocalized},
      {"keypoints_min", *std::min_element(keypoints.begin(), keypoints.end())},
      {"keypoints_median", Median(keypoints)},
      {"reference_keypoints_min", *std::min_element(reference_keypoints.begin(),
                                                    reference_keypoints.end())},
      {"reference_keypoints_median", Median(reference_keypoints)},
      {"localize", *heldout},
      {"loop_closure", loop_closure},
      {"trace", trace},
      {"seconds",
       std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
           .count()}};
}

// A column of the summary: a number read from one scene's JSON (nullopt
// when the scene has none). Adding a metric (IngestResult.tracking_state,
// say) is one more entry.
struct Column {
  std::string name;
  std::function<std::optional<double>(const json&)> read;
};

std::vector<Column> Columns(int passes) {
  std::vector<Column> columns;
  for (int p = 0; p < passes; ++p) {
    for (const char* field :
         {"service_error_m", "odometry_error_m", "reference_error_m",
          "localized_share", "map_place_error_m"}) {
      columns.push_back({absl::StrCat("pass", p + 1, "_", field),
                         [p, field](const json& s) -> std::optional<double> {
                           if (p >= static_cast<int>(s["passes"].size()))
                             return std::nullopt;
                           return s["passes"][p][field].get<double>();
                         }});
    }
  }
  auto field = [](std::string name, std::string a, std::string b = "") {
    return Column{std::move(name),
                  [a, b](const json& s) -> std::optional<double> {
                    const json& v = b.empty() ? s[a] : s[a][b];
                    return v.get<double>();
                  }};
  };
  columns.push_back(
      field("revisit_localized_share", "revisit_localized_share"));
  columns.push_back(field("revisit_seeable_share", "revisit_seeable_share"));
  columns.push_back(field("seeable_revisit_localized_share",
                          "seeable_revisit_localized_share"));
  columns.push_back(field("lost_share", "lost_share"));
  columns.push_back(field("relocalized", "relocalized"));
  columns.push_back(
      field("loop_optimizations", "loop_closure", "optimizations"));
  columns.push_back(field("localize_ok_share", "localize", "ok_share"));
  columns.push_back(
      field("localize_max_ok_error_m", "localize", "max_ok_error_m"));
  columns.push_back(field("keypoints_min", "keypoints_min"));
  columns.push_back(field("keypoints_median", "keypoints_median"));
  columns.push_back(field("max_turn_deg", "max_turn_deg"));
  return columns;
}

}  // namespace

std::string SeabedKindName(Scenario::SeabedKind kind) {
  switch (kind) {
    case Scenario::SeabedKind::kMixed:
      return "mixed";
    case Scenario::SeabedKind::kTextures:
      return "textures";
    case Scenario::SeabedKind::kSand:
      return "sand";
    case Scenario::SeabedKind::kDark:
      return "dark";
  }
  return "unknown";
}

std::optional<Scenario::SeabedKind> SeabedKindFromName(
    const std::string& name) {
  for (Scenario::SeabedKind k :
       {Scenario::SeabedKind::kMixed, Scenario::SeabedKind::kTextures,
        Scenario::SeabedKind::kSand, Scenario::SeabedKind::kDark}) {
    if (SeabedKindName(k) == name) return k;
  }
  return std::nullopt;
}

GeneraliseConfig GeneraliseConfig::Full() { return GeneraliseConfig(); }

GeneraliseConfig GeneraliseConfig::Small() {
  GeneraliseConfig c;
  // Every level, 20% steps (the CI scene), a sandy seabed and one
  // of photographs the defaults were never tuned on: 10 scenes of 216
  // frames.
  c.seeds = {1};
  c.seabeds = {Scenario::SeabedKind::kSand, Scenario::SeabedKind::kTextures};
  c.step_fractions = {0.2};
  c.turn_rates_deg = {10.0};
  return c;
}

json SummariseGeneralise(const json& scenes) {
  int passes = 0;
  std::map<std::pair<int, double>, std::vector<const json*>> groups;
  for (const json& s : scenes) {
    passes = std::max(passes, static_cast<int>(s["passes"].size()));
    groups[{s["level"].get<int>(), s["step_fraction"].get<double>()}].push_back(
        &s);
  }
  const std::vector<Column> columns = Columns(passes);
  json rows = json::array();
  for (const auto& [key, members] : groups) {
    json row = {{"level", key.first},
                {"step_fraction", key.second},
                {"scenes", members.size()}};
    for (const Column& c : columns) {
      std::vector<double> v;
      for (const json* s : members) {
        if (auto x = c.read(*s)) v.push_back(*x);
      }
      row[c.name] = Spread(v);
    }
    rows.push_back(std::move(row));
  }
  return rows;
}

absl::StatusOr<json> RunGeneralise(client::TopomapClient& client,
                                   const GeneraliseConfig& config) {
  if (config.heldout_every < 1) {
    return absl::InvalidArgumentError("heldout_every must be >= 1");
  }
  json scenes = json::array();
  int counter = 0;
  const size_t total = config.seeds.size() * config.seabeds.size() *
                       config.levels.size() * config.step_fractions.size() *
                       config.turn_rates_deg.size();
  for (uint32_t seed : config.seeds) {
    for (Scenario::SeabedKind seabed : config.seabeds) {
      for (int level : config.levels) {
        for (double step : config.step_fractions) {
          for (double turn : config.turn_rates_deg) {
            const Scenario::Options o =
                SceneOptions(config, seed, seabed, level, step, turn);
            const std::string map = absl::StrCat("eval-generalise-", ++counter);
            auto scene = RunScene(client, config, o, map);
            if (!scene.ok()) {
              return absl::Status(
                  scene.status().code(),
                  absl::StrCat("scene ", map, " (seed ", seed, ", ",
                               SeabedKindName(seabed), ", level ", level,
                               ", step ", step, ", turn ", turn,
                               "): ", scene.status().message()));
            }
            std::fprintf(
                stderr,
                "generalise %d/%zu: seed %u %s level %d step %.2f "
                "turn %.0f: last pass service %.2f m, reference "
                "%.2f m (%.0f s)\n",
                counter, total, seed, SeabedKindName(seabed).c_str(), level,
                step, turn,
                (*scene)["passes"].back()["service_error_m"].get<double>(),
                (*scene)["passes"].back()["reference_error_m"].get<double>(),
                (*scene)["seconds"].get<double>());
            scenes.push_back(*std::move(scene));
          }
        }
      }
    }
  }
  return json{{"experiment", "generalise"},
              {"metres_per_pixel", config.metres_per_pixel},
              {"seabed_side_m", config.seabed_side_m},
              {"loop_length_m", config.loop_length_m},
              {"loops", config.loops},
              {"send_altimeter", config.send_altimeter},
              {"scenes", scenes},
              {"summary", SummariseGeneralise(scenes)}};
}

}  // namespace topomap::eval
