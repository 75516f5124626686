// long_survey_bench: a long survey through the real topomapd (issue 16,
// item 5). A lawnmower over a large generated seabed (eval/scene, level 1
// water, 320 x 240 camera at 1 cm per pixel, a frame every 0.3 m, 32 lanes
// of 94 m 1.6 m apart, flown twice: about 20,700 frames, the second flight
// a re-survey of the first), sent frame by frame with IngestFrame to a
// topomapd of its own on loopback with a SQLite file, as a vehicle would.
// CreateMap sets the camera model only, so every option is the server's
// default. Frames are rendered by a thread ahead of the sender, so the
// sender waits only for the server.
//
// Every --every frames it prints one row: the block's frames per second as
// the client saw them, the IngestFrame latency (median, 99th percentile,
// largest), the server's CPU per frame and resident memory (from its
// /proc/PID entries), the cells and places of the map at the block's end,
// the share of the block's frames that were localised, and the mean
// position error of the corrected pose against the truth. --csv writes the
// same rows; bench/plot_long_survey.py draws them (docs/EVALUATION.md,
// "A long survey"). The server runs with --metrics-listen, and each row also
// says where the server's time went, from its histograms: milliseconds per
// frame of perception, apply (under the map's write lock) and store (the
// frame's commit), and the checkpoints written in the block with their
// total seconds. --frames-csv writes one row per frame: the truth, the
// corrected and odometry poses, and what IngestResult said of the frame
// (odometry, localisation, tracking state), for finding where a run lost
// track.
//
//   build/bench/long_survey_bench --csv long_survey.csv
//   build/bench/long_survey_bench --frames 2000 --every 250   # a short run
#include <sys/types.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdio>
#include <deque>
#include <fstream>
#include <map>
#include <mutex>
#include <optional>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "client/topomap_client.h"
#include "eval/scene/scenario.h"
#include "eval/service_runner.h"
#include "tests/server_process.h"

// Last: cpp-httplib includes <resolv.h>, whose `_res` macro breaks Eigen's
// headers (a parameter of that name) when they come after it.
#include <httplib.h>

namespace topomap {
namespace {

using Clock = std::chrono::steady_clock;

// The server's CPU time so far (user + system), seconds, from
// /proc/PID/stat; -1 when it cannot be read.
double ProcessCpuSeconds(pid_t pid) {
  std::ifstream in(absl::StrCat("/proc/", pid, "/stat"));
  std::string line;
  if (!std::getline(in, line)) return -1.0;
  // Fields after the command name (which is in parentheses and may hold
  // spaces): state is field 3, utime 14, stime 15.
  const size_t close = line.rfind(')');
  if (close == std::string::npos) return -1.0;
  std::istringstream rest(line.substr(close + 2));
  std::string field;
  double utime = 0, stime = 0;
  for (int k = 3; k <= 15 && rest >> field; ++k) {
    if (k == 14) utime = std::stod(field);
    if (k == 15) stime = std::stod(field);
  }
  return (utime + stime) / static_cast<double>(sysconf(_SC_CLK_TCK));
}

// The server's resident memory, MiB, from /proc/PID/status; -1 when it
// cannot be read.
double ProcessRssMiB(pid_t pid) {
  std::ifstream in(absl::StrCat("/proc/", pid, "/status"));
  std::string key;
  while (in >> key) {
    if (key == "VmRSS:") {
      double kib = 0;
      in >> kib;
      return kib / 1024.0;
    }
    in.ignore(1 << 12, '\n');
  }
  return -1.0;
}

// The sums of the server's histograms that say where a frame's time went
// (its --metrics-listen endpoint, docs/SERVER.md "Metrics"): per stage of
// the map's frames (perception, apply, store) and per checkpoint write.
struct ServerTimes {
  std::map<std::string, double> stage_s;  // by stage
  double checkpoint_s = 0;
  double checkpoints = 0;
};

ServerTimes ScrapeTimes(httplib::Client& http) {
  ServerTimes t;
  auto res = http.Get("/metrics");
  if (!res || res->status != 200) return t;
  std::istringstream in(res->body);
  std::string line;
  const std::string stage_key = "topomap_frame_stage_seconds_sum{";
  while (std::getline(in, line)) {
    const size_t space = line.rfind(' ');
    if (line.empty() || line[0] == '#' || space == std::string::npos) continue;
    const double value = std::stod(line.substr(space + 1));
    if (line.rfind(stage_key, 0) == 0) {
      const size_t at = line.find("stage=\"");
      if (at == std::string::npos) continue;
      const size_t end = line.find('"', at + 7);
      t.stage_s[line.substr(at + 7, end - at - 7)] += value;
    } else if (line.rfind("topomap_checkpoint_seconds_sum", 0) == 0) {
      t.checkpoint_s = value;
    } else if (line.rfind("topomap_checkpoint_seconds_count", 0) == 0) {
      t.checkpoints = value;
    }
  }
  return t;
}

// A bounded queue of rendered frames between the renderer and the sender.
class FrameQueue {
 public:
  explicit FrameQueue(size_t capacity) : capacity_(capacity) {}
  void Push(v1::Frame frame) {
    std::unique_lock lock(mu_);
    room_.wait(lock, [&] { return frames_.size() < capacity_; });
    frames_.push_back(std::move(frame));
    ready_.notify_one();
  }
  v1::Frame Pop() {
    std::unique_lock lock(mu_);
    ready_.wait(lock, [&] { return !frames_.empty(); });
    v1::Frame f = std::move(frames_.front());
    frames_.pop_front();
    room_.notify_one();
    return f;
  }

