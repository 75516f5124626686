#include "eval/experiments.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <optional>
#include <random>

#include "absl/strings/str_cat.h"
#include "core/engine/engine_types.h"
#include "core/engine/map_engine.h"
#include "core/engine/perception.h"
#include "core/gcs/bmu_search.h"
#include "core/gcs/prototype_store.h"
#include "eval/experiment_util.h"
#include "eval/metrics.h"
#include "eval/scene/scenario.h"
#include "eval/service_runner.h"
#include "storage/sqlite_store.h"

namespace topomap::eval {
namespace {

using nlohmann::json;

// The first paper's Table I: frames at which the map was measured.
constexpr int kPaperFrames[] = {50, 120, 171, 342, 684, 1026};

// What every experiment's scenario takes from the config.
Scenario::Options ScenarioOptions(const EvalConfig& config, Scenario::Path path,
                                  int level) {
  Scenario::Options o;
  o.path = path;
  o.level = level;
  o.image_width = config.image_width;
  o.data_dir = config.data_dir;
  return o;
}

absl::StatusOr<std::unique_ptr<Scenario>> MakeScenario(const EvalConfig& config,
                                                       Scenario::Path path,
                                                       int frames_per_loop,
                                                       int loops, int level,
                                                       int vehicles = 1) {
  Scenario::Options o = ScenarioOptions(config, path, level);
  o.frames_per_loop = frames_per_loop;
  o.loops = loops;
  o.vehicles = vehicles;
  return Scenario::Create(o);
}

json PoseXY(const Pose2d& p) { return json::array({p.x, p.y}); }

// One vehicle's run as three trajectories: the truth, the odometry alone
// (ChainOdometry) and the corrected pose.
struct Trajectories {
  explicit Trajectories(const VehicleRun& run) : run(run) {
    std::vector<Pose2d> predicted;
    for (const FrameRecord& f : run.frames) {
      truth.push_back(f.truth);
      predicted.push_back(f.predicted);
      corrected.push_back(f.corrected);
    }
    odometry = ChainOdometry(predicted, corrected);
  }
  const VehicleRun& run;
  std::vector<Pose2d> truth, odometry, corrected;
};

// A contiguous stretch of a run, frames [begin, end).
struct Span {
  int begin = 0;
  int end = 0;
};

// Mean position error of odometry and of the corrected pose over `s`, their
// ratio and the share of its frames the server localised (Table II's
// columns).
json SpanErrors(const Trajectories& t, Span s) {
  int localized = 0;
  for (int i = s.begin; i < s.end; ++i) localized += t.run.frames[i].localized;
  const double eo = MeanPositionError(t.odometry, t.truth, s.begin, s.end);
  const double ec = MeanPositionError(t.corrected, t.truth, s.begin, s.end);
  return {{"odometry_error_m", eo},
          {"corrected_error_m", ec},
          {"ratio", eo > 0 ? ec / eo : 0.0},
          {"localized_share",
           s.end > s.begin ? static_cast<double>(localized) / (s.end - s.begin)
                           : 0.0}};
}

// The per-pass analysis of one vehicle's run (Table II): SpanErrors per
// pass, normalised by odometry's largest pass error, and ATE and RPE over
// the whole run.
json AnalysePasses(const Trajectories& t, const std::vector<Span>& spans,
                   bool series) {
  json passes = json::array();
  double max_odometry = 0.0;
  for (size_t p = 0; p < spans.size(); ++p) {
    json pass = SpanErrors(t, spans[p]);
    pass["pass"] = p + 1;
    max_odometry =
        std::max(max_odometry, pass["odometry_error_m"].get<double>());
    passes.push_back(std::move(pass));
  }
  for (json& p : passes) {
    p["odometry_normalised"] =
        max_odometry > 0 ? p["odometry_error_m"].get<double>() / max_odometry
                         : 0;
    p["corrected_normalised"] =
        max_odometry > 0 ? p["corrected_error_m"].get<double>() / max_odometry
                         : 0;
  }
  const RelativePoseError rpe_o = RelativeError(t.odometry, t.truth, 10);
  const RelativePoseError rpe_c = RelativeError(t.corrected, t.truth, 10);
  json out = {
      {"frames", t.run.frames.size()},
      {"path_length_m",
       [&] {
         double d = 0;
         for (size_t i = 1; i < t.truth.size(); ++i)
           d += Distance(t.truth[i - 1], t.truth[i]);
         return d;
       }()},
      {"passes", passes},
      {"odometry_ate_rmse_m", AbsoluteTrajectoryRmse(t.odometry, t.truth)},
      {"corrected_ate_rmse_m", AbsoluteTrajectoryRmse(t.corrected, t.truth)},
      {"odometry_rpe10_m", rpe_o.translation_rmse_m},
      {"corrected_rpe10_m", rpe_c.translation_rmse_m},
      {"odometry_rpe10_rad", rpe_o.rotation_rmse_rad},
      {"corrected_rpe10_rad", rpe_c.rotation_rmse_rad},
  };
  if (series) {
    json tr = json::array(), o = json::array(), c = json::array();
    for (size_t i = 0; i < t.truth.size(); ++i) {
      tr.push_back(PoseXY(t.truth[i]));
      o.push_back(PoseXY(t.odometry[i]));
      c.push_back(PoseXY(t.corrected[i]));
    }
    out["truth_xy"] = tr;
    out["odometry_xy"] = o;
    out["corrected_xy"] = c;
  }
  return out;
}

// A loop run's passes: `loops` spans of frames_per_loop frames.
json AnalyseLoop(const VehicleRun& run, int frames_per_loop, int loops,
                 bool series) {
  std::vector<Span> spans;
  for (int p = 0; p < loops; ++p) {
    spans.push_back({p * frames_per_loop, (p + 1) * frames_per_loop});
  }
  return AnalysePasses(Trajectories(run), spans, series);
}

// The contiguous stretches of `labels` equal to `value`, in order.
std::vector<Span> SpansOf(const std::vector<int>& labels, int value) {
  std::vector<Span> spans;
  for (int i = 0; i < static_cast<int>(labels.size()); ++i) {
    if (labels[i] != value) continue;
    if (spans.empty() || spans.back().end != i) spans.push_back({i, i});
    spans.back().end = i + 1;
  }
  return spans;
}

GcsSetting Setting(std::string name, std::optional<double> insertion_distance,
                   std::optional<int> lambda, std::optional<int> max_nodes) {
  GcsSetting s;
  s.name = std::move(name);
  if (insertion_distance) s.gcs.set_insertion_distance(*insertion_distance);
  if (lambda) s.gcs.set_lambda(*lambda);
  if (max_nodes) s.gcs.set_max_nodes(*max_nodes);
  return s;
}

// The "nodes" experiment's settings. The camera's default grows by the
// distance rule (insertion_distance 200, lambda 0); the first paper grew by
// Fritzke's lambda alone. `cap` is a cap between the paper's 683 nodes and
// the default's count.
std::vector<GcsSetting> NodeSettings(int cap) {
  return {
      Setting("default", std::nullopt, std::nullopt, std::nullopt),
      Setting("insertion_distance 250", 250.0, std::nullopt, std::nullopt),
      Setting("lambda 100, no distance rule", 0.0, 100, std::nullopt),
      Setting("lambda 300, no distance rule", 0.0, 300, std::nullopt),
      Setting(absl::StrCat("max_nodes ", cap), std::nullopt, std::nullopt, cap),
      Setting("max_nodes 683 (the paper's count)", std::nullopt, std::nullopt,
              683),
  };
}

// The fields set in `g`, as JSON.
json GcsJson(const v1::GcsSpec& g) {
  json j = json::object();
  if (g.has_eps_b()) j["eps_b"] = g.eps_b();
  if (g.has_eps_n()) j["eps_n"] = g.eps_n();
  if (g.has_lambda()) j["lambda"] = g.lambda();
  if (g.has_insertion_distance()) {
    j["insertion_distance"] = g.insertion_distance();
  }
  if (g.has_alpha()) j["alpha"] = g.alpha();
  if (g.has_beta()) j["beta"] = g.beta();
  if (g.has_deletion_interval()) j["deletion_interval"] = g.deletion_interval();
  if (g.has_max_nodes()) j["max_nodes"] = g.max_nodes();
  return j;
}

}  // namespace

EvalConfig EvalConfig::Full() {
  EvalConfig c;
  c.gcs_settings = NodeSettings(5000);
  return c;
}

EvalConfig EvalConfig::Small() {
  EvalConfig c;
  c.gcs_settings = NodeSettings(1500);
  c.frames_per_loop = 60;
  c.robustness_levels = {0, 2, 4};
  c.robustness_frames_per_loop = 48;
  c.fusion_frames_per_loop = 96;
  c.vehicle_counts = {1, 2};
  c.cost_frames_per_loop = 30;
  c.quality_frames = 8;
  c.survey_step_m = 0.1;
  return c;
}

absl::StatusOr<json> RunLoop(client::TopomapClient& client,
                             const EvalConfig& config) {
  auto scenario =
      MakeScenario(config, Scenario::Path::kLoop3, config.frames_per_loop,
                   config.loops, config.level);
  if (!scenario.ok()) return scenario.status();
  const std::string map = NewMapId("loop");
  auto runs = MapScenario(client, **scenario, map, SensorSetup());
  if (!runs.ok()) return runs.status();
  const VehicleRun& run = (*runs)[0];

  // Table I at the paper's frame counts, scaled to this run's length.
  const int total = static_cast<int>(run.frames.size());
  json growth = json::array();
  int64_t keypoints = 0;
  size_t next = 0;
  for (int i = 0; i < total; ++i) {
    keypoints += run.frames[i].keypoints;
    while (next < std::size(kPaperFrames) &&
           std::lround(kPaperFrames[next] * total / 1026.0) == i + 1) {
      growth.push_back({{"paper_frames", kPaperFrames[next]},
                        {"frames", i + 1},
                        {"keypoints", keypoints},
                        {"nodes", run.frames[i].node_count}});
      ++next;
    }
  }
  json nodes = json::array(), latency = json::array();
  for (const FrameRecord& f : run.frames) {
    nodes.push_back(f.node_count);
    latency.push_back(f.latency_ms);
  }
  json out = AnalyseLoop(run, config.frames_per_loop, config.loops, true);
  out["experiment"] = "loop";
  out["level"] = config.level;
  out["growth"] = growth;
  out["nodes_per_frame"] = nodes;
  out["latency_ms_per_frame"] = latency;
  (void)client.DeleteMap(map);
  return out;
}

absl::StatusOr<json> RunRobustness(client::TopomapClient& client,
                                   const EvalConfig& config) {
  json levels = json::array();
  for (int level : config.robustness_levels) {
    auto scenario = MakeScenario(config, Scenario::Path::kLoop3,
                                 config.robustness_frames_per_loop, 3, level);
    if (!scenario.ok()) return scenario.status();
    json entry = {{"level", level}};
    // As the papers ran (SIFT on the raw frame), then with CLAHE.
    for (bool clahe : {false, true}) {
      SensorSetup setup;
      setup.equalize_contrast = clahe;
      const std::string map =
          NewMapId(absl::StrCat("water", level, clahe ? "-clahe" : ""));
      auto runs = MapScenario(client, **scenario, map, setup);
      if (!runs.ok()) return runs.status();
      json r =
          AnalyseLoop((*runs)[0], config.robustness_frames_per_loop, 3, false);
      double keypoints = 0;
      int odometry_ok = 0;
      for (const FrameRecord& f : (*runs)[0].frames) {
        keypoints += f.keypoints;
        odometry_ok += f.odometry_ok;
      }
      const double n = static_cast<double>((*runs)[0].frames.size());
      r["mean_keypoints"] = keypoints / n;
      r["odometry_ok_share"] = odometry_ok / n;
      entry[clahe ? "clahe" : "plain"] = r;
      (void)client.DeleteMap(map);
    }
    levels.push_back(entry);
  }
  return json{{"experiment", "robustness"}, {"levels", levels}};
}

absl::StatusOr<json> RunFusion(client::TopomapClient& client,
                               const EvalConfig& config) {
  const int per_loop = config.fusion_frames_per_loop;
  auto scenario =
      MakeScenario(config, Scenario::Path::kLoop3, per_loop, 2, config.level);
  if (!scenario.ok()) return scenario.status();
  SensorSetup cam_only, cam2_only, both;
  cam2_only.main = false;
  cam2_only.second = true;
  both.second = true;
  const std::string m_cam = NewMapId("cam"), m_cam2 = NewMapId("cam2"),
                    m_both = NewMapId("fused");
  int64_t presented[2] = {0, 0};
  for (const auto& [map, setup, slot] :
       {std::tuple{m_cam, cam_only, 0}, std::tuple{m_cam2, cam2_only, 1},
        std::tuple{m_both, both, -1}}) {
    auto runs = MapScenario(client, **scenario, map, setup);
    if (!runs.ok()) return runs.status();
    if (slot >= 0) {
      for (const FrameRecord& f : (*runs)[0].frames)
        presented[slot] += f.keypoints;
    }
  }
  const std::vector<Pose2d>& truth = (*scenario)->vehicles()[0].poses;
  json sensors = json::array();
  const char* names[2] = {"cam", "cam2"};
  const SensorSetup alone[2] = {cam_only, cam2_only};
  const std::string single_map[2] = {m_cam, m_cam2};
  for (int s = 0; s < 2; ++s) {
    // Each sensor alone localises the second pass against its own map and
    // against the fused one; errors summed where both found a fix.
    auto without = LocalizeFrames(client, **scenario, single_map[s], alone[s],
                                  per_loop, 2 * per_loop);
    auto with = LocalizeFrames(client, **scenario, m_both, alone[s], per_loop,
                               2 * per_loop);
    if (!without.ok()) return without.status();
    if (!with.ok()) return with.status();
    double acc_without = 0, acc_with = 0;
    int both_fixed = 0, fixed_without = 0, fixed_with = 0;
    json series_without = json::array(), series_with = json::array();
    for (int k = 0; k < per_loop; ++k) {
      fixed_without += (*without)[k].has_value();
      fixed_with += (*with)[k].has_value();
      if (!(*without)[k] || !(*with)[k]) continue;
      ++both_fixed;
      acc_without += Distance(*(*without)[k], truth[per_loop + k]);
      acc_with += Distance(*(*with)[k], truth[per_loop + k]);
      series_without.push_back(acc_without);
      series_with.push_back(acc_with);
    }
    auto desc = client.DescribeMap(m_both);
    auto single = client.DescribeMap(single_map[s]);
    if (!desc.ok()) return desc.status();
    if (!single.ok()) return single.status();
    int fused_nodes = 0;
    for (const auto& d : desc->sensors()) {
      if (d.spec().sensor_id() == names[s]) fused_nodes = d.nodes();
    }
    const int nodes = single->nodes();
    sensors.push_back(
        {{"sensor", names[s]},
         {"trust", s == 0 ? both.main_trust : both.second_trust},
         {"presented_descriptors", presented[s]},
         {"nodes", nodes},
         {"nodes_fused_map", fused_nodes},
         {"compression",
          presented[s] > 0 ? 1.0 - double(nodes) / presented[s] : 0},
         {"frames_compared", both_fixed},
         {"localized_without", fixed_without},
         {"localized_with", fixed_with},
         {"accumulated_error_without_m", acc_without},
         {"accumulated_error_with_m", acc_with},
         {"gain", acc_without > 0 ? 1.0 - acc_with / acc_without : 0.0},
         {"accumulated_without_series", series_without},
         {"accumulated_with_series", series_with}});
  }
  for (const std::string& m : {m_cam, m_cam2, m_both})
    (void)client.DeleteMap(m);
  return json{{"experiment", "fusion"},
              {"level", config.level},
              {"frames_per_pass", per_loop},
              {"sensors", sensors}};
}

absl::StatusOr<json> RunCost(client::TopomapClient& client,
                             const EvalConfig& config) {
  json runs_out = json::array();
  for (int vehicles : config.vehicle_counts) {
    auto scenario =
        MakeScenario(config, Scenario::Path::kCrossing,
                     config.cost_frames_per_loop, 3, config.level, vehicles);
    if (!scenario.ok()) return scenario.status();
    const std::string map = NewMapId(absl::StrCat("cost", vehicles));
    auto runs = MapScenario(client, **scenario, map, SensorSetup());
    if (!runs.ok()) return runs.status();
    // MapScenario renders every frame before it sends the first; the rate
    // counts the sending only (the busiest vehicle's sum of latencies).
    double busiest_ms = 0;
    int frames = 0;
    json latency = json::array(), nodes = json::array();
    std::vector<double> all;
    for (const VehicleRun& r : *runs) {
      double sum = 0;
      for (const FrameRecord& f : r.frames) {
        sum += f.latency_ms;
        all.push_back(f.latency_ms);
        if (&r == &(*runs)[0]) {
          latency.push_back(f.latency_ms);
          nodes.push_back(f.node_count);
        }
      }
      busiest_ms = std::max(busiest_ms, sum);
      frames += static_cast<int>(r.frames.size());
    }
    std::sort(all.begin(), all.end());
    auto pct = [&](double q) {
      return all.empty()
                 ? 0.0
                 : all[std::min(all.size() - 1, size_t(q * all.size()))];
    };
    runs_out.push_back({{"vehicles", vehicles},
                        {"frames", frames},
                        {"frames_per_second", frames / (busiest_ms / 1000.0)},
                        {"latency_p50_ms", pct(0.5)},
                        {"latency_p99_ms", pct(0.99)},
                        {"final_nodes", (*runs)[0].frames.back().node_count},
                        {"latency_ms_vehicle1", latency},
                        {"nodes_vehicle1", nodes}});
    (void)client.DeleteMap(map);
  }
  return json{
      {"experiment", "cost"}, {"level", config.level}, {"runs", runs_out}};
}

absl::StatusOr<json> RunSurvey(client::TopomapClient& client,
                               const EvalConfig& config) {
  Scenario::Options o =
      ScenarioOptions(config, Scenario::Path::kLawnmower, config.level);
  o.loops = config.survey_passes;
  o.lane_length_m = config.survey_lane_length_m;
  o.step_m = config.survey_step_m;
  auto scenario = Scenario::Create(o);
  if (!scenario.ok()) return scenario.status();
  const VehicleTrack& track = (*scenario)->vehicles()[0];
  std::vector<Span> passes;
  for (int p = 0; p < config.survey_passes; ++p) {
    const std::vector<Span> s = SpansOf(track.pass, p);
    if (s.size() != 1) return absl::InternalError("survey: a pass is split");
    passes.push_back(s[0]);
  }
  const std::string map = NewMapId("survey");
  auto runs = MapScenario(client, **scenario, map, SensorSetup());
  (void)client.DeleteMap(map);
  if (!runs.ok()) return runs.status();
  const VehicleRun& run = (*runs)[0];
  const Trajectories t(run);
  json out = AnalysePasses(t, passes, true);

  std::vector<int64_t> keypoints_to(run.frames.size() + 1, 0);
  for (size_t i = 0; i < run.frames.size(); ++i) {
    keypoints_to[i + 1] = keypoints_to[i] + run.frames[i].keypoints;
  }
  auto nodes_before = [&](int i) {
    return i > 0 ? run.frames[i - 1].node_count : 0;
  };
  for (size_t p = 0; p < passes.size(); ++p) {
    const Span s = passes[p];
    json& pass = out["passes"][p];
    const int nodes = run.frames[s.end - 1].node_count;
    pass["frames"] = s.end - s.begin;
    pass["nodes"] = nodes;  // after the pass
    pass["nodes_added"] = nodes - nodes_before(s.begin);
    pass["keypoints"] = keypoints_to[s.end];  // since the first frame
    pass["nodes_per_keypoint"] =
        keypoints_to[s.end] > 0 ? double(nodes) / keypoints_to[s.end] : 0.0;
  }
  // Per lane of every pass: on the first pass the first lane has only its
  // own frames to localise against, while each later lane overlaps the one
  // before it by a third of the footprint.
  json lanes = json::array();
  const int lane_count =
      1 + *std::max_element(track.lane.begin(), track.lane.end());
  for (size_t p = 0; p < passes.size(); ++p) {
    for (int l = 0; l < lane_count; ++l) {
      for (const Span& s : SpansOf(track.lane, l)) {
        if (s.begin < passes[p].begin || s.end > passes[p].end) continue;
        json lane = SpanErrors(t, s);
        lane["pass"] = p + 1;
        lane["lane"] = l + 1;
        lane["frames"] = s.end - s.begin;
        lane["nodes_added"] =
            run.frames[s.end - 1].node_count - nodes_before(s.begin);
        lanes.push_back(std::move(lane));
      }
    }
  }
  json transits = json::array();
  for (const Span& s : SpansOf(track.pass, -1)) {
    json transit = SpanErrors(t, s);
    transit["frames"] = s.end - s.begin;
    transits.push_back(std::move(transit));
  }
  json nodes = json::array();
  for (const FrameRecord& f : run.frames) nodes.push_back(f.node_count);
  out["experiment"] = "survey";
  out["level"] = config.level;
  out["lanes_per_pass"] = lane_count;
  out["lane_length_m"] = config.survey_lane_length_m;
  out["lane_spacing_m"] = 0.8;
  out["step_m"] = config.survey_step_m;
  out["lanes"] = lanes;
  out["transits"] = transits;
  out["nodes_per_frame"] = nodes;
  out["pass_of_frame"] = track.pass;
  out["lane_of_frame"] = track.lane;
  return out;
}

absl::StatusOr<json> RunNodes(client::TopomapClient& client,
                              const EvalConfig& config) {
  if (config.gcs_settings.empty()) {
    return absl::InvalidArgumentError("nodes: gcs_settings is empty");
  }
  auto scenario =
      MakeScenario(config, Scenario::Path::kLoop3, config.frames_per_loop,
                   config.loops, config.level);
  if (!scenario.ok()) return scenario.status();
  const int per_pass = config.frames_per_loop;
  json settings = json::array();
  for (const GcsSetting& g : config.gcs_settings) {
    SensorSetup setup;
    setup.gcs = g.gcs;
    const std::string map = NewMapId("nodes");
    auto runs = MapScenario(client, **scenario, map, setup);
    if (!runs.ok()) return runs.status();
    // What the server holds, not what was asked for: the options in force
    // and the camera map's own node count.
    auto desc = client.DescribeMap(map);
    // Whether the final map still covers the whole loop: a capped map can
    // keep correcting the vehicle against the cells of the last few frames
    // alone, having forgotten the rest. The first pass's views, localised
    // read-only against the map after the last pass, tell them apart.
    auto fixes = LocalizeFrames(client, **scenario, map, setup, 0, per_pass);
    (void)client.DeleteMap(map);
    if (!desc.ok()) return desc.status();
    if (!fixes.ok()) return fixes.status();
    int fixed = 0;
    double fix_error = 0;
    for (int k = 0; k < per_pass; ++k) {
      if (!(*fixes)[k]) continue;
      ++fixed;
      fix_error += Distance(*(*fixes)[k], (*scenario)->vehicles()[0].poses[k]);
    }
    const v1::SensorDescription* cam = nullptr;
    for (const auto& d : desc->sensors()) {
      if (d.spec().sensor_id() == "cam") cam = &d;
    }
    if (cam == nullptr) return absl::InternalError("nodes: no camera sensor");

    const VehicleRun& run = (*runs)[0];
    json r = AnalyseLoop(run, per_pass, config.loops, false);
    int64_t keypoints = 0;
    int most_nodes = 0;
    double latency_ms = 0;
    json per_frame = json::array();
    for (size_t i = 0; i < run.frames.size(); ++i) {
      const FrameRecord& f = run.frames[i];
      keypoints += f.keypoints;
      most_nodes = std::max(most_nodes, f.node_count);
      latency_ms += f.latency_ms;
      per_frame.push_back(f.node_count);
      const int pass = static_cast<int>(i) / per_pass;
      if ((static_cast<int>(i) + 1) % per_pass == 0 &&
          pass < static_cast<int>(r["passes"].size())) {
        json& p = r["passes"][pass];
        p["nodes"] = f.node_count;
        p["keypoints"] = keypoints;
        p["nodes_per_keypoint"] =
            keypoints > 0 ? double(f.node_count) / keypoints : 0.0;
      }
    }
    r["name"] = g.name;
    r["override"] = GcsJson(g.gcs);
    r["gcs"] = GcsJson(cam->spec().gcs());
    r["final_nodes"] = cam->nodes();
    r["most_nodes"] = most_nodes;  // the largest count after any frame
    r["keypoints"] = keypoints;
    r["nodes_per_keypoint"] =
        keypoints > 0 ? double(cam->nodes()) / keypoints : 0.0;
    r["pass1_localized_share"] = double(fixed) / per_pass;
    r["pass1_localization_error_m"] = fixed > 0 ? fix_error / fixed : 0.0;
    r["mean_latency_ms"] =
        run.frames.empty() ? 0.0 : latency_ms / run.frames.size();
    r["nodes_per_frame"] = per_frame;
    settings.push_back(r);
  }
  return json{{"experiment", "nodes"},
              {"level", config.level},
              {"frames_per_pass", per_pass},
              {"loops", config.loops},
              {"settings", settings}};
}

namespace {

// The centres as a prototype store, for the GCS's own batched search.
gcs::PrototypeStore StoreOf(const DescriptorMatrix& centres) {
  gcs::PrototypeStore store(static_cast<int>(centres.cols()));
  for (int i = 0; i < centres.rows(); ++i)
    store.Add(NodeId(i), centres.row(i).data());
  return store;
}

// Mean squared distance of each row of `data` to its nearest centre.
double QuantizationError(const DescriptorMatrix& data,
                         const DescriptorMatrix& centres) {
  double sum = 0;
  for (const gcs::BmuMatch& m :
       gcs::FindBestMatchesBatched(data, StoreOf(centres))) {
    sum += m.best_distance2;
  }
  return data.rows() > 0 ? sum / data.rows() : 0.0;
}

// Index of the nearest centre of every row.
std::vector<int> Assign(const DescriptorMatrix& data,
                        const DescriptorMatrix& centres) {
  std::vector<int> label(data.rows());
  for (const gcs::BmuMatch& m :
       gcs::FindBestMatchesBatched(data, StoreOf(centres))) {
    label[m.query] = static_cast<int>(m.best.value());
  }
  return label;
}

// Lloyd's algorithm with k-means++ seeding (Arthur and Vassilvitskii 2007),
// the baseline the GCS papers compare against.
DescriptorMatrix KMeans(const DescriptorMatrix& data, int k, int iterations) {
  std::mt19937 rng(7);
  const int n = static_cast<int>(data.rows());
  k = std::min(k, n);
  DescriptorMatrix centres(k, data.cols());
  centres.row(0) = data.row(std::uniform_int_distribution<int>(0, n - 1)(rng));
  Eigen::VectorXf best =
      (data.rowwise() - centres.row(0)).rowwise().squaredNorm();
  for (int c = 1; c < k; ++c) {
    std::discrete_distribution<int> pick(best.data(), best.data() + n);
    centres.row(c) = data.row(pick(rng));
    best = best.cwiseMin(
        (data.rowwise() - centres.row(c)).rowwise().squaredNorm());
  }
  for (int it = 0; it < iterations; ++it) {
    const std::vector<int> label = Assign(data, centres);
    DescriptorMatrix sum = DescriptorMatrix::Zero(k, data.cols());
    std::vector<int> count(k, 0);
    for (int i = 0; i < n; ++i) {
      sum.row(label[i]) += data.row(i);
      ++count[label[i]];
    }
    for (int c = 0; c < k; ++c) {
      if (count[c] > 0) centres.row(c) = sum.row(c) / count[c];
    }
  }
  return centres;
}

}  // namespace

absl::StatusOr<json> RunQuality(client::TopomapClient& client,
                                const EvalConfig& config) {
  // One stretch of the loop: k-means at the map's node count must stay
  // affordable (N x K x 128 per Lloyd iteration).
  auto scenario = MakeScenario(config, Scenario::Path::kLoop3,
                               config.quality_frames, 1, config.level);
  if (!scenario.ok()) return scenario.status();
  const std::string map = NewMapId("quality");
  auto runs = MapScenario(client, **scenario, map, SensorSetup());
  if (!runs.ok()) return runs.status();

  // The map exactly as the server holds it: a backup streamed over gRPC,
  // opened with the storage layer and replayed by the engine.
  const std::string path =
      absl::StrCat(config.backup_dir, "/topomap-eval-", map, ".db");
  std::filesystem::remove(path);
  if (auto b = client.DownloadBackup(map, path); !b.ok()) return b.status();
  (void)client.DeleteMap(map);
  storage::StoreOptions so;
  so.path = path;
  so.read_only = true;
  auto store = storage::SqliteStore::Open(so);
  if (!store.ok()) return store.status();
  engine::MapEngine engine(store->get());
  if (auto opened = engine.Open(); !opened.ok()) return opened.status();
  DescriptorMatrix prototypes;
  absl::Status read = engine.Read(MapId(map), [&](const engine::MapState& s) {
    const gcs::GrowingCellStructures& g = s.sensors()[0]->gcs;
    prototypes.resize(g.size(), 128);
    int row = 0;
    g.ForEachNode(
        [&](const gcs::Node& n) { prototypes.row(row++) = n.prototype; });
  });
  if (!read.ok()) return read;

  // The descriptors the server computed, recomputed by the same pipeline.
  const engine::SensorConfig camera =
      engine::SensorConfig::Camera(SensorId("cam"), (*scenario)->MainCamera());
  auto pipeline = engine::SensorPipeline::Create(camera, {}, 4096);
  if (!pipeline.ok()) return pipeline.status();
  std::vector<DescriptorMatrix> per_frame;
  int rows = 0;
  for (int i = 0; i < (*scenario)->vehicles()[0].frames(); ++i) {
    const SensorFrame f = (*scenario)->MainFrame(0, i);
    engine::SensorObservation obs;
    obs.sensor = SensorId("cam");
    obs.image = f.jpeg;
    obs.altitude_m = f.altimeter_m;
    auto p = (*pipeline)->Perceive(obs);
    if (!p.ok()) return p.status();
    per_frame.push_back(p->features.descriptors);
    rows += per_frame.back().rows();
  }
  DescriptorMatrix all(rows, 128);
  int at = 0;
  for (const DescriptorMatrix& d : per_frame) {
    all.middleRows(at, d.rows()) = d;
    at += d.rows();
  }
  const int k = static_cast<int>(prototypes.rows());
  const auto start = std::chrono::steady_clock::now();
  const DescriptorMatrix km = KMeans(all, k, config.kmeans_iterations);
  const double kmeans_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
          .count();
  const double qe_gcs = QuantizationError(all, prototypes);
  const double qe_kmeans = QuantizationError(all, km);
  std::filesystem::remove(path);
  return json{{"experiment", "quality"},
              {"frames", per_frame.size()},
              {"descriptors", rows},
              {"kmeans_iterations", config.kmeans_iterations},
              {"nodes", prototypes.rows()},
              {"gcs_mse", qe_gcs},
              {"kmeans_mse", qe_kmeans},
              {"ratio", qe_kmeans > 0 ? qe_gcs / qe_kmeans : 0.0},
              {"kmeans_seconds", kmeans_s}};
}

}  // namespace topomap::eval
