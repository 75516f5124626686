#include "eval/service_runner.h"

#include <atomic>
#include <chrono>
#include <thread>

#include "absl/strings/str_cat.h"

namespace topomap::eval {
namespace {

constexpr int64_t kFramePeriodUs = 33'367;  // 29.97 frames per second

void SetCamera(const CameraModel& c, v1::CameraModel* m) {
  m->set_width(c.width);
  m->set_height(c.height);
  m->set_fx(c.fx);
  m->set_fy(c.fy);
  m->set_cx(c.cx);
  m->set_cy(c.cy);
  m->set_altitude_m(c.altitude_m);
}

Pose2d FromProto(const v1::Pose2d& p) { return {p.x(), p.y(), p.heading()}; }

void AddObservation(const std::string& sensor, const SensorFrame& f,
                    bool altimeter, v1::Frame* frame) {
  v1::Observation* o = frame->add_observations();
  o->set_sensor_id(sensor);
  o->set_image(std::string(f.jpeg.begin(), f.jpeg.end()));
  if (altimeter) o->set_altitude_m(f.altimeter_m);
}

// One camera's SensorSpec, as `setup` asks for it.
void AddCamera(const std::string& id, const CameraModel& camera, double trust,
               const SensorSetup& setup, v1::CreateMapRequest* create) {
  v1::SensorSpec* s = create->add_sensors();
  s->set_sensor_id(id);
  s->set_kind(v1::SENSOR_KIND_CAMERA);
  SetCamera(camera, s->mutable_camera());
  if (setup.server_defaults) return;
  s->set_trust(trust);
  s->set_equalize_contrast(setup.equalize_contrast);
  if (setup.gcs) *s->mutable_gcs() = *setup.gcs;
}

// Runs fn(i) for i in [0, n) on both cores.
template <typename Fn>
void ParallelFor(int n, Fn fn) {
  std::atomic<int> next{0};
  auto worker = [&] {
    for (int i = next++; i < n; i = next++) fn(i);
  };
  std::thread other(worker);
  worker();
  other.join();
}

}  // namespace

v1::Frame MakeFrame(const Scenario& scenario, const SensorSetup& setup,
                    int vehicle, int index) {
  v1::Frame f;
  f.set_vehicle_id(scenario.vehicles()[vehicle].id);
  f.set_sequence(index);
  f.set_timestamp_us(index * kFramePeriodUs);
  // The main camera first: the first camera drives the visual odometry.
  const bool altimeter = scenario.options().send_altimeter;
  if (setup.main) {
    AddObservation("cam", scenario.MainFrame(vehicle, index), altimeter, &f);
  }
  if (setup.second) {
    AddObservation("cam2", scenario.SecondFrame(vehicle, index), altimeter, &f);
  }
  return f;
}

absl::StatusOr<std::vector<VehicleRun>> MapScenario(
    client::TopomapClient& client, const Scenario& scenario,
    const std::string& map_id, const SensorSetup& setup,
    const RunOptions& run) {
  v1::CreateMapRequest create;
  create.set_map_id(map_id);
  *create.mutable_options() = run.map_options;
  if (setup.main) {
    AddCamera("cam", scenario.MainCamera(), setup.main_trust, setup, &create);
  }
  if (setup.second) {
    AddCamera("cam2", scenario.SecondCamera(), setup.second_trust, setup,
              &create);
  }
  if (auto created = client.CreateMap(create); !created.ok()) {
    return created.status();
  }

  const auto& tracks = scenario.vehicles();
  std::vector<std::vector<v1::Frame>> frames(tracks.size());
  std::vector<std::pair<int, int>> jobs;
  for (size_t v = 0; v < tracks.size(); ++v) {
    frames[v].resize(tracks[v].frames());
    for (int i = 0; i < tracks[v].frames(); ++i) jobs.emplace_back(v, i);
  }
  ParallelFor(static_cast<int>(jobs.size()), [&](int j) {
    const auto [v, i] = jobs[j];
    frames[v][i] = MakeFrame(scenario, setup, v, i);
    if (i == 0) {
      v1::Pose2d* prior = frames[v][i].mutable_pose_prior();
      prior->set_x(tracks[v].poses[0].x);
      prior->set_y(tracks[v].poses[0].y);
      prior->set_heading(tracks[v].poses[0].heading);
    }
    if (run.edit) run.edit(v, i, &frames[v][i]);
  });

  std::vector<VehicleRun> runs(tracks.size());
  std::vector<absl::Status> errors(tracks.size());
  std::vector<std::thread> threads;
  for (size_t v = 0; v < tracks.size(); ++v) {
    threads.emplace_back([&, v] {
      runs[v].vehicle = tracks[v].id;
      for (int i = 0; i < tracks[v].frames(); ++i) {
        const auto start = std::chrono::steady_clock::now();
        auto r = client.IngestFrame(map_id, frames[v][i]);
        const auto end = std::chrono::steady_clock::now();
        if (!r.ok()) {
          errors[v] = absl::Status(
              r.status().code(), absl::StrCat(tracks[v].id, " frame ", i, ": ",
                                              r.status().message()));
          return;
        }
        FrameRecord rec;
        rec.index = i;
        rec.truth = tracks[v].poses[i];
        rec.predicted = FromProto(r->odometry_pose());
        rec.corrected = FromProto(r->corrected_pose());
        rec.localized = r->localized();
        rec.odometry_ok = r->odometry_ok();
        rec.tracking = r->tracking_state();
        rec.keypoints = r->keypoints();
        rec.node_count = r->node_count();
        rec.confidence = r->localization_confidence();
        rec.odometry_inliers = r->odometry_inliers();
        rec.localization_matches = r->localization_matches();
        rec.localization_support = r->localization_support();
        rec.place_id = r->place_id();
        rec.map_optimized = r->map_optimized();
        rec.latency_ms =
            std::chrono::duration<double, std::milli>(end - start).count();
        runs[v].frames.push_back(rec);
        frames[v][i].Clear();  // the bytes are no longer needed
      }
    });
  }
  for (std::thread& t : threads) t.join();
  for (const absl::Status& s : errors) {
    if (!s.ok()) return s;
  }
  return runs;
}

absl::StatusOr<std::vector<std::optional<Pose2d>>> LocalizeFrames(
    client::TopomapClient& client, const Scenario& scenario,
    const std::string& map_id, const SensorSetup& which, int begin, int end) {
  std::vector<std::optional<Pose2d>> fixes(end - begin);
  std::vector<absl::Status> errors(end - begin);
  ParallelFor(end - begin, [&](int k) {
    const v1::Frame f = MakeFrame(scenario, which, 0, begin + k);
    v1::LocalizeRequest req;
    req.set_map_id(map_id);
    *req.mutable_observations() = f.observations();
    auto r = client.Localize(req);
    if (r.ok()) {
      fixes[k] = FromProto(r->pose());
    } else if (r.status().code() != absl::StatusCode::kNotFound) {
      errors[k] = r.status();
    }
  });
  for (const absl::Status& s : errors) {
    if (!s.ok()) return s;
  }
  return fixes;
}

}  // namespace topomap::eval
