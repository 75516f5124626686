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
// BM_CheckpointExport/N: MapState::Export, the copy a full checkpoint takes
// under the writer lock: O(cells) (docs/EVALUATION.md).
// BM_CheckpointAfterChange/N/I: one checkpoint of the N-cell map after
// kChangeFrames (500, EngineOptions::checkpoint_every_frames) tracking
// frames of change, written to a SqliteStore on disk that holds the map as
// it was before them. I = 0: full (MapState::Export, then
// SqliteStore::WriteCheckpoint of every row); I = 1: incremental
// (MapState::TakeCheckpoint with the default share: the changed rows, then
// WriteCheckpointDelta); I = 2: the same with the map's loop closing off,
// so that no loop closure moves every cell in the 500 frames. Counters:
// lock_ms, what MapEngine holds the writer lock for (the copy); write_ms, the
// store write after it (without the lock since the incremental checkpoints);
// delta_cells (changed + removed cells in the delta, 0 for a full one);
// delta_moved (cells whose position alone changed: the tracker's back and forth
// closes a loop, which moves every cell); cells (before), cells_after.
// BM_TrainWithFold/N/1: GrowingCellStructures::Train of one perceived frame
// on the sensor map alone (the real cells' region), with beta = 0.5 so that
// the lazy decay's scale underflows and is folded into every cell once per
// frame (with the default beta once per ~460k signals): the difference
// between N = 1M and 1k is the fold's cost at 1M, an O(cells) step that
// still runs under the writer lock, rarely. BM_TrainWithFold/N/0 is the
// same with the default beta (no fold), the control.
// BM_Relocalize/N/M: relocalising one frame against the whole sensor map
// of N cells with no prior (a new or lost vehicle, Localize): what
// localization::Localize costs per frame (the search for each
// descriptor's best cells, then the RANSAC placement), over kRelocFrames
// frames rendered near the surveyed stretch at other headings (the real
// cells' region; the filler cells compete in descriptor space). M is the
// search: 0 the exact scan (GlobalSearch::kExact), 1 the map's hnswlib
// index (GlobalSearch::kIndexed, built before the timing: build_s), 2
// faiss IndexHNSWFlat and 3 faiss IndexIVFFlat (candidates from faiss,
// re-scored exactly like the hnswlib path, then the same placement).
// Counters: recall (share of the frames that the exact scan relocalises
// that this search puts within 0.5 m of the exact pose; 1 for M = 0),
// localized (share of all frames), index_mb, build_s. M = 1 uses the index
// at every size (GrowingCellStructures::kAnnMinCells is read off it).
#include <benchmark/benchmark.h>
#include <faiss/IndexFlat.h>
#include <faiss/IndexHNSW.h>
#include <faiss/IndexIVFFlat.h>
#include <omp.h>
#include <time.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <limits>
#include <map>
#include <memory>
#include <numeric>
#include <optional>
#include <random>
#include <shared_mutex>
#include <string>
#include <thread>

#include "core/engine/map_engine.h"
#include "core/engine/map_state.h"
#include "core/features/allocator_tuning.h"
#include "core/gcs/bmu_search.h"
#include "core/localization/localizer.h"
#include "core/optimization/pose_graph_test_util.h"
#include "core/testing/image_encoding.h"
#include "core/testing/synthetic_seabed.h"
#include "core/testing/trajectories.h"
#include "storage/sqlite_store.h"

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
    bench.counters["max_frame"] = max_frame;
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
constexpr int kChangeFrames = 500;

void BM_CheckpointAfterChange(benchmark::State& bench) {
  const Fixture& f = MakeFixture(static_cast<int>(bench.range(0)));
  const bool incremental = bench.range(1) != 0;
  std::unique_ptr<engine::MapState> state;
  if (bench.range(1) == 2) {
    engine::MapSnapshot no_loops = f.snapshot;
    no_loops.options.loop_closure.enabled = false;
    state = engine::MapState::FromSnapshot(no_loops).value();
  } else {
    state = engine::MapState::FromSnapshot(f.snapshot).value();
  }
  const std::string path =
      "/tmp/topomap_scale_bench_" + std::to_string(getpid()) + ".db";
  double lock_s = 0.0, write_s = 0.0;
  int64_t delta_cells = 0, delta_moved = 0, cells_after = 0;
  {
    storage::StoreOptions options;
    options.path = path;
    auto store = storage::SqliteStore::Open(options).value();
    std::vector<engine::SensorConfig> sensors;
    for (const auto& s : f.snapshot.sensors) sensors.push_back(s.config);
    if (!store->CreateMapWithSensors(f.snapshot.id, f.snapshot.options, sensors)
             .ok() ||
        !store->WriteCheckpoint(f.snapshot, 0).ok()) {
      std::abort();
    }
    int64_t sequence = 0;
    engine::FrameInput first = Frame("tracker", sequence++);
    first.pose_prior = Stretch()[0];
    if (!state->Apply(first, {f.perceptions[0]}, nullptr).ok()) std::abort();
    for (auto _ : bench) {
      bench.PauseTiming();
      for (int i = 0; i < kChangeFrames; ++i, ++sequence) {
        auto r = state->Apply(Frame("tracker", sequence),
                              {f.perceptions[PoseOf(sequence)]}, nullptr);
        if (!r.ok()) std::abort();
      }
      bench.ResumeTiming();
      const auto t0 = std::chrono::steady_clock::now();
      const engine::MapCheckpoint c = state->TakeCheckpoint(
          !incremental, engine::EngineOptions().checkpoint_delta_max_share);
      const auto t1 = std::chrono::steady_clock::now();
      const absl::Status written =
          c.full ? store->WriteCheckpoint(*c.full, 0)
                 : store->WriteCheckpointDelta(c.delta, 0);
      const auto t2 = std::chrono::steady_clock::now();
      if (!written.ok()) {
        bench.SkipWithError(std::string(written.message()).c_str());
        break;
      }
      lock_s = std::chrono::duration<double>(t1 - t0).count();
      write_s = std::chrono::duration<double>(t2 - t1).count();
      delta_cells = c.full ? 0 : c.delta.cells();
      delta_moved = c.full ? 0 : c.delta.moved();
      cells_after = state->sensors()[0]->gcs.size();
    }
  }
  for (const char* suffix : {"", "-wal", "-shm"}) {
    std::remove((path + suffix).c_str());
  }
  bench.counters["lock_ms"] = 1e3 * lock_s;
  bench.counters["write_ms"] = 1e3 * write_s;
  bench.counters["delta_cells"] = static_cast<double>(delta_cells);
  bench.counters["delta_moved"] = static_cast<double>(delta_moved);
  bench.counters["cells_after"] = static_cast<double>(cells_after);
  bench.counters["cells"] = f.cells;
}
BENCHMARK(BM_CheckpointAfterChange)
    ->ArgsProduct({{10000, 100000, 1000000}, {0, 1, 2}})
    ->Iterations(1)
    ->Unit(benchmark::kMillisecond);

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

