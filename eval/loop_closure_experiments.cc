#include "eval/loop_closure_experiments.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <map>
#include <thread>
#include <utility>

#include "absl/strings/str_cat.h"
#include "core/testing/trajectories.h"
#include "eval/experiment_util.h"
#include "eval/generalise_experiment.h"
#include "eval/metrics.h"
#include "eval/reference_chain.h"
#include "eval/service_runner.h"

namespace topomap::eval {
namespace {

using nlohmann::json;

// The generalise experiment's camera and seabed (GeneraliseConfig).
constexpr double kMetresPerPixel = 0.01;
constexpr double kMinAltitudeVariation = 0.03;

Scenario::Options CommonOptions(const LoopClosureConfig& c, uint32_t seed,
                                Scenario::SeabedKind seabed, int level) {
  Scenario::Options o;
  o.data_dir = c.data_dir;
  o.seed = seed;
  o.seabed = seabed;
  o.level = level;
  o.metres_per_pixel = kMetresPerPixel;
  o.send_altimeter = false;
  o.altitude_variation = std::max(
      kMinAltitudeVariation, WaterConditions::Level(level).altitude_variation);
  return o;
}

// The map as it ends, scored against the truth: every place where the
// server puts it now, against the true pose of the frame that laid it.
struct FinalMap {
  std::vector<double> pass_error_m;  // mean place error per pass (0-based)
  double error_m = 0.0;              // over every place
  double error_others_m = 0.0;       // over every place but `skip`'s
  double ate_m = 0.0;                // of the places, rigidly aligned
  int places = 0;
  v1::LoopClosureDescription loop_closure;
  int optimized_frames = 0;
};

absl::StatusOr<FinalMap> ScoreFinalMap(client::TopomapClient& client,
                                       const std::string& map,
                                       const VehicleRun& run,
                                       const VehicleTrack& track,
                                       int skip = -1) {
  auto graph = client.GetMapGraph(map, /*include_trajectories=*/false);
  auto description = client.DescribeMap(map);
  if (!graph.ok()) return graph.status();
  if (!description.ok()) return description.status();
  std::map<int64_t, Pose2d> place_at;
  for (const v1::PlaceMsg& pm : graph->places) {
    place_at[pm.place_id()] = {pm.pose().x(), pm.pose().y(),
                               pm.pose().heading()};
  }
  FinalMap out;
  const int passes =
      1 + *std::max_element(track.pass.begin(), track.pass.end());
  std::vector<double> sum(passes, 0.0);
  std::vector<int> count(passes, 0);
  std::vector<Pose2d> estimate, truth;
  double all = 0.0, others = 0.0;
  int n_others = 0;
  for (size_t i = 0; i < run.frames.size(); ++i) {
    const FrameRecord& f = run.frames[i];
    out.optimized_frames += f.map_optimized;
    auto it = place_at.find(f.place_id);
    if (f.place_id == 0 || it == place_at.end()) continue;
    const double e = Distance(it->second, track.poses[i]);
    all += e;
    if (static_cast<int>(i) != skip) others += e, ++n_others;
    estimate.push_back(it->second);
    truth.push_back(track.poses[i]);
    if (track.pass[i] >= 0) {
      sum[track.pass[i]] += e;
      ++count[track.pass[i]];
    }
  }
  for (int p = 0; p < passes; ++p) {
    out.pass_error_m.push_back(count[p] > 0 ? sum[p] / count[p] : 0.0);
  }
  out.places = static_cast<int>(estimate.size());
  out.error_m = estimate.empty() ? 0.0 : all / estimate.size();
  out.error_others_m = n_others > 0 ? others / n_others : 0.0;
  out.ate_m = AbsoluteTrajectoryRmse(estimate, truth);
  out.loop_closure = description->loop_closure();
  return out;
}

json LoopClosureJson(const FinalMap& m) {
  const v1::LoopClosureDescription& lc = m.loop_closure;
  return {{"optimizations", lc.optimizations()},
          {"loop_constraints", lc.loop_constraints()},
          {"loops_accepted", lc.loops_accepted()},
          {"loops_rejected", lc.loops_rejected()},
          {"optimized_frames", m.optimized_frames}};
}

// One run of a scene through the server, scored.
struct Mapped {
  VehicleRun run;
  FinalMap map;
};

absl::StatusOr<Mapped> MapAndScore(client::TopomapClient& client,
                                   const Scenario& scenario,
                                   const std::string& experiment,
                                   const RunOptions& options, int skip = -1) {
  const std::string map = NewMapId(experiment);
  SensorSetup setup;
  setup.server_defaults = true;
  auto runs = MapScenario(client, scenario, map, setup, options);
  if (!runs.ok()) {
    (void)client.DeleteMap(map);
    return runs.status();
  }
  auto scored =
      ScoreFinalMap(client, map, (*runs)[0], scenario.vehicles()[0], skip);
  (void)client.DeleteMap(map);
  if (!scored.ok()) return scored.status();
  return Mapped{std::move((*runs)[0]), *std::move(scored)};
}

json Pose(const Pose2d& p) {
  return {{"x", p.x}, {"y", p.y}, {"heading", p.heading}};
}

}  // namespace

LoopClosureConfig LoopClosureConfig::Full() { return {}; }

LoopClosureConfig LoopClosureConfig::Small() {
  LoopClosureConfig c;
  c.seeds = {1};
  c.seabeds = {Scenario::SeabedKind::kMixed};
  c.levels = {0};
  c.area_side_m = 10.0;
  return c;
}

absl::StatusOr<json> RunFalseLoop(client::TopomapClient& client,
                                  const LoopClosureConfig& c) {
  if (!(c.false_distance_m >= 5.0 && c.false_distance_m <= 20.0) ||
      !(c.false_at >= 0.0 && c.false_at < 1.0)) {
    return absl::InvalidArgumentError(
        "false_distance_m must be in [5, 20] and false_at in [0, 1)");
  }
  json scenes = json::array();
  std::map<std::string, std::vector<double>> changes, changes_others;
  for (uint32_t seed : c.seeds) {
    for (Scenario::SeabedKind seabed : c.seabeds) {
      for (int level : c.levels) {
        const auto start = std::chrono::steady_clock::now();
        Scenario::Options o = CommonOptions(c, seed, seabed, level);
        // GeneraliseConfig::Small()'s course.
        o.path = Scenario::Path::kCourse;
        o.seabed_side_m = 21.0;
        o.loop_length_m = 46.0;
        o.loops = 3;
        o.step_fraction = 0.2;
        o.turn_rate_deg = 10.0;
        auto scenario = Scenario::Create(o);
        if (!scenario.ok()) return scenario.status();
        const Scenario& s = **scenario;
        const VehicleTrack& t = s.vehicles()[0];
        // The false frame: `false_at` into the second pass; the place it
        // is mistaken for: the first pass's pose nearest false_distance_m
        // away from it.
        std::vector<int> second;
        for (int i = 0; i < t.frames(); ++i) {
          if (t.pass[i] == 1) second.push_back(i);
        }
        if (second.empty()) return absl::InternalError("no second pass");
        const int at = second[static_cast<int>(c.false_at * second.size())];
        int other = -1;
        double best = 1e9;
        for (int j = 0; j < t.frames() && t.pass[j] == 0; ++j) {
          const double d =
              std::abs(Distance(t.poses[j], t.poses[at]) - c.false_distance_m);
          if (d < best) best = d, other = j;
        }
        const double distance = Distance(t.poses[other], t.poses[at]);

        json scene = {{"seed", seed},
                      {"seabed", SeabedKindName(seabed)},
                      {"level", level},
                      {"frames", t.frames()},
                      {"false_frame", at},
                      {"mistaken_for_frame", other},
                      {"false_distance_m", distance}};
        auto base = MapAndScore(client, s, "falseloop", RunOptions{}, at);
        if (!base.ok()) return base.status();
        auto describe = [&](const Mapped& m) {
          return json{
              {"map_error_m", m.map.error_m},
              {"map_error_others_m", m.map.error_others_m},
              {"map_ate_m", m.map.ate_m},
              {"map_pass_error_m", m.map.pass_error_m},
              {"places", m.map.places},
              {"false_frame_state",
               v1::TrackingState_Name(m.run.frames[at].tracking)},
              {"false_frame_corrected", Pose(m.run.frames[at].corrected)},
              {"loop_closure", LoopClosureJson(m.map)}};
        };
        scene["clean"] = describe(*base);

        RunOptions splice;
        splice.edit = [&](int vehicle, int index, v1::Frame* frame) {
          if (vehicle != 0 || index != at) return;
          SensorSetup setup;
          setup.server_defaults = true;
          const v1::Frame elsewhere = MakeFrame(s, setup, 0, other);
          *frame->mutable_observations() = elsewhere.observations();
        };
        RunOptions prior;
        prior.edit = [&](int vehicle, int index, v1::Frame* frame) {
          if (vehicle != 0 || index != at) return;
          v1::Pose2d* p = frame->mutable_pose_prior();
          p->set_x(t.poses[other].x);
          p->set_y(t.poses[other].y);
          p->set_heading(t.poses[other].heading);
        };
        for (const auto& [name, options] :
             {std::pair<std::string, RunOptions>{"splice", splice},
              std::pair<std::string, RunOptions>{"prior", prior}}) {
          auto injected = MapAndScore(client, s, "falseloop", options, at);
          if (!injected.ok()) return injected.status();
          json d = describe(*injected);
          const double change =
              base->map.error_m > 0
                  ? injected->map.error_m / base->map.error_m - 1.0
                  : 0.0;
          const double change_others =
              base->map.error_others_m > 0
                  ? injected->map.error_others_m / base->map.error_others_m -
                        1.0
                  : 0.0;
          d["relative_change"] = change;
          d["relative_change_others"] = change_others;
          changes[name].push_back(change);
          changes_others[name].push_back(change_others);
          scene[name] = std::move(d);
        }
        scene["seconds"] = std::chrono::duration<double>(
                               std::chrono::steady_clock::now() - start)
                               .count();
        std::fprintf(stderr, "falseloop: %s\n", scene.dump().c_str());
        scenes.push_back(std::move(scene));
      }
    }
  }
  json summary = json::object();
  for (const auto& [name, v] : changes) {
    summary[name] = {{"scenes", v.size()},
                     {"relative_change", Spread(v)},
                     {"relative_change_others", Spread(changes_others[name])}};
  }
  return json{{"experiment", "falseloop"},
              {"false_distance_m", c.false_distance_m},
              {"scenes", scenes},
              {"summary", summary}};
}

absl::StatusOr<json> RunSurveyArea(client::TopomapClient& client,
                                   const LoopClosureConfig& c) {
  constexpr double kSpacing = 160 * kMetresPerPixel;  // Scenario's lanes
  constexpr double kFootprintHeight = 240 * kMetresPerPixel;
  // Scenario's margin: half the image diagonal at the highest altitude and
  // 0.2 m.
  const double margin =
      0.5 * std::hypot(320.0, 240.0) * kMetresPerPixel * 1.3 + 0.2;
  const int lanes =
      1 + static_cast<int>(
              std::ceil((c.area_side_m - kFootprintHeight) / kSpacing - 1e-9));
  json runs = json::array();
  for (uint32_t seed : c.seeds) {
    Scenario::Options o = CommonOptions(c, seed, c.area_seabed, c.area_level);
    o.path = Scenario::Path::kLawnmower;
    o.loops = 2;
    o.lanes = lanes;
    o.lane_length_m = c.area_side_m;
    o.step_m = c.area_step_m;
    o.seabed_side_m = c.area_side_m + 2 * margin + 0.1;
    auto scenario = Scenario::Create(o);
    if (!scenario.ok()) return scenario.status();
    const Scenario& s = **scenario;
    const VehicleTrack& t = s.vehicles()[0];

    auto reference = RunReferenceChain(s, 0);
    if (!reference.ok()) return reference.status();
    std::vector<Pose2d> chained;
    for (const ReferenceChain::Step& r : *reference) chained.push_back(r.pose);

    for (bool loop_closure : {true, false}) {
      const auto start = std::chrono::steady_clock::now();
      RunOptions options;
      options.map_options.set_loop_closure(loop_closure);
      auto mapped = MapAndScore(client, s, "area", options);
      if (!mapped.ok()) return mapped.status();
      std::vector<Pose2d> predicted, corrected;
      for (const FrameRecord& f : mapped->run.frames) {
        predicted.push_back(f.predicted);
        corrected.push_back(f.corrected);
      }
      const std::vector<Pose2d> odometry = ChainOdometry(predicted, corrected);
      json passes = json::array();
      int localized_revisits = 0, revisits = 0;
      for (int p = 0; p <= 1; ++p) {
        int begin = t.frames(), end = 0, localized = 0;
        for (int i = 0; i < t.frames(); ++i) {
          if (t.pass[i] != p) continue;
          begin = std::min(begin, i);
          end = i + 1;
          localized += mapped->run.frames[i].localized;
          if (p > 0)
            ++revisits, localized_revisits += mapped->run.frames[i].localized;
        }
        passes.push_back({{"pass", p + 1},
                          {"frames", end - begin},
                          {"corrected_error_m",
                           MeanPositionError(corrected, t.poses, begin, end)},
                          {"odometry_error_m",
                           MeanPositionError(odometry, t.poses, begin, end)},
                          {"reference_error_m",
                           MeanPositionError(chained, t.poses, begin, end)},
                          {"map_place_error_m", mapped->map.pass_error_m[p]},
                          {"localized_share",
                           double(localized) / std::max(1, end - begin)}});
      }
      runs.push_back(
          {{"seed", seed},
           {"loop_closure", loop_closure},
           {"seabed", SeabedKindName(c.area_seabed)},
           {"level", c.area_level},
           {"lanes", lanes},
           {"lane_length_m", c.area_side_m},
           {"lane_spacing_m", kSpacing},
           {"step_m", c.area_step_m},
           {"frames", t.frames()},
           {"path_length_m", testing::PathLength(t.poses)},
           {"passes", passes},
           {"corrected_ate_m", AbsoluteTrajectoryRmse(corrected, t.poses)},
           {"odometry_ate_m", AbsoluteTrajectoryRmse(odometry, t.poses)},
           {"reference_ate_m", AbsoluteTrajectoryRmse(chained, t.poses)},
           {"map_place_ate_m", mapped->map.ate_m},
           {"map_place_error_m", mapped->map.error_m},
           {"places", mapped->map.places},
           {"revisit_localized_share",
            double(localized_revisits) / std::max(1, revisits)},
           {"loop_closure_counters", LoopClosureJson(mapped->map)},
           {"seconds", std::chrono::duration<double>(
                           std::chrono::steady_clock::now() - start)
                           .count()}});
      std::fprintf(stderr, "area: seed %u loop_closure %d: %s\n", seed,
                   loop_closure, runs.back().dump().substr(0, 400).c_str());
    }
  }
  return json{{"experiment", "area"}, {"runs", runs}};
}

}  // namespace topomap::eval
