#include "eval/experiments.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <random>

#include "absl/strings/str_cat.h"
#include "core/engine/engine_types.h"
#include "core/engine/map_engine.h"
#include "core/engine/perception.h"
#include "core/gcs/bmu_search.h"
#include "core/gcs/prototype_store.h"
#include "eval/metrics.h"
#include "eval/scene/scenario.h"
#include "eval/service_runner.h"
#include "storage/sqlite_store.h"

namespace topomap::eval {
namespace {

using nlohmann::json;

// The first paper's Table I: frames at which the map was measured.
constexpr int kPaperFrames[] = {50, 120, 171, 342, 684, 1026};

absl::StatusOr<std::unique_ptr<Scenario>> MakeScenario(const EvalConfig& config,
                                                       Scenario::Path path,
                                                       int frames_per_loop,
                                                       int loops, int level,
                                                       int vehicles = 1) {
  Scenario::Options o;
  o.path = path;
  o.frames_per_loop = frames_per_loop;
  o.loops = loops;
  o.vehicles = vehicles;
  o.level = level;
  o.image_width = config.image_width;
  o.data_dir = config.data_dir;
  return Scenario::Create(o);
}

std::string NewMapId(const std::string& experiment) {
  static int counter = 0;
  return absl::StrCat("eval-", experiment, "-", ++counter);
}

json PoseXY(const Pose2d& p) { return json::array({p.x, p.y}); }

// The per-pass analysis of one vehicle's loop run (Table II).
json AnalyseLoop(const VehicleRun& run, int frames_per_loop, int loops,
                 bool series) {
  std::vector<Pose2d> truth, predicted, corrected;
  for (const FrameRecord& f : run.frames) {
    truth.push_back(f.truth);
    predicted.push_back(f.predicted);
    corrected.push_back(f.corrected);
  }
  const std::vector<Pose2d> odometry = ChainOdometry(predicted, corrected);
  json passes = json::array();
  double max_odometry = 0.0;
  for (int p = 0; p < loops; ++p) {
    const int begin = p * frames_per_loop, end = begin + frames_per_loop;
    int localized = 0;
    for (int i = begin; i < end; ++i) localized += run.frames[i].localized;
    const double eo = MeanPositionError(odometry, truth, begin, end);
    const double ec = MeanPositionError(corrected, truth, begin, end);
    max_odometry = std::max(max_odometry, eo);
    passes.push_back({{"pass", p + 1},
                      {"odometry_error_m", eo},
                      {"corrected_error_m", ec},
                      {"ratio", eo > 0 ? ec / eo : 0.0},
                      {"localized_share",
                       static_cast<double>(localized) / frames_per_loop}});
  }
  for (json& p : passes) {
    p["odometry_normalised"] =
        max_odometry > 0 ? p["odometry_error_m"].get<double>() / max_odometry
                         : 0;
    p["corrected_normalised"] =
        max_odometry > 0 ? p["corrected_error_m"].get<double>() / max_odometry
                         : 0;
  }
  const RelativePoseError rpe_o = RelativeError(odometry, truth, 10);
  const RelativePoseError rpe_c = RelativeError(corrected, truth, 10);
  json out = {
      {"frames", run.frames.size()},
      {"path_length_m",
       [&] {
         double d = 0;
         for (size_t i = 1; i < truth.size(); ++i)
           d += Distance(truth[i - 1], truth[i]);
         return d;
       }()},
      {"passes", passes},
      {"odometry_ate_rmse_m", AbsoluteTrajectoryRmse(odometry, truth)},
      {"corrected_ate_rmse_m", AbsoluteTrajectoryRmse(corrected, truth)},
      {"odometry_rpe10_m", rpe_o.translation_rmse_m},
      {"corrected_rpe10_m", rpe_c.translation_rmse_m},
      {"odometry_rpe10_rad", rpe_o.rotation_rmse_rad},
      {"corrected_rpe10_rad", rpe_c.rotation_rmse_rad},
  };
  if (series) {
    json t = json::array(), o = json::array(), c = json::array();
    for (size_t i = 0; i < truth.size(); ++i) {
      t.push_back(PoseXY(truth[i]));
      o.push_back(PoseXY(odometry[i]));
      c.push_back(PoseXY(corrected[i]));
    }
    out["truth_xy"] = t;
    out["odometry_xy"] = o;
    out["corrected_xy"] = c;
  }
  return out;
}

}  // namespace

EvalConfig EvalConfig::Full() { return EvalConfig(); }

EvalConfig EvalConfig::Small() {
  EvalConfig c;
  c.frames_per_loop = 60;
  c.robustness_levels = {0, 2, 4};
  c.robustness_frames_per_loop = 48;
  c.fusion_frames_per_loop = 48;
  c.vehicle_counts = {1, 2};
  c.cost_frames_per_loop = 30;
  c.quality_frames = 8;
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