// BM_LoopClosureHold/P/N/M: an optimisation of a map of about P places
// (P - the surveyor's filler places: a lawn-mower chain of 200 places a lane,
// 0.25 m apart, dead-reckoned with 1% scale bias, and 300 loop edges
// between neighbouring lanes, as in bench/optimization_bench) over the
// N-cell map of MakeFixture, every filler cell anchored to a filler place
// (its node links), with the trigger's counters set so that the tracker's
// first frame starts a solve (LoopCloser::Start, under the frame's lock).
// The tracker then flies the stretch until the frame that collects the
// solve and moves every cell, place and vehicle (MapState::CloseLoops), and
// 10 frames more. M = 1: the frames wait (untimed) for the background solve
// to finish before the frame that applies it, so that apply_ms is the move
// alone; M = 2: frames back to back while the solve runs on the other core
// (move_ms then includes any wait for it); M = 0: loop closure off, the
// same frames (the control for frames/s); M = 3: as M = 1, with every
// cell's move worked out under the lock instead of taken from the solve's
// thread (MapState::SetPreparedMovesForTesting(false): the move as it was
// before, the control for apply_ms on the same machine and load); M = 4:
// as M = 1, with the move collected inside the frame's Apply, as before
// MapEngine gave it a lock hold of its own (the control for move_ms), and
// the copy inside the starting frame's Apply; M = 5: as M = 1, with the
// copy inside the starting frame's Apply, as before MapEngine took it out
// (the control for start_ms and copy_max_ms). In M = 0-3, as in
// MapEngine, the frame that starts the solve only records it, and the
// graph, the anchors and then the cells (MapEngine::kLoopCopySliceCells at
// a time) are copied after it, a step per hold of the lock
// (MapState::CopyForLoopClosure).
// Counters: start_ms (the Apply that started the solve), copy_max_ms (the
// longest copy step, one hold of the reader lock; 0 in M = 4 and 5, where
// the copy is in start_ms), copy_ms (every step), copy_steps, move_ms (the move
// of the map, MapState::CloseLoopsBeforeFrame: one hold of the writer lock;
// 0 in mode 4; move_cpu_ms the same move's CPU time), apply_ms (the Apply of
// the frame after the move, or that moved the map in mode 4), max_ms (the
// longest hold, wall clock: MapEngine holds the map's writer lock for one move
// or one Apply), other_ms (the mean Apply of the other frames), frames_per_s (1
// / the mean Apply of every frame), max_ms counts the copy steps too (the
// longest hold of the lock, reader or writer: what a frame may wait for),
// max_frame (the frame whose Apply was the longest; -1 when a move or a copy
// step was longer), solve_s (the solve's wall time), places, cells.
constexpr int kFillerPerLane = 200;

struct PlacesFixture {
  engine::MapSnapshot snapshot;
  int places = 0;
};

const PlacesFixture& MakePlacesFixture(int places, int cells) {
  static std::map<std::pair<int, int>, std::unique_ptr<PlacesFixture>> cache;
  auto& slot = cache[{places, cells}];
  if (slot) return *slot;
  const Fixture& f = MakeFixture(cells);
  auto out = std::make_unique<PlacesFixture>();
  engine::MapSnapshot& snap = out->snapshot;
  snap = f.snapshot;
  const int filler = std::max(0, places - static_cast<int>(snap.places.size()));
  const int lanes = std::max(2, (filler + kFillerPerLane - 1) / kFillerPerLane);
  // The chain lies south-west of the seabed's tile, among the filler cells.
  std::vector<Pose2d> truth =
      optimization::testing::Lawnmower(lanes, kFillerPerLane, 0.25, 1.0);
  for (Pose2d& p : truth) p.x -= 60.0, p.y -= 60.0;
  optimization::testing::OdometryNoise noise;
  noise.sigma_xy = 0.01;
  noise.sigma_heading = 0.002;
  noise.heading_bias = 0.0;
  noise.stated_sigma_xy = 0.02;
  noise.stated_sigma_heading = 0.004;
  const int64_t first = snap.next_place_id;
  const optimization::testing::Chain chain =
      optimization::testing::DriftedChain(truth, first, noise);
  const int n = static_cast<int>(chain.nodes.size());
  for (int i = 0; i < n; ++i) {
    map::Place p;
    p.id = chain.nodes[i].id;
    p.pose = chain.nodes[i].pose;
    p.vehicle = VehicleId("filler");
    p.timestamp = i;
    snap.places.push_back(std::move(p));
  }
  // Every filler cell observed from one filler place, spread evenly.
  const std::vector<gcs::Node>& nodes = snap.sensors[0].gcs.nodes;
  const int64_t filler_cells = f.cells - f.real_cells;
  for (int64_t k = 0; k < filler_cells; ++k) {
    const int at = static_cast<int>(k * n / std::max<int64_t>(1, filler_cells));
    snap.places[snap.places.size() - n + at].observed_nodes.emplace_back(
        Cam(), nodes[f.real_cells + k].id);
  }
  for (int i = 0; i + 1 < n; ++i) {
    snap.edges.push_back(
        {chain.nodes[i].id, chain.nodes[i + 1].id,
         Distance(chain.nodes[i].pose, chain.nodes[i + 1].pose),
         map::EdgeKind::kOdometry});
  }
  engine::LoopClosureState& lc = snap.loop_closure;
  for (const auto& c : chain.odometry) lc.constraints.push_back(c);
  std::mt19937 rng(11);
  std::uniform_int_distribution<int> along(0, kFillerPerLane - 1);
  constexpr int kLoops = 300;
  for (int k = 0; k < kLoops; ++k) {
    const int lane = k % (lanes - 1);
    const int x = along(rng);
    const int a =
        lane * kFillerPerLane + (lane % 2 == 0 ? x : kFillerPerLane - 1 - x);
    const int b = (lane + 1) * kFillerPerLane +
                  ((lane + 1) % 2 == 0 ? x : kFillerPerLane - 1 - x);
    lc.constraints.push_back(optimization::testing::LoopEdge(
        first + b, first + a, truth[b], truth[a], 0.05, 0.01));
  }
  // Due at the next frame: a loop since the last solve, a large chi^2, and
  // every filler place new.
  lc.chi2_since = 1e6;
  lc.loops_since = kLoops;
  lc.places_since = n;
  lc.stats.loop_constraints = kLoops;
  snap.next_place_id = first + n;
  out->places = static_cast<int>(snap.places.size());
  slot = std::move(out);
  return *slot;
}

