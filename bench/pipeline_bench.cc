// The whole per-frame pipeline on 320 x 240 frames against a 1k-node map,
// against SIFT extraction alone on the same frames (issue "Core I" target:
// the pipeline runs at >= 0.8x the rate of SIFT alone), and the engine's
// Ingest of an encoded JPEG frame end to end.
//
//   build/bench/pipeline_bench --benchmark_min_time=2
//
// Other jobs share the 2 cores: compare the two with repetitions in random
// order and read the medians of the CPU time:
//   --benchmark_filter='SiftOnly|FrontEnd' --benchmark_repetitions=9
//   --benchmark_enable_random_interleaving=true
// Measured so on the 2-core target (cpu medians): SIFT 19.5 - 19.6 ms,
// front end + GCS 22.2 - 23.1 ms, 0.85 - 0.87x; of the 3.4 ms of our own
// code, 1.1 ms is the BMU GEMM and 0.5 ms the matching GEMM. Before the
// GCS's vectorised tile scan, deferred refreshes and batched distances and
// the matcher's single pass: 24.0 - 26.2 vs 19.5 - 19.9 ms, 0.76 - 0.81x.
#include <benchmark/benchmark.h>

#include <algorithm>
#include <opencv2/core.hpp>
#include <optional>

#include "core/engine/map_engine.h"
#include "core/features/allocator_tuning.h"
#include "core/features/feature_matcher.h"
#include "core/features/homography_motion.h"
#include "core/features/preprocessor.h"
#include "core/features/sift_extractor.h"
#include "core/gcs/growing_cell_structures.h"
#include "core/testing/image_encoding.h"
#include "core/testing/synthetic_seabed.h"
#include "core/testing/trajectories.h"