 private:
  const size_t capacity_;
  std::mutex mu_;
  std::condition_variable ready_, room_;
  std::deque<v1::Frame> frames_;
};

double Percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const size_t k = std::min(
      v.size() - 1, static_cast<size_t>(std::floor(q * (v.size() - 1) + 0.5)));
  return v[k];
}

struct Block {
  int end_frame = 0;
  double seconds = 0, cpu_s = 0, rss_mib = 0;
  std::vector<double> latency_ms;
  int localized = 0, frames = 0;
  double error_sum_m = 0;
  int64_t cells = 0, places = 0, loops = 0;
};

int Run(int argc, char** argv) {
  CLI::App app{"A long lawnmower survey through a real topomapd"};
  int frames = 0;
  int every = 1000;
  int level = 1;
  int seed = 1;
  std::string csv;
  std::string data_dir = TOPOMAP_OPENCV_DATA_DIR;
  app.add_option("--frames", frames, "Frames to send; 0 = the whole survey")
      ->check(CLI::NonNegativeNumber);
  app.add_option("--every", every, "Frames per printed row")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  app.add_option("--level", level, "Water level 0-4")
      ->check(CLI::Range(0, 4))
      ->capture_default_str();
  app.add_option("--seed", seed, "Scene seed")->capture_default_str();
  app.add_option("--csv", csv, "Also write the rows to this CSV file");
  std::string frames_csv;
  app.add_option(
      "--frames-csv", frames_csv,
      "Write one row per frame (truth, poses, what the server said)");
  app.add_option("--data-dir", data_dir, "opencv-doc photographs");
  CLI11_PARSE(app, argc, argv);

  eval::Scenario::Options o;
  o.path = eval::Scenario::Path::kLawnmower;
  o.data_dir = data_dir;
  o.seed = static_cast<uint32_t>(seed);
  o.level = level;
  o.metres_per_pixel = 0.01;  // a 3.2 x 2.4 m footprint
  o.seabed_side_m = 100.0;
  o.lane_length_m = 94.0;
  o.lanes = 32;  // 1.6 m apart: a third of the 2.4 m footprint overlaps
  o.step_m = 0.3;
  o.loops = 2;  // the survey and a re-survey
  o.send_altimeter = false;
  const Clock::time_point made = Clock::now();
  auto scenario = eval::Scenario::Create(o);
  if (!scenario.ok()) {
    std::fprintf(stderr, "scene: %s\n", scenario.status().ToString().c_str());
    return 1;
  }
  const eval::VehicleTrack& track = (*scenario)->vehicles()[0];
  const int total =
      frames > 0 ? std::min(frames, track.frames()) : track.frames();
  std::printf("scene: %d of %d frames, 100 m seabed made in %.1f s; %u cores\n",
              total, track.frames(),
              std::chrono::duration<double>(Clock::now() - made).count(),
              std::thread::hardware_concurrency());

  const int metrics_port = tests::FreePort();
  tests::ServerProcess::Options server_options;
  server_options.args = {"--metrics-listen",
                         absl::StrCat("127.0.0.1:", metrics_port)};
  auto server = tests::ServerProcess::Start(server_options);
  if (!server.ok()) {
    std::fprintf(stderr, "topomapd: %s\n", server.status().ToString().c_str());
    return 1;
  }
  client::ClientOptions options;
  options.server = (*server)->address();
  options.deadline = std::chrono::minutes(5);
  auto made_client = client::TopomapClient::Create(options);
  if (!made_client.ok()) {
    std::fprintf(stderr, "%s\n", made_client.status().ToString().c_str());
    return 1;
  }
  client::TopomapClient& client = **made_client;
  const std::string map_id = "survey";
  v1::CreateMapRequest create;
  create.set_map_id(map_id);
  v1::SensorSpec* cam = create.add_sensors();
  cam->set_sensor_id("cam");
  cam->set_kind(v1::SENSOR_KIND_CAMERA);
  const CameraModel c = (*scenario)->MainCamera();
  cam->mutable_camera()->set_width(c.width);
  cam->mutable_camera()->set_height(c.height);
  cam->mutable_camera()->set_fx(c.fx);
  cam->mutable_camera()->set_fy(c.fy);
  cam->mutable_camera()->set_cx(c.cx);
  cam->mutable_camera()->set_cy(c.cy);
  cam->mutable_camera()->set_altitude_m(c.altitude_m);
  if (auto made_map = client.CreateMap(create); !made_map.ok()) {
    std::fprintf(stderr, "CreateMap: %s\n",
                 made_map.status().ToString().c_str());
    return 1;
  }

  FrameQueue queue(64);
  std::thread renderer([&] {
    eval::SensorSetup setup;
    for (int i = 0; i < total; ++i) {
      v1::Frame f = eval::MakeFrame(**scenario, setup, 0, i);
      if (i == 0) {  // a surface fix at launch: the map's frame is the world's
        f.mutable_pose_prior()->set_x(track.poses[0].x);
        f.mutable_pose_prior()->set_y(track.poses[0].y);
        f.mutable_pose_prior()->set_heading(track.poses[0].heading);
      }
      queue.Push(std::move(f));
    }
  });

  std::FILE* out = csv.empty() ? nullptr : std::fopen(csv.c_str(), "w");
  if (out != nullptr) {
    std::fprintf(out,
                 "frames,frames_per_s,latency_p50_ms,latency_p99_ms,latency_"
                 "max_ms,server_cpu_ms_per_frame,perception_ms,apply_ms,store_"
                 "ms,checkpoints,checkpoint_s,server_rss_mib,cells,places,"
                 "localized_share,mean_error_m,loops_accepted\n");
  }
  std::FILE* per_frame =
      frames_csv.empty() ? nullptr : std::fopen(frames_csv.c_str(), "w");
  if (per_frame != nullptr) {
    std::fprintf(per_frame,
                 "frame,true_x,true_y,true_heading,true_altitude_m,x,y,heading,"
                 "odo_x,odo_y,"
                 "odometry_ok,keypoints,odometry_inliers,localized,"
                 "localization_support,localization_confidence,tracking_"
                 "state,revisit,map_optimized,latency_ms\n");
  }
  std::printf(
      "%7s %8s %8s %8s %8s %9s %7s %7s %7s %4s %7s %8s %9s %7s %6s %7s %6s\n",
      "frames", "frames/s", "p50 ms", "p99 ms", "max ms", "cpu ms/f", "perc",
      "apply", "store", "ckpt", "ckpt s", "rss MiB", "cells", "places", "loc %",
      "err m", "loops");
  const pid_t pid = (*server)->pid();
  httplib::Client http("127.0.0.1", metrics_port);
  ServerTimes times_before = ScrapeTimes(http);
  Block block;
  Clock::time_point started = Clock::now();
  double cpu_before = ProcessCpuSeconds(pid);
  int status = 0;
  for (int i = 0; i < total; ++i) {
    v1::Frame f = queue.Pop();
    const Clock::time_point sent = Clock::now();
    auto r = client.IngestFrame(map_id, f);
    const Clock::time_point answered = Clock::now();
    if (!r.ok()) {
      std::fprintf(stderr, "frame %d: %s\n", i, r.status().ToString().c_str());
      status = 1;
      break;
    }
    const double latency_ms =
        std::chrono::duration<double, std::milli>(answered - sent).count();
    block.latency_ms.push_back(latency_ms);
    if (per_frame != nullptr) {
      const Pose2d& t = track.poses[i];
      std::fprintf(
          per_frame,
          "%d,%.4f,%.4f,%.5f,%.4f,%.4f,%.4f,%.5f,%.4f,%.4f,%d,%d,%d,%d,%d,"
          "%.4f,%d,%d,%d,%.1f\n",
          i, t.x, t.y, t.heading, track.altitudes_m[i], r->corrected_pose().x(),
          r->corrected_pose().y(), r->corrected_pose().heading(),
          r->odometry_pose().x(), r->odometry_pose().y(), r->odometry_ok(),
          r->keypoints(), r->odometry_inliers(), r->localized(),
          r->localization_support(), r->localization_confidence(),
          static_cast<int>(r->tracking_state()), r->revisit(),
          r->map_optimized(), latency_ms);
    }
    ++block.frames;
    if (r->localized()) ++block.localized;
    block.error_sum_m += std::hypot(r->corrected_pose().x() - track.poses[i].x,
                                    r->corrected_pose().y() - track.poses[i].y);
    if (block.frames == every || i + 1 == total) {
      const double cpu_now = ProcessCpuSeconds(pid);
      const ServerTimes times = ScrapeTimes(http);
      // Milliseconds the block's frames spent in `stage`, summed.
      auto stage_ms = [&](const std::string& stage) {
        auto sum = [&](const ServerTimes& t) {
          auto it = t.stage_s.find(stage);
          return it == t.stage_s.end() ? 0.0 : it->second;
        };
        return 1000.0 * (sum(times) - sum(times_before));
      };
      if (auto d = client.DescribeMap(map_id); d.ok()) {
        block.cells = d->nodes();
        block.places = d->places();
        block.loops = d->loop_closure().loops_accepted();
      }
      block.end_frame = i + 1;
      block.seconds =
          std::chrono::duration<double>(Clock::now() - started).count();
      block.cpu_s = cpu_now - cpu_before;
      block.rss_mib = ProcessRssMiB(pid);
      const double fps = block.frames / block.seconds;
      const double cpu_ms = 1000.0 * block.cpu_s / block.frames;
      const double loc = 100.0 * block.localized / block.frames;
      const double err = block.error_sum_m / block.frames;
      const double p50 = Percentile(block.latency_ms, 0.5);
      const double p99 = Percentile(block.latency_ms, 0.99);
      const double max = Percentile(block.latency_ms, 1.0);
      const double perception = stage_ms("perception") / block.frames;
      const double apply = stage_ms("apply") / block.frames;
      const double store = stage_ms("store") / block.frames;
      const double checkpoints = times.checkpoints - times_before.checkpoints;
      const double checkpoint_s =
          times.checkpoint_s - times_before.checkpoint_s;
      times_before = times;
      std::printf(
          "%7d %8.1f %8.1f %8.1f %8.1f %9.1f %7.1f %7.1f %7.1f %4.0f %7.1f "
          "%8.0f %9lld %7lld %6.1f %7.3f %6lld\n",
          block.end_frame, fps, p50, p99, max, cpu_ms, perception, apply, store,
          checkpoints, checkpoint_s, block.rss_mib,
          static_cast<long long>(block.cells),
          static_cast<long long>(block.places), loc, err,
          static_cast<long long>(block.loops));
      std::fflush(stdout);
      if (out != nullptr) {
        std::fprintf(
            out,
            "%d,%.3f,%.2f,%.2f,%.2f,%.2f,%.2f,%.2f,%.2f,%.0f,%.2f,%.1f,%lld,"
            "%lld,%.4f,%.4f,%lld\n",
            block.end_frame, fps, p50, p99, max, cpu_ms, perception, apply,
            store, checkpoints, checkpoint_s, block.rss_mib,
            static_cast<long long>(block.cells),
            static_cast<long long>(block.places), loc / 100.0, err,
            static_cast<long long>(block.loops));
        std::fflush(out);
      }
      block = Block();
      started = Clock::now();
      cpu_before = cpu_now;
    }
  }
  if (status != 0) {
    // The renderer may be waiting for room in the queue: do not join it.
    std::fprintf(stderr, "%s\n", (*server)->Log().c_str());
    std::_Exit(status);
  }
  renderer.join();
  if (out != nullptr) std::fclose(out);
  if (per_frame != nullptr) std::fclose(per_frame);
  const int code = (*server)->Stop();
  std::printf("topomapd stopped with code %d\n", code);
  return code == 0 ? 0 : 1;
}

}  // namespace
}  // namespace topomap

int main(int argc, char** argv) { return topomap::Run(argc, argv); }