void BM_LoopClosureHold(benchmark::State& bench) {
  const PlacesFixture& pf = MakePlacesFixture(static_cast<int>(bench.range(0)),
                                              static_cast<int>(bench.range(1)));
  const Fixture& f = MakeFixture(static_cast<int>(bench.range(1)));
  const int mode = static_cast<int>(bench.range(2));
  double start_s = 0, apply_s = 0, max_s = 0, other_s = 0, all_s = 0;
  double solve_s = 0, move_s = 0, move_cpu_s = 0, copy_s = 0, copy_max_s = 0;
  int others = 0, frames = 0, apply_frame = -1, copy_steps = 0;
  int max_frame = -1;
  int64_t moved_cells = 0;
  for (auto _ : bench) {
    engine::MapSnapshot snap = pf.snapshot;
    snap.options.loop_closure.enabled = mode != 0;
    auto state = engine::MapState::FromSnapshot(snap).value();
    if (mode == 3) state->SetPreparedMovesForTesting(false);
    state->SetLoopClosureCopiesDeferred(mode <= 3);
    const int total =
        1 + pf.places / engine::LoopCloser::kPlacesPerDelayFrame + 1 + 10;
    for (int k = 0; k < total; ++k) {
      engine::FrameInput frame = Frame("tracker", k);
      if (k == 0) frame.pose_prior = Stretch()[0];
      if ((mode == 1 || mode == 3 || mode == 4) && state->loops().pending() &&
          state->loops().DueToApply(state->frames())) {
        while (!state->loops().solve_ready()) {
          std::this_thread::sleep_for(std::chrono::milliseconds(20));
        }
      }
      // MapEngine moves the map under a hold of its own before the frame
      // (MapState::CloseLoopsBeforeFrame); mode 4 leaves it to the frame.
      if (mode != 4 && state->LoopClosureDue()) {
        const auto m0 = std::chrono::steady_clock::now();
        const double mc0 = ThreadCpuSeconds();
        std::optional<engine::LoopCloser::Outcome> spent =
            state->CloseLoopsBeforeFrame();
        move_cpu_s = ThreadCpuSeconds() - mc0;
        move_s =
            std::chrono::duration<double>(std::chrono::steady_clock::now() - m0)
                .count();
        if (move_s > max_s) max_frame = -1;
        max_s = std::max(max_s, move_s);
        spent.reset();  // as MapEngine, after the lock
      }
      const auto t0 = std::chrono::steady_clock::now();
      auto r = state->Apply(frame, {f.perceptions[k == 0 ? 0 : PoseOf(k - 1)]},
                            nullptr);
      const double s =
          std::chrono::duration<double>(std::chrono::steady_clock::now() - t0)
              .count();
      if (!r.ok()) {
        bench.SkipWithError(std::string(r.status().message()).c_str());
        return;
      }
      if (s > max_s) max_frame = k;
      max_s = std::max(max_s, s);
      all_s += s;
      ++frames;
      // MapEngine::CopyForLoopClosure, after the frame's hold: each slice's
      // buffer paged in off the lock (untimed), then the step (timed).
      std::vector<gcs::GrowingCellStructures::PositionMove> spare;
      while (state->LoopClosureCopyPending()) {
        spare.resize(engine::MapEngine::kLoopCopySliceCells);
        spare.clear();
        const auto c0 = std::chrono::steady_clock::now();
        state->CopyForLoopClosure(engine::MapEngine::kLoopCopySliceCells,
                                  &spare);
        const double c =
            std::chrono::duration<double>(std::chrono::steady_clock::now() - c0)
                .count();
        copy_s += c;
        copy_max_s = std::max(copy_max_s, c);
        if (c > max_s) max_frame = -1;
        max_s = std::max(max_s, c);
        ++copy_steps;
      }
      if (k == 0) {
        start_s = s;
      } else if (r->map_optimized) {
        apply_s = s;
        apply_frame = k;
      } else {
        other_s += s;
        ++others;
      }
    }
    solve_s = state->loops().state().stats.solve_seconds;
    moved_cells = state->sensors()[0]->gcs.size();
  }
  bench.counters["start_ms"] = 1e3 * start_s;
  bench.counters["copy_ms"] = 1e3 * copy_s;
  bench.counters["copy_max_ms"] = 1e3 * copy_max_s;
  bench.counters["copy_steps"] = copy_steps;
  bench.counters["move_ms"] = 1e3 * move_s;
  bench.counters["move_cpu_ms"] = 1e3 * move_cpu_s;
  bench.counters["apply_ms"] = 1e3 * apply_s;
  bench.counters["apply_frame"] = apply_frame;
  bench.counters["max_ms"] = 1e3 * max_s;
  bench.counters["max_frame"] = max_frame;
  bench.counters["other_ms"] = others > 0 ? 1e3 * other_s / others : 0.0;
  bench.counters["frames_per_s"] = all_s > 0 ? frames / all_s : 0.0;
  bench.counters["solve_s"] = solve_s;
  bench.counters["places"] = pf.places;
  bench.counters["cells"] = static_cast<double>(moved_cells);
}
BENCHMARK(BM_LoopClosureHold)
    ->ArgsProduct({{10000}, {100000, 1000000}, {0, 1, 2, 3, 4, 5}})
    ->Iterations(1)
    ->Unit(benchmark::kMillisecond);