namespace topomap {
namespace {

constexpr double kMpp = 0.005;

// The allocator settings topomapd runs with (server::TuneAllocator sets the
// same values at the start of its main): the product runs that way, so the
// benchmarks do too. Without them SIFT's pyramids and the MiB-sized GEMM
// tiles of matching and of the GCS search are sometimes fresh mmap'd pages,
// which makes SIFT's time depend on what ran between two calls.
const bool kAllocatorTuned = features::TuneAllocatorForFrames();

const testing::SyntheticSeabed& Seabed() {
  static const testing::SyntheticSeabed* seabed = [] {
    testing::SeabedOptions options;
    options.width_px = 2048;
    options.height_px = 2048;
    options.metres_per_pixel = kMpp;
    options.data_dir = TOPOMAP_OPENCV_DATA_DIR;
    return new testing::SyntheticSeabed(
        testing::SyntheticSeabed::Create(options).value());
  }();
  return *seabed;
}

std::vector<Eigen::Vector2d> ZeroPositions(int n) {
  return std::vector<Eigen::Vector2d>(n, Eigen::Vector2d::Zero());
}

CameraModel Camera() { return CameraModel::FromMetresPerPixel(320, 240, kMpp); }

// 64 consecutive frames of a loop, rendered once.
const std::vector<cv::Mat>& Frames() {
  static const std::vector<cv::Mat>* frames = [] {
    auto* out = new std::vector<cv::Mat>;
    for (const Pose2d& p : testing::LoopTrajectory({5, 5}, 1.5, 100, 1)) {
      if (out->size() == 64) break;
      out->push_back(Seabed().Render(p, Camera()));
    }
    return out;
  }();
  return *frames;
}

void BM_SiftOnly(benchmark::State& state) {
  cv::setNumThreads(1);
  auto sift = features::SiftExtractor::Create(
      engine::SensorConfig::Camera(SensorId("cam"), Camera()).sift);
  Frames();  // render them outside the timed loop if this runs first
  size_t i = 0;
  for (auto _ : state) {
    auto f = sift->Extract(Frames()[i++ % Frames().size()]);
    benchmark::DoNotOptimize(f);
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_SiftOnly)->Unit(benchmark::kMillisecond);

// A network of the engine's camera configuration holding about 1k cells,
// grown from the first frames; ResetIfLarge() puts it back there so that
// every frame starts against 1k - 1.1k cells while it explores (a frame of
// new ground adds 100 - 250 cells).
class OneThousandCellMap {
 public:
  explicit OneThousandCellMap(const std::vector<features::FrameFeatures>& fs) {
    const gcs::GcsOptions options =
        engine::SensorConfig::Camera(SensorId("cam"), Camera()).gcs;
    auto network = gcs::GrowingCellStructures::Create(options).value();
    for (size_t k = 0; network.size() < 1000 && k < fs.size(); ++k) {
      const auto& f = fs[k];
      auto s = network.Train(f.descriptors, ZeroPositions(f.size()), k);
      if (!s.ok()) std::abort();
    }
    start_ = network.ExportState();
    network_.emplace(std::move(network));
  }
  gcs::GrowingCellStructures& network() { return *network_; }
  void ResetIfLarge() {
    if (network_->size() < 1100) return;
    network_.emplace(
        gcs::GrowingCellStructures::FromState(network_->options(), start_)
            .value());
  }

 private:
  gcs::GcsState start_;
  std::optional<gcs::GrowingCellStructures> network_;
};

std::vector<features::FrameFeatures> AllFeatures() {
  auto sift = features::SiftExtractor::Create(
      engine::SensorConfig::Camera(SensorId("cam"), Camera()).sift);
  std::vector<features::FrameFeatures> out;
  for (const cv::Mat& f : Frames()) out.push_back(*sift->Extract(f));
  return out;
}

void BM_MatchConsecutive(benchmark::State& state) {
  const auto fs = AllFeatures();
  const engine::MapOptions options;
  size_t i = 1;
  for (auto _ : state) {
    auto m = features::MatchFeatures(fs[i % fs.size()].descriptors,
                                     fs[(i - 1) % fs.size()].descriptors,
                                     options.odometry.matcher);
    benchmark::DoNotOptimize(m);
    ++i;
  }
}
BENCHMARK(BM_MatchConsecutive)->Unit(benchmark::kMillisecond);

void BM_GcsStep1k(benchmark::State& state) {
  const auto fs = AllFeatures();
  OneThousandCellMap map(fs);
  size_t i = 0;
  for (auto _ : state) {
    state.PauseTiming();
    map.ResetIfLarge();
    state.ResumeTiming();
    const auto& f = fs[i++ % fs.size()];
    auto summary =
        map.network().Train(f.descriptors, ZeroPositions(f.size()), i);
    benchmark::DoNotOptimize(summary);
  }
  state.counters["nodes"] = map.network().size();
}
BENCHMARK(BM_GcsStep1k)->Unit(benchmark::kMillisecond);

// Pre-processing (the engine's camera configuration: no distortion, no
// CLAHE, so a shallow copy) + SIFT + matching with the previous frame +
// homography + one GCS training step against a ~1k-cell map: the front end
// and GCS of one frame, as SensorPipeline::Perceive and the map run them.
void BM_FrontEndPlusGcs(benchmark::State& state) {
  cv::setNumThreads(1);
  const auto fs = AllFeatures();
  OneThousandCellMap map(fs);
  const engine::SensorConfig config =
      engine::SensorConfig::Camera(SensorId("cam"), Camera());
  auto preprocessor =
      features::Preprocessor::Create(config.camera, config.preprocess);
  auto sift = features::SiftExtractor::Create(config.sift);
  const engine::MapOptions options;
  size_t i = 1;
  for (auto _ : state) {
    state.PauseTiming();
    map.ResetIfLarge();
    state.ResumeTiming();
    auto ready = preprocessor->Apply(Frames()[i % Frames().size()]);
    auto current = sift->Extract(*ready);
    const auto& previous = fs[(i - 1) % fs.size()];
    auto matches = features::MatchFeatures(
        current->descriptors, previous.descriptors, options.odometry.matcher);
    auto motion = features::EstimatePlanarMotion(
        previous.keypoints, current->keypoints, matches, Camera(),
        options.odometry.motion);
    benchmark::DoNotOptimize(motion);
    auto summary = map.network().Train(current->descriptors,
                                       ZeroPositions(current->size()), i);
    benchmark::DoNotOptimize(summary);
    ++i;
  }
  state.counters["nodes"] = map.network().size();
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_FrontEndPlusGcs)->Unit(benchmark::kMillisecond);

// A whole lap of 100 frames, encoded once: flown again and again, every lap
// after the first revisits the map and closes its loop.
const std::vector<std::vector<uint8_t>>& LapJpegs() {
  static const auto* jpegs = [] {
    auto* out = new std::vector<std::vector<uint8_t>>;
    for (const Pose2d& p : testing::LoopTrajectory({5, 5}, 1.5, 100, 1)) {
      out->push_back(testing::EncodeJpeg(Seabed().Render(p, Camera()), 90));
    }
    return out;
  }();
  return *jpegs;
}

// MapEngine::Ingest of JPEG frames of one vehicle flying laps: decode,
// SIFT, odometry, localisation, GCS, places, and with loop closure on
// (range(0) = 1, the default) the pose-graph optimisations, which solve on
// a thread of their own and are applied by a later Ingest. The map grows as
// it runs. Counters: optimisations run, the longest solve (ms; off the
// lock) and the places in the graph at the end.
void BM_EngineIngestJpeg(benchmark::State& state) {
  cv::setNumThreads(1);
  const std::vector<std::vector<uint8_t>>& jpegs = LapJpegs();
  engine::MapEngine engine;
  const MapId map("bench");
  engine::MapOptions options;
  options.loop_closure.enabled = state.range(0) != 0;
  (void)engine.CreateMap(map, options);
  (void)engine.AddSensor(
      map, engine::SensorConfig::Camera(SensorId("cam"), Camera()));
  int64_t seq = 0;
  double longest_solve = 0.0;
  int64_t optimizations = 0;
  for (auto _ : state) {
    engine::FrameInput frame;
    frame.map = map;
    frame.vehicle = VehicleId("auv");
    frame.sequence = seq;
    engine::SensorObservation obs;
    obs.sensor = SensorId("cam");
    obs.image = jpegs[seq % jpegs.size()];
    frame.observations.push_back(std::move(obs));
    auto r = engine.Ingest(frame);
    if (!r.ok()) state.SkipWithError(std::string(r.status().message()).c_str());
    if (r.ok() && r->map_optimized) {
      state.PauseTiming();
      const engine::LoopClosureStats lc = engine.Describe(map)->loop_closure;
      longest_solve = std::max(longest_solve, lc.solve_seconds);
      optimizations = lc.optimizations;
      state.ResumeTiming();
    }
    ++seq;
  }
  const auto info = engine.Describe(map);
  state.counters["nodes"] = info->nodes;
  state.counters["places"] = info->places;
  state.counters["optimizations"] = optimizations;
  state.counters["longest_solve_ms"] = 1e3 * longest_solve;
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_EngineIngestJpeg)
    ->ArgName("loop_closure")
    ->Arg(0)
    ->Arg(1)
    ->Iterations(300)
    ->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace topomap
