// Cost per frame against the size of the map (issue 16): a tracked
// vehicle's frames applied to maps of 1k .. 1M cells, the same frames for
// every size.
//
//   build/bench/scale_bench --benchmark_filter='TrackingIngest/(1000|10000)$'
//
// The map: a surveyor vehicle flies the first kSurveyFrames frames of a
// loop over the synthetic seabed (a real map of about 1k cells laid by the
// engine), then the map is exported, filled up to N cells with synthetic
// cells elsewhere in the world (outside the seabed's 10 m tile, at
// kFillerDensity cells per m^2, prototypes that are SIFT descriptors of
// the real cells with their entries shuffled, in strips of triangles) and
// restored with MapState::FromSnapshot: the engine's own checkpoint path,
// no SQL. A second vehicle, placed by a pose prior on its first frame,
// then flies the same stretch back and forth: each timed iteration is one
// MapState::Apply of a pre-perceived frame (odometry, localisation, fusion,
// training, places), so SIFT, which costs the same at every map size, is
// left out, and the map's own cost shows.
//
// BM_TrackingIngest/N: items_per_second = frames/s. BM_LongestLockHold/N:
// max_ms, the longest Apply (MapEngine holds the map's writer lock for the
// Apply of a frame), wall clock; max_cpu_ms, the longest in the thread's
// CPU time (what the Apply itself cost, without the time the machine gave
// to others); max_frame, which timed frame took max_ms. Counters: cells (at
// the start), localized (share of timed frames that localised), fixture_s
// (building the map).
// BM_CheckpointExport/N: MapState::Export, which MapEngine::CheckpointLocked
// runs under the writer lock (then writes the whole snapshot, still under
// it) every EngineOptions::checkpoint_every_frames frames: the map's longest
// lock hold by far at 1M cells, and O(cells) (docs/EVALUATION.md).
// BM_TrainWithFold/N/1: GrowingCellStructures::Train of one perceived frame
// on the sensor map alone (the real cells' region), with beta = 0.5 so that
// the lazy decay's scale underflows and is folded into every cell once per
// frame (with the default beta once per ~460k signals): the difference
// between N = 1M and 1k is the fold's cost at 1M, an O(cells) step that
// still runs under the writer lock, rarely. BM_TrainWithFold/N/0 is the
// same with the default beta (no fold), the control.
#include <benchmark/benchmark.h>
#include <time.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <map>
#include <memory>
#include <numeric>
#include <random>

#include "core/engine/map_state.h"
#include "core/features/allocator_tuning.h"
#include "core/testing/image_encoding.h"
#include "core/testing/synthetic_seabed.h"
#include "core/testing/trajectories.h"