constexpr int kRelocFrames = 16;

// Frames near the surveyed stretch: between its poses, turned by up to
// +-1 rad, so that no frame is one the map was built from.
const std::vector<engine::Perception>& RelocFrames(const Fixture& f) {
  static std::vector<engine::Perception>* frames = nullptr;
  if (frames != nullptr) return *frames;
  frames = new std::vector<engine::Perception>();
  auto state = engine::MapState::FromSnapshot(f.snapshot).value();
  testing::SeabedOptions options;
  options.width_px = 2048;
  options.height_px = 2048;
  options.metres_per_pixel = kMpp;
  options.data_dir = TOPOMAP_OPENCV_DATA_DIR;
  const auto seabed = testing::SyntheticSeabed::Create(options).value();
  const std::vector<Pose2d> stretch = Stretch();
  std::mt19937 rng(2);
  std::uniform_real_distribution<double> along(0.0, kSurveyFrames - 1);
  std::uniform_real_distribution<double> turn(-1.0, 1.0);
  for (int k = 0; k < kRelocFrames; ++k) {
    const double u = along(rng);
    const int i = static_cast<int>(u);
    const double t = u - i;
    const Pose2d& a = stretch[i];
    const Pose2d& b = stretch[i + 1];
    const Pose2d p{a.x + t * (b.x - a.x), a.y + t * (b.y - a.y),
                   WrapAngle(a.heading + turn(rng))};
    engine::SensorObservation obs;
    obs.sensor = Cam();
    obs.image = testing::EncodePng(seabed.Render(p, Camera()));
    frames->push_back(state->sensor(Cam())->pipeline->Perceive(obs).value());
  }
  return *frames;
}

struct RelocFixture {
  std::unique_ptr<gcs::GrowingCellStructures> map;
  localization::LocalizerOptions options;
  std::vector<std::optional<Pose2d>> exact;  // the exact scan's answers
};

RelocFixture& MakeRelocFixture(int cells) {
  static std::map<int, std::unique_ptr<RelocFixture>> cache;
  auto& slot = cache[cells];
  if (slot) return *slot;
  const Fixture& f = MakeFixture(cells);
  auto r = std::make_unique<RelocFixture>();
  r->options = f.snapshot.sensors[0].config.localizer;
  r->map = std::make_unique<gcs::GrowingCellStructures>(
      gcs::GrowingCellStructures::FromState(f.snapshot.sensors[0].config.gcs,
                                            f.snapshot.sensors[0].gcs)
          .value());
  for (const engine::Perception& p : RelocFrames(f)) {
    auto fix = localization::Localize(*r->map, p.features.descriptors,
                                      p.offsets, std::nullopt, r->options);
    r->exact.push_back(fix.ok() ? std::optional<Pose2d>(fix->pose)
                                : std::nullopt);
  }
  slot = std::move(r);
  return *slot;
}

// Best two of each query among faiss's candidates, re-scored exactly (the
// hnswlib path's rule, FindBestMatchesIndexed).
std::vector<gcs::BmuMatch> Rescore(
    const gcs::GrowingCellStructures& map, const DescriptorMatrix& queries,
    const std::vector<NodeId>& ids,
    const std::vector<faiss::Index::idx_t>& labels, int k) {
  std::vector<gcs::BmuMatch> out(queries.rows());
  for (int q = 0; q < static_cast<int>(queries.rows()); ++q) {
    gcs::BmuMatch& m = out[q];
    m.query = q;
    for (int j = 0; j < k; ++j) {
      const faiss::Index::idx_t l = labels[static_cast<size_t>(q) * k + j];
      if (l < 0) continue;
      const NodeId n = ids[l];
      const float d = gcs::SquaredDistance(queries.row(q).data(),
                                           map.node(n)->prototype.data(),
                                           static_cast<int>(queries.cols()));
      if (d < m.best_distance2) {
        m.second = m.best;
        m.second_distance2 = m.best_distance2;
        m.best = n;
        m.best_distance2 = d;
      } else if (d < m.second_distance2) {
        m.second = n;
        m.second_distance2 = d;
      }
    }
  }
  return out;
}

void BM_Relocalize(benchmark::State& bench) {
  const int cells = static_cast<int>(bench.range(0));
  const int mode = static_cast<int>(bench.range(1));
  RelocFixture& r = MakeRelocFixture(cells);
  const std::vector<engine::Perception>& frames =
      RelocFrames(MakeFixture(cells));
  // M = 1 goes through the index at every size, so that the sizes at which
  // it beats the exact scan can be read off (kAnnMinCells).
  r.map->set_ann_min_cells(
      mode == 1 ? 0 : gcs::GrowingCellStructures::kAnnMinCells);
  const gcs::GrowingCellStructures& map = *r.map;
  const int k = gcs::AnnOptions().candidates;
  std::unique_ptr<faiss::Index> index;
  std::unique_ptr<faiss::IndexFlatL2> quantizer;
  std::vector<NodeId> ids;
  double build_s = 0.0, index_bytes = 0.0;
  const auto build_start = std::chrono::steady_clock::now();
  if (mode == 1) {
    index_bytes = static_cast<double>(map.ann_index().memory_bytes());
  } else if (mode >= 2) {
    const int d = map.options().dimension;
    std::vector<float> data;
    data.reserve(static_cast<size_t>(map.size()) * d);
    map.ForEachNode([&](const gcs::Node& n) {
      ids.push_back(n.id);
      data.insert(data.end(), n.prototype.data(), n.prototype.data() + d);
    });
    const faiss::Index::idx_t n = static_cast<faiss::Index::idx_t>(ids.size());
    if (mode == 2) {
      auto hnsw = std::make_unique<faiss::IndexHNSWFlat>(d, 16);
      hnsw->hnsw.efConstruction = 64;
      hnsw->hnsw.efSearch = 48;
      hnsw->add(n, data.data());
      index_bytes = 4.0 * n * d + 4.0 * hnsw->hnsw.neighbors.size() +
                    4.0 * hnsw->hnsw.levels.size() +
                    8.0 * hnsw->hnsw.offsets.size();
      index = std::move(hnsw);
    } else {
      const int nlist = std::max(16, static_cast<int>(4 * std::sqrt(n)));
      quantizer = std::make_unique<faiss::IndexFlatL2>(d);
      auto ivf =
          std::make_unique<faiss::IndexIVFFlat>(quantizer.get(), d, nlist);
      const faiss::Index::idx_t train =
          std::min<faiss::Index::idx_t>(n, 40 * nlist);
      ivf->train(train, data.data());
      ivf->add(n, data.data());
      ivf->nprobe = 16;
      index_bytes = (4.0 * d + 8.0) * n + 4.0 * nlist * d;
      index = std::move(ivf);
    }
  }
  build_s = std::chrono::duration<double>(std::chrono::steady_clock::now() -
                                          build_start)
                .count();
  // One thread for the timed searches, as the hnswlib path and the exact
  // scan run (faiss would use OpenMP over the frame's queries).
  omp_set_num_threads(1);
  int frame = 0, exact_found = 0, agreed = 0, localized = 0;
  int64_t descriptors = 0;
  std::vector<float> distances;
  std::vector<faiss::Index::idx_t> labels;
  for (auto _ : bench) {
    const engine::Perception& p = frames[frame % frames.size()];
    absl::StatusOr<localization::Localization> fix;
    if (mode <= 1) {
      fix = localization::Localize(map, p.features.descriptors, p.offsets,
                                   std::nullopt, r.options, gcs::kAnyNode,
                                   mode == 0
                                       ? localization::GlobalSearch::kExact
                                       : localization::GlobalSearch::kIndexed);
    } else {
      const DescriptorMatrix& q = p.features.descriptors;
      distances.resize(static_cast<size_t>(q.rows()) * k);
      labels.resize(distances.size());
      index->search(q.rows(), q.data(), k, distances.data(), labels.data());
      fix = localization::Place(
          localization::CandidatesFromMatches(
              map, Rescore(map, q, ids, labels, k), p.offsets, r.options),
          std::nullopt, r.options);
    }
    descriptors += p.features.descriptors.rows();
    const std::optional<Pose2d>& exact = r.exact[frame % frames.size()];
    localized += fix.ok() ? 1 : 0;
    if (exact) {
      ++exact_found;
      if (fix.ok() &&
          (fix->pose.translation() - exact->translation()).norm() <= 0.5) {
        ++agreed;
      }
    }
    ++frame;
  }
  omp_set_num_threads(omp_get_num_procs());
  bench.counters["cells"] = map.size();
  bench.counters["recall"] =
      exact_found > 0 ? static_cast<double>(agreed) / exact_found : 0.0;
  bench.counters["exact_found"] = exact_found;
  bench.counters["localized"] = frame > 0 ? double(localized) / frame : 0.0;
  bench.counters["index_mb"] = index_bytes / (1 << 20);
  bench.counters["descriptors"] = frame > 0 ? double(descriptors) / frame : 0;
  bench.counters["build_s"] = build_s;
}
BENCHMARK(BM_Relocalize)
    ->ArgsProduct({{1000, 100000, 1000000}, {0, 1, 2, 3}})
    ->Iterations(kRelocFrames)
    ->Unit(benchmark::kMillisecond);
// Where the index starts to beat the exact scan (kAnnMinCells).
BENCHMARK(BM_Relocalize)
    ->ArgsProduct({{10000, 30000}, {0, 1}})
    ->Iterations(kRelocFrames)
    ->Unit(benchmark::kMillisecond);

// BM_RelocalizeTuning/N/E/S (issue 16's 50 ms target at 1M cells):
// BM_Relocalize/N/1 (Localize through the map's hnswlib index) with the
// index's search beam set to E (AnnOptions::ef_search, 48 by default; at
// least the 8 candidates) and only every S-th descriptor of each frame
// queried and placed (its offsets with it). The index is built once per
// process (the fixture's, shared with BM_Relocalize/N/1) and retuned;
// recall is against the exact scan on every descriptor (BM_Relocalize's
// exact answers): the share of the frames it relocalises that this puts
// within 0.5 m of the exact pose. CPU time is the benchmark thread's.
void BM_RelocalizeTuning(benchmark::State& bench) {
  const int cells = static_cast<int>(bench.range(0));
  const int ef = static_cast<int>(bench.range(1));
  const int stride = static_cast<int>(bench.range(2));
  RelocFixture& r = MakeRelocFixture(cells);
  const std::vector<engine::Perception>& frames =
      RelocFrames(MakeFixture(cells));
  r.map->set_ann_min_cells(0);
  const gcs::GrowingCellStructures& map = *r.map;
  const auto build_start = std::chrono::steady_clock::now();
  map.ann_index();
  const double build_s = std::chrono::duration<double>(
                             std::chrono::steady_clock::now() - build_start)
                             .count();
  r.map->set_ann_ef_search(ef);
  std::vector<DescriptorMatrix> queries;
  std::vector<localization::OffsetMatrix> offsets;
  for (const engine::Perception& p : frames) {
    const int rows =
        (static_cast<int>(p.features.descriptors.rows()) + stride - 1) / stride;
    DescriptorMatrix q(rows, p.features.descriptors.cols());
    localization::OffsetMatrix o(rows, 2);
    for (int i = 0; i < rows; ++i) {
      q.row(i) = p.features.descriptors.row(i * stride);
      o.row(i) = p.offsets.row(i * stride);
    }
    queries.push_back(std::move(q));
    offsets.push_back(std::move(o));
  }
  int frame = 0, exact_found = 0, agreed = 0, localized = 0;
  int64_t queried = 0;
  for (auto _ : bench) {
    const size_t k = frame % frames.size();
    auto fix = localization::Localize(map, queries[k], offsets[k], std::nullopt,
                                      r.options, gcs::kAnyNode,
                                      localization::GlobalSearch::kIndexed);
    queried += queries[k].rows();
    localized += fix.ok() ? 1 : 0;
    if (const std::optional<Pose2d>& exact = r.exact[k]) {
      ++exact_found;
      if (fix.ok() &&
          (fix->pose.translation() - exact->translation()).norm() <= 0.5) {
        ++agreed;
      }
    }
    ++frame;
  }
  r.map->set_ann_ef_search(gcs::AnnOptions().ef_search);
  bench.counters["cells"] = map.size();
  bench.counters["recall"] =
      exact_found > 0 ? static_cast<double>(agreed) / exact_found : 0.0;
  bench.counters["exact_found"] = exact_found;
  bench.counters["localized"] = frame > 0 ? double(localized) / frame : 0.0;
  bench.counters["descriptors"] = frame > 0 ? double(queried) / frame : 0;
  bench.counters["build_s"] = build_s;  // 0 once built by an earlier run
}
BENCHMARK(BM_RelocalizeTuning)
    ->ArgsProduct({{100000, 1000000}, {48, 32, 16}, {1, 2, 4}})
    ->Iterations(kRelocFrames)
    ->Unit(benchmark::kMillisecond);