namespace topomap {
namespace {

constexpr double kMpp = 0.005;
constexpr int kSurveyFrames = 3;
constexpr int kTimedFrames = 40;
constexpr double kFillerDensity = 300.0;  // cells per m^2
constexpr double kTile = 2048 * kMpp;     // the seabed's side, metres

const bool kAllocatorTuned = features::TuneAllocatorForFrames();

CameraModel Camera() { return CameraModel::FromMetresPerPixel(320, 240, kMpp); }

const SensorId& Cam() {
  static const SensorId* id = new SensorId("cam");
  return *id;
}

// The stretch both vehicles fly: the first poses of a 100-frame loop.
std::vector<Pose2d> Stretch() {
  std::vector<Pose2d> poses = testing::LoopTrajectory({5, 5}, 1.5, 100, 1);
  poses.resize(kSurveyFrames + 1);
  return poses;
}

struct Fixture {
  engine::MapSnapshot snapshot;
  std::vector<engine::Perception> perceptions;  // one per pose of Stretch()
  int cells = 0;
  int real_cells = 0;  // laid by the surveyor
  double seconds = 0.0;
};

std::vector<engine::Perception> PerceiveStretch(const engine::MapState& state) {
  testing::SeabedOptions options;
  options.width_px = 2048;
  options.height_px = 2048;
  options.metres_per_pixel = kMpp;
  options.data_dir = TOPOMAP_OPENCV_DATA_DIR;
  const auto seabed = testing::SyntheticSeabed::Create(options).value();
  std::vector<engine::Perception> out;
  for (const Pose2d& p : Stretch()) {
    engine::SensorObservation obs;
    obs.sensor = Cam();
    obs.image = testing::EncodePng(seabed.Render(p, Camera()));
    out.push_back(state.sensor(Cam())->pipeline->Perceive(obs).value());
  }
  return out;
}

engine::FrameInput Frame(const char* vehicle, int64_t sequence) {
  engine::FrameInput f;
  f.map = MapId("scale");
  f.vehicle = VehicleId(vehicle);
  f.sequence = sequence;
  f.timestamp_us = 100000 * (sequence + 1);
  return f;
}

// `count` cells with ids from `first`, outside the seabed's tile, in a
// strip of triangles (i joined to i +- 1, i +- 2).
void AddFiller(gcs::GcsState& state, int count) {
  if (count < 3) return;
  const std::vector<gcs::Node> real = state.nodes;
  const int64_t first = state.next_id;
  // The square around the tile that holds `count` cells at the density.
  const double side = std::sqrt(count / kFillerDensity + kTile * kTile) + 1e-3;
  const Eigen::Vector2d centre(kTile / 2, kTile / 2);
  std::mt19937 rng(16);
  std::uniform_real_distribution<double> where(-side / 2, side / 2);
  std::uniform_int_distribution<size_t> pick(0, real.size() - 1);
  std::vector<int> order(128);
  state.nodes.reserve(real.size() + count);
  for (int i = 0; i < count; ++i) {
    gcs::Node n;
    n.id = NodeId(first + i);
    Eigen::Vector2d p;
    do {
      p = centre + Eigen::Vector2d(where(rng), where(rng));
    } while (p.x() >= 0 && p.x() <= kTile && p.y() >= 0 && p.y() <= kTile);
    n.position = p;
    const Eigen::VectorXf& from = real[pick(rng)].prototype;
    std::iota(order.begin(), order.end(), 0);
    std::shuffle(order.begin(), order.end(), rng);
    n.prototype.resize(from.size());
    for (int j = 0; j < from.size(); ++j) n.prototype[j] = from[order[j]];
    n.win_count = 1;
    n.signal_counter = 1.0;
    for (int j : {i - 2, i - 1, i + 1, i + 2}) {
      if (j >= 0 && j < count) n.neighbours.push_back(NodeId(first + j));
    }
    state.nodes.push_back(std::move(n));
  }
  state.next_id = first + count;
}

const Fixture& MakeFixture(int cells) {
  static std::map<int, std::unique_ptr<Fixture>> cache;
  auto& slot = cache[cells];
  if (slot) return *slot;
  const auto start = std::chrono::steady_clock::now();
  auto f = std::make_unique<Fixture>();
  auto state =
      engine::MapState::Create(MapId("scale"), engine::MapOptions()).value();
  if (!state->AddSensor(engine::SensorConfig::Camera(Cam(), Camera())).ok()) {
    std::abort();
  }
  f->perceptions = PerceiveStretch(*state);
  for (int k = 0; k < kSurveyFrames; ++k) {
    engine::FrameInput frame = Frame("surveyor", k);
    if (k == 0) frame.pose_prior = Stretch()[0];  // the map's frame
    auto r = state->Apply(frame, {f->perceptions[k]}, nullptr);
    if (!r.ok()) std::abort();
  }
  f->snapshot = state->Export();
  gcs::GcsState& network = f->snapshot.sensors[0].gcs;
  f->real_cells = static_cast<int>(network.nodes.size());
  AddFiller(network, cells - static_cast<int>(network.nodes.size()));
  f->cells = static_cast<int>(network.nodes.size());
  f->seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
          .count();
  slot = std::move(f);
  return *slot;
}

double ThreadCpuSeconds() {
  timespec t;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return static_cast<double>(t.tv_sec) + 1e-9 * static_cast<double>(t.tv_nsec);
}

// The tracker's frames: pose 0 (with a prior), then back and forth along
// the stretch, kTimedFrames of them.
int PoseOf(int timed) {
  const int period = 2 * kSurveyFrames;
  const int k = (timed + 1) % period;
  return k <= kSurveyFrames ? k : period - k;
}

void Run(benchmark::State& bench, bool report_items) {
  const Fixture& f = MakeFixture(static_cast<int>(bench.range(0)));
  const auto restore_start = std::chrono::steady_clock::now();
  auto state = engine::MapState::FromSnapshot(f.snapshot).value();
  const double restore_s = std::chrono::duration<double>(
                               std::chrono::steady_clock::now() - restore_start)
                               .count();
  engine::FrameInput first = Frame("tracker", 0);
  first.pose_prior = Stretch()[0];
  if (!state->Apply(first, {f.perceptions[0]}, nullptr).ok()) std::abort();
  int timed = 0, localized = 0;
  int64_t matches = 0;
  double max_s = 0.0, max_cpu_s = 0.0;
  int max_frame = -1;
  for (auto _ : bench) {
    const auto t0 = std::chrono::steady_clock::now();
    const double c0 = ThreadCpuSeconds();
    auto r = state->Apply(Frame("tracker", timed + 1),
                          {f.perceptions[PoseOf(timed)]}, nullptr);
    max_cpu_s = std::max(max_cpu_s, ThreadCpuSeconds() - c0);
    const double s =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0)
            .count();
    if (s > max_s) max_s = s, max_frame = timed;
    if (!r.ok()) {
      bench.SkipWithError(std::string(r.status().message()).c_str());
      break;
    }
    localized += r->localized ? 1 : 0;
    matches += r->localization_matches;
    ++timed;
  }
  bench.counters["cells"] = f.cells;
  bench.counters["real_cells"] = f.real_cells;
  bench.counters["localized"] = timed > 0 ? double(localized) / timed : 0.0;
  bench.counters["matches"] = timed > 0 ? double(matches) / timed : 0.0;
  bench.counters["fixture_s"] = f.seconds;
  bench.counters["restore_s"] = restore_s;
  if (report_items) {
    bench.SetItemsProcessed(bench.iterations());
  } else {
    bench.counters["max_ms"] = 1e3 * max_s;
    bench.counters["max_cpu_ms"] = 1e3 * max_cpu_s;
    bench.counters["max_frame"] = max_frame;
  }
}

void BM_TrackingIngest(benchmark::State& state) { Run(state, true); }
BENCHMARK(BM_TrackingIngest)
    ->Arg(1000)
    ->Arg(10000)
    ->Arg(100000)
    ->Arg(1000000)
    ->Iterations(kTimedFrames)
    ->Unit(benchmark::kMillisecond);

void BM_LongestLockHold(benchmark::State& state) { Run(state, false); }
BENCHMARK(BM_LongestLockHold)
    ->Arg(1000)
    ->Arg(1000000)
    ->Iterations(kTimedFrames)
    ->Unit(benchmark::kMillisecond);

void BM_CheckpointExport(benchmark::State& bench) {
  const Fixture& f = MakeFixture(static_cast<int>(bench.range(0)));
  auto state = engine::MapState::FromSnapshot(f.snapshot).value();
  size_t cells = 0;
  for (auto _ : bench) {
    engine::MapSnapshot snap = state->Export();
    cells = snap.sensors[0].gcs.nodes.size();
    benchmark::DoNotOptimize(snap);
  }
  bench.counters["cells"] = static_cast<double>(cells);
}
void BM_TrainWithFold(benchmark::State& bench) {
  const Fixture& f = MakeFixture(static_cast<int>(bench.range(0)));
  gcs::GcsOptions options = f.snapshot.sensors[0].config.gcs;
  if (bench.range(1) != 0) options.beta = 0.5;
  auto network =
      gcs::GrowingCellStructures::FromState(options, f.snapshot.sensors[0].gcs)
          .value();
  const engine::Perception& p = f.perceptions[1];
  std::vector<Eigen::Vector2d> positions(p.offsets.rows());
  const Eigen::Vector2d at = Stretch()[1].translation();
  for (int i = 0; i < p.offsets.rows(); ++i) {
    positions[i] = at + p.offsets.row(i).transpose();
  }
  gcs::WorldBox tile;
  tile.max = Eigen::Vector2d(kTile, kTile);
  int64_t t = 0;
  for (auto _ : bench) {
    auto s = network.Train(p.features.descriptors, positions, ++t,
                           gcs::TrainMode::kGrow, 1.0, gcs::kAnyNode, tile);
    if (!s.ok()) std::abort();
  }
  bench.counters["cells"] = network.size();
}
BENCHMARK(BM_TrainWithFold)
    ->ArgsProduct({{1000, 1000000}, {0, 1}})
    ->Iterations(20)
    ->Unit(benchmark::kMillisecond);

BENCHMARK(BM_CheckpointExport)
    ->Arg(1000)
    ->Arg(1000000)
    ->Iterations(3)
    ->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace topomap