// Lost vehicles restored with the map at N cells (placed, kLost, 2 m off
// the stretch, no odometry yet), one per relocalisation frame, and each
// one's candidate pose after its frame (nullopt: not found) on the exact
// path, for BM_LostRelocalize's recall.
engine::MapSnapshot WithLostVehicles(const engine::MapSnapshot& map) {
  engine::MapSnapshot out = map;
  for (int k = 0; k < kRelocFrames; ++k) {
    engine::VehicleSnapshot v;
    v.id = VehicleId("lost" + std::to_string(k));
    v.placed = true;
    v.pose = {Stretch()[0].x + 2.0, Stretch()[0].y, 0.0};
    v.position_variance = 1.0;
    v.heading_variance = 1.0;
    v.tracking.state = engine::TrackingState::kLost;
    v.last_sequence = 0;
    out.vehicles.push_back(std::move(v));
  }
  return out;
}
std::map<int, std::vector<std::optional<Pose2d>>>& ExactFinds() {
  static auto* finds = new std::map<int, std::vector<std::optional<Pose2d>>>();
  return *finds;
}

// BM_LostRelocalize/N/M (issue 16 item 2): a lost vehicle's frame through
// MapState as MapEngine runs it, at N cells. M = 1: MapState::SearchGlobally
// (the global index, as MapEngine::Prepare calls it, outside the write
// lock) and then Apply, which scores the cells found; M = 0: Apply alone,
// which scans the whole map exactly (as every lost frame did before). Each
// timed frame is the next frame of one of kRelocFrames lost vehicles (the
// relocalisation frames near the stretch, RelocFrames): a find is a
// candidate that the vehicle's next frame would confirm, so no frame moves
// or trains a cell and every frame meets the same map. The index is built
// before the timing (build_s). Counters: ms_cpu (the thread's CPU per
// frame, search and Apply), search_ms and apply_ms (wall, each part),
// found (share of frames with a find), recall (share of the frames the
// exact path found that M = 1 found within 0.5 m of the exact find; run
// M = 0 of the same N first, otherwise -1). M = 1 uses the index at every
// size, as BM_Relocalize/N/1 does (the engine uses it from kAnnMinCells on).
void BM_LostRelocalize(benchmark::State& bench) {
  const int cells = static_cast<int>(bench.range(0));
  const bool indexed = bench.range(1) == 1;
  const Fixture& f = MakeFixture(cells);
  const std::vector<engine::Perception>& frames = RelocFrames(f);
  auto state =
      engine::MapState::FromSnapshot(WithLostVehicles(f.snapshot)).value();
  const gcs::GrowingCellStructures& map = state->sensor(Cam())->gcs;
  double build_s = 0.0;
  if (indexed) {
    // At every size, as BM_Relocalize/N/1 (the engine from kAnnMinCells on).
    state->SetAnnMinCellsForTesting(0);
    const auto start = std::chrono::steady_clock::now();
    map.ann_index();
    build_s =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
            .count();
  }
  std::vector<std::optional<Pose2d>> finds;
  double cpu_s = 0.0, search_s = 0.0, apply_s = 0.0;
  int frame = 0;
  for (auto _ : bench) {
    const int k = frame % kRelocFrames;
    const std::string id = "lost" + std::to_string(k);
    engine::FrameInput input = Frame(id.c_str(), 1 + frame / kRelocFrames);
    const std::vector<engine::Perception> seen = {frames[k]};
    const double c0 = ThreadCpuSeconds();
    const auto t0 = std::chrono::steady_clock::now();
    if (indexed) input.global_candidates = state->SearchGlobally(input, seen);
    const auto t1 = std::chrono::steady_clock::now();
    auto r = state->Apply(input, seen, nullptr);
    const auto t2 = std::chrono::steady_clock::now();
    cpu_s += ThreadCpuSeconds() - c0;
    search_s += std::chrono::duration<double>(t1 - t0).count();
    apply_s += std::chrono::duration<double>(t2 - t1).count();
    if (!r.ok() || (indexed && !input.global_candidates)) {
      bench.SkipWithError(r.ok() ? "no global candidates"
                                 : std::string(r.status().message()).c_str());
      return;
    }
    const engine::TrackingMemory& memory =
        state->vehicles().at(VehicleId(id)).tracking;
    finds.push_back(memory.has_candidate ? std::optional(memory.candidate)
                                         : std::nullopt);
    ++frame;
  }
  int found = 0, exact_found = 0, agreed = 0;
  const auto exact = ExactFinds().find(cells);
  for (size_t i = 0; i < finds.size(); ++i) {
    found += finds[i].has_value();
    if (exact == ExactFinds().end() || i >= exact->second.size() ||
        !exact->second[i]) {
      continue;
    }
    ++exact_found;
    agreed += finds[i] && Distance(*finds[i], *exact->second[i]) <= 0.5;
  }
  if (!indexed) ExactFinds()[cells] = finds;
  const double n = std::max(frame, 1);
  bench.counters["cells"] = map.size();
  bench.counters["ms_cpu"] = 1e3 * cpu_s / n;
  bench.counters["search_ms"] = 1e3 * search_s / n;
  bench.counters["apply_ms"] = 1e3 * apply_s / n;
  bench.counters["found"] = found / n;
  bench.counters["exact_found"] = exact_found;
  bench.counters["recall"] =
      indexed ? (exact_found > 0 ? double(agreed) / exact_found : -1.0) : 1.0;
  bench.counters["build_s"] = build_s;
}
BENCHMARK(BM_LostRelocalize)
    ->ArgsProduct({{10000, 100000, 1000000}, {0, 1}})
    ->Iterations(kRelocFrames)
    ->Unit(benchmark::kMillisecond);

// BM_TrainIndexUpkeep/N/1: GrowingCellStructures::Train of the stretch's
// perceived frames on the sensor map (the real cells' region, as
// BM_TrainWithFold), with the global index built, so that each frame also
// keeps it up to date (the cells it creates, and the prototypes eq. 4
// moved past the drift threshold re-indexed). /0 is the same without the
// index: the difference is the upkeep's cost per frame. reindexed: cells
// re-indexed per frame.
void BM_TrainIndexUpkeep(benchmark::State& bench) {
  const Fixture& f = MakeFixture(static_cast<int>(bench.range(0)));
  auto network =
      gcs::GrowingCellStructures::FromState(f.snapshot.sensors[0].config.gcs,
                                            f.snapshot.sensors[0].gcs)
          .value();
  if (bench.range(1) != 0) network.ann_index();
  gcs::WorldBox tile;
  tile.max = Eigen::Vector2d(kTile, kTile);
  int64_t t = 0;
  for (auto _ : bench) {
    const int k = 1 + static_cast<int>(t % kSurveyFrames);
    const engine::Perception& p = f.perceptions[k];
    std::vector<Eigen::Vector2d> positions(p.offsets.rows());
    const Eigen::Vector2d at = Stretch()[k].translation();
    for (int i = 0; i < p.offsets.rows(); ++i) {
      positions[i] = at + p.offsets.row(i).transpose();
    }
    auto s = network.Train(p.features.descriptors, positions, ++t,
                           gcs::TrainMode::kGrow, 1.0, gcs::kAnyNode, tile);
    if (!s.ok()) std::abort();
  }
  bench.counters["cells"] = network.size();
  bench.counters["reindexed"] =
      bench.range(1) != 0 && t > 0
          ? static_cast<double>(network.ann_index().reindexed()) / t
          : 0.0;
}
BENCHMARK(BM_TrainIndexUpkeep)
    ->ArgsProduct({{1000, 100000}, {0, 1}})
    ->Iterations(30)
    ->Unit(benchmark::kMillisecond);

// BM_IndexBuildWait/N/M (issue 16 item 2): the writer's wait while a
// map's global index is built at N cells. A builder thread builds it while
// the tracker's frames (as BM_TrackingIngest) are applied one after the
// other under the writer lock of a std::shared_mutex, as MapEngine guards a
// map. M = 0, before: the build under the reader lock (what the first
// indexed search did, GrowingCellStructures::ann_index()): the writer's
// first frame waits for all of it. M = 1, after: MapEngine::BuildIndex's
// steps as of session 14, the copy in one hold (MapEngine now copies in
// slices: BM_IndexCopyWait) (MapState::StartGlobalIndexBuild under the reader
// lock, Run with no lock, up to 8 catch-up rounds under the reader lock until
// at most 64 cells are left, FinishGlobalIndexBuild under the writer lock).
// Frames are applied until the index is in. Counters: build_s (the builder's
// wall time, copy to swap), max_wait_ms (the longest a frame waited for the
// writer lock), max_apply_ms (the longest Apply, the lock held),
// copy_ms and swap_ms (M = 1: the reader lock held for the copy, the
// writer lock for the last catch-up and the swap; the writer starts after
// the copy, so max_wait_ms leaves it out: in MapEngine a frame that arrives
// during the copy waits up to copy_ms), frames (applied during
// the build), caught_up (cells caught up after the copy, in rounds and at
// the swap).
void BM_IndexBuildWait(benchmark::State& bench) {
  const Fixture& f = MakeFixture(static_cast<int>(bench.range(0)));
  const bool off_lock = bench.range(1) == 1;
  auto state = engine::MapState::FromSnapshot(f.snapshot).value();
  state->SetAnnMinCellsForTesting(0);
  engine::FrameInput first = Frame("tracker", 0);
  first.pose_prior = Stretch()[0];
  if (!state->Apply(first, {f.perceptions[0]}, nullptr).ok()) std::abort();
  for (auto _ : bench) {
    std::shared_mutex mu;
    std::atomic<bool> started{false}, done{false};
    double build_s = 0.0, copy_s = 0.0, swap_s = 0.0;
    int caught_up = 0;
    std::thread builder([&] {
      const auto t0 = std::chrono::steady_clock::now();
      if (!off_lock) {
        std::shared_lock lock(mu);
        started = true;
        state->sensor(Cam())->gcs.ann_index();
      } else {
        engine::MapState::GlobalIndexBuild build;
        {
          std::shared_lock lock(mu);
          build = state->StartGlobalIndexBuild();
          copy_s = std::chrono::duration<double>(
                       std::chrono::steady_clock::now() - t0)
                       .count();
        }
        started = true;
        if (!build.Run(nullptr)) std::abort();
        for (int round = 0; round < 8; ++round) {
          int cells = 0;
          std::vector<gcs::AnnChanges> changes;
          {
            std::shared_lock lock(mu);
            changes = state->TakeGlobalIndexChanges(build, &cells);
          }
          build.CatchUp(changes);
          caught_up += cells;
          if (cells <= 64) break;
        }
        std::unique_lock lock(mu);
        const auto s0 = std::chrono::steady_clock::now();
        caught_up += state->sensor(Cam())->gcs.ann_changes_pending();
        if (state->FinishGlobalIndexBuild(std::move(build)) != 1) std::abort();
        swap_s =
            std::chrono::duration<double>(std::chrono::steady_clock::now() - s0)
                .count();
      }
      build_s =
          std::chrono::duration<double>(std::chrono::steady_clock::now() - t0)
              .count();
      done = true;
    });
    while (!started) std::this_thread::yield();
    double max_wait_s = 0.0, max_apply_s = 0.0;
    int frames = 0;
    while (!done) {
      const auto t0 = std::chrono::steady_clock::now();
      std::unique_lock lock(mu);
      const auto t1 = std::chrono::steady_clock::now();
      auto r = state->Apply(Frame("tracker", frames + 1),
                            {f.perceptions[PoseOf(frames)]}, nullptr);
      const auto t2 = std::chrono::steady_clock::now();
      lock.unlock();
      if (!r.ok()) std::abort();
      max_wait_s =
          std::max(max_wait_s, std::chrono::duration<double>(t1 - t0).count());
      max_apply_s =
          std::max(max_apply_s, std::chrono::duration<double>(t2 - t1).count());
      ++frames;
    }
    builder.join();
    if (!state->sensor(Cam())->gcs.ann_index_built()) std::abort();
    bench.counters["build_s"] = build_s;
    bench.counters["max_wait_ms"] = 1e3 * max_wait_s;
    bench.counters["max_apply_ms"] = 1e3 * max_apply_s;
    bench.counters["copy_ms"] = 1e3 * copy_s;
    bench.counters["swap_ms"] = 1e3 * swap_s;
    bench.counters["frames"] = frames;
    bench.counters["caught_up"] = caught_up;
  }
  bench.counters["cells"] = f.cells;
  bench.counters["nproc"] = std::thread::hardware_concurrency();
}
BENCHMARK(BM_IndexBuildWait)
    ->ArgsProduct({{10000, 100000, 1000000}, {0, 1}})
    ->Iterations(1)
    ->Unit(benchmark::kMillisecond);

// BM_IndexCopyWait/N/M (issue 16 item 2): the copy that starts a global
// index build (MapEngine::BuildIndex's step 1) while the tracker's frames
// are applied under the writer lock of a std::shared_mutex, as MapEngine
// guards a map; the writer starts before the copy. M = 0, before: one
// copy under one hold of the reader lock (MapState::StartGlobalIndexBuild
// of every cell). M = 1, after, as MapEngine::BuildIndex: the records
// started and the room allocated under one hold (StartGlobalIndexBuild(0)),
// the room paged in with no lock (GlobalIndexBuild::Prefault), then
// MapEngine::kIndexCopySliceCells cells per hold (CopyGlobalIndexCells
// until done). The
// build itself is left out (abandoned: BM_IndexBuildWait times it).
// Counters: copy_ms (first slice to last), max_hold_ms (the longest hold
// of the reader lock), max_wait_ms (the longest a frame waited for the
// writer lock), slices, frames (applied during the copy).
void BM_IndexCopyWait(benchmark::State& bench) {
  const Fixture& f = MakeFixture(static_cast<int>(bench.range(0)));
  const bool sliced = bench.range(1) == 1;
  auto state = engine::MapState::FromSnapshot(f.snapshot).value();
  state->SetAnnMinCellsForTesting(0);
  engine::FrameInput first = Frame("tracker", 0);
  first.pose_prior = Stretch()[0];
  if (!state->Apply(first, {f.perceptions[0]}, nullptr).ok()) std::abort();
  int frames = 0;
  for (auto _ : bench) {
    std::shared_mutex mu;
    std::atomic<bool> writing{false}, done{false};
    double copy_s = 0.0, max_hold_s = 0.0;
    int slices = 0;
    std::thread builder([&] {
      while (!writing) std::this_thread::yield();
      const int slice = sliced ? engine::MapEngine::kIndexCopySliceCells
                               : std::numeric_limits<int>::max();
      const auto t0 = std::chrono::steady_clock::now();
      engine::MapState::GlobalIndexBuild build;
      bool copied = false;
      while (!copied) {
        std::shared_lock lock(mu);
        const auto h0 = std::chrono::steady_clock::now();
        if (slices == 0) {
          build = state->StartGlobalIndexBuild(sliced ? 0 : slice);
          copied = build.sensors.empty() || build.sensors[0].second.copied;
        } else {
          copied = state->CopyGlobalIndexCells(build, slice);
        }
        ++slices;
        max_hold_s = std::max(
            max_hold_s,
            std::chrono::duration<double>(std::chrono::steady_clock::now() - h0)
                .count());
        lock.unlock();
        if (slices == 1 && sliced) build.Prefault();
      }
      copy_s =
          std::chrono::duration<double>(std::chrono::steady_clock::now() - t0)
              .count();
      {
        std::shared_lock lock(mu);
        state->AbandonGlobalIndexBuild(build);
      }
      done = true;
    });
    double max_wait_s = 0.0;
    int applied = 0;
    while (!done) {
      writing = true;
      const auto t0 = std::chrono::steady_clock::now();
      std::unique_lock lock(mu);
      const auto t1 = std::chrono::steady_clock::now();
      auto r = state->Apply(Frame("tracker", frames + 1),
                            {f.perceptions[PoseOf(frames)]}, nullptr);
      lock.unlock();
      if (!r.ok()) std::abort();
      max_wait_s =
          std::max(max_wait_s, std::chrono::duration<double>(t1 - t0).count());
      ++frames;
      ++applied;
    }
    builder.join();
    bench.counters["copy_ms"] = 1e3 * copy_s;
    bench.counters["max_hold_ms"] = 1e3 * max_hold_s;
    bench.counters["max_wait_ms"] = 1e3 * max_wait_s;
    bench.counters["slices"] = slices;
    bench.counters["frames"] = applied;
  }
  bench.counters["cells"] = f.cells;
  bench.counters["nproc"] = std::thread::hardware_concurrency();
}
BENCHMARK(BM_IndexCopyWait)
    ->ArgsProduct({{100000, 1000000}, {0, 1}})
    ->Iterations(3)
    ->Unit(benchmark::kMillisecond);

BENCHMARK(BM_CheckpointExport)
    ->Arg(1000)
    ->Arg(1000000)
    ->Iterations(3)
    ->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace topomap
