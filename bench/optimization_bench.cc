// The loop-closure back end of issue 15, timed.
//
//   build/bench/optimization_bench
//
// Graphs: a lawn-mower survey of `lanes` lanes of 200 places 0.5 m apart,
// lanes 2 m apart, dead-reckoned with 1% scale bias and noise of 1 cm and
// 0.002 rad a step (stated: twice that), no heading bias (a compass-aided
// AUV; the tests' 0.004 rad a step would coil 10k places into circles), and
// `loops` revisits between
// neighbouring lanes measured from the truth, spread evenly; 1 in 50 of them
// is a false loop (a place claimed to be 20 m from where it is). 1k places
// = 5 lanes, 10k = 50.
//
// BM_OptimizePoseGraph is what runs off the ingest path, on a copy.
// BM_ApplyCorrections is what would hold the write lock: 100k cells moved
// with their anchors. BM_CreateCorrections is the per-place part, which can
// be done before taking the lock; BM_ReanchorCells is both plus a copy of
// the positions (the pure function).
#include <benchmark/benchmark.h>

#include <map>
#include <memory>
#include <random>
#include <vector>

#include "core/optimization/cell_anchors.h"
#include "core/optimization/place_corrections.h"
#include "core/optimization/pose_graph_2d.h"
#include "core/optimization/pose_graph_test_util.h"

namespace topomap::optimization {
namespace {

constexpr int kPerLane = 200;

struct Scene {
  std::vector<Pose2d> truth;
  std::vector<PoseGraphNode> nodes;
  std::vector<PoseConstraint> constraints;
  int loops = 0;
};

const Scene& GetScene(int places, int loops) {
  static auto* scenes =
      new std::map<std::pair<int, int>, std::unique_ptr<Scene>>();
  auto& s = (*scenes)[{places, loops}];
  if (s) return *s;
  s = std::make_unique<Scene>();
  const int lanes = places / kPerLane;
  s->truth = testing::Lawnmower(lanes, kPerLane, 0.5, 2.0);
  testing::OdometryNoise noise;
  noise.sigma_xy = 0.01;
  noise.sigma_heading = 0.002;
  noise.heading_bias = 0.0;
  noise.stated_sigma_xy = 0.02;
  noise.stated_sigma_heading = 0.004;
  testing::Chain chain = testing::DriftedChain(s->truth, 1, noise);
  s->nodes = chain.nodes;
  s->constraints = chain.odometry;
  std::mt19937 rng(11);
  std::uniform_int_distribution<int> along(0, kPerLane - 1);
  for (int k = 0; k < loops; ++k) {
    // Lane k % (lanes - 1) and the next one, at the same x.
    const int lane = k % (lanes - 1);
    const int x = along(rng);
    const int a = lane * kPerLane + (lane % 2 == 0 ? x : kPerLane - 1 - x);
    const int b =
        (lane + 1) * kPerLane + ((lane + 1) % 2 == 0 ? x : kPerLane - 1 - x);
    Pose2d seen = s->truth[a];
    if (k % 50 == 49) seen.x += 20.0;  // a false loop
    s->constraints.push_back(
        testing::LoopEdge(b + 1, a + 1, s->truth[b], seen, 0.05, 0.01));
  }
  s->loops = loops;
  return *s;
}

void BM_OptimizePoseGraph(benchmark::State& state) {
  const Scene& scene = GetScene(state.range(0), state.range(1));
  PoseGraphResult last;
  for (auto _ : state) {
    auto result = OptimizePoseGraph(scene.nodes, scene.constraints);
    if (!result.ok()) {
      state.SkipWithError(std::string(result.status().message()).c_str());
      return;
    }
    last = *std::move(result);
    benchmark::DoNotOptimize(last.nodes.data());
  }
  state.counters["places"] = scene.nodes.size();
  state.counters["loops"] = scene.loops;
  state.counters["accepted"] = last.summary.loops_accepted;
  state.counters["rejected"] = last.summary.loops_rejected;
  state.counters["iterations"] = last.summary.iterations;
  state.counters["err_before_m"] = testing::MeanError(scene.nodes, scene.truth);
  state.counters["err_after_m"] = testing::MeanError(last.nodes, scene.truth);
}
BENCHMARK(BM_OptimizePoseGraph)
    ->Args({1000, 300})
    ->Args({10000, 300})
    ->Unit(benchmark::kMillisecond);

// 100k cells scattered within 1 m of their anchor, anchors uniform over the
// places, and the optimised poses of the 10k-place scene.
struct Cells {
  std::vector<PoseGraphNode> after;
  std::vector<PlaceId> anchors;
  std::vector<Eigen::Vector2d> positions;
};

const Cells& GetCells(int places, int cells) {
  static auto* all =
      new std::map<std::pair<int, int>, std::unique_ptr<Cells>>();
  auto& c = (*all)[{places, cells}];
  if (c) return *c;
  c = std::make_unique<Cells>();
  const Scene& scene = GetScene(places, 300);
  c->after = OptimizePoseGraph(scene.nodes, scene.constraints).value().nodes;
  std::mt19937 rng(3);
  std::uniform_int_distribution<int> place(0, places - 1);
  std::uniform_real_distribution<double> offset(-1.0, 1.0);
  for (int i = 0; i < cells; ++i) {
    const PoseGraphNode& p = scene.nodes[place(rng)];
    c->anchors.push_back(p.id);
    c->positions.push_back(p.pose.translation() +
                           Eigen::Vector2d(offset(rng), offset(rng)));
  }
  return *c;
}

void BM_CreateCorrections(benchmark::State& state) {
  const Scene& scene = GetScene(state.range(0), 300);
  const Cells& cells = GetCells(state.range(0), state.range(1));
  for (auto _ : state) {
    auto corrections = PlaceCorrections::Create(scene.nodes, cells.after);
    benchmark::DoNotOptimize(corrections);
  }
}
BENCHMARK(BM_CreateCorrections)
    ->Args({10000, 100000})
    ->Unit(benchmark::kMillisecond);

void BM_ApplyCorrections(benchmark::State& state) {
  const Scene& scene = GetScene(state.range(0), 300);
  const Cells& cells = GetCells(state.range(0), state.range(1));
  const PlaceCorrections corrections =
      PlaceCorrections::Create(scene.nodes, cells.after).value();
  std::vector<Eigen::Vector2d> positions = cells.positions;
  for (auto _ : state) {
    // Applied again and again to the same buffer: the cost does not depend
    // on the values.
    auto status =
        corrections.ApplyInPlace(cells.anchors, absl::MakeSpan(positions));
    benchmark::DoNotOptimize(status);
    benchmark::DoNotOptimize(positions.data());
  }
  state.counters["cells"] = cells.positions.size();
}
BENCHMARK(BM_ApplyCorrections)
    ->Args({10000, 100000})
    ->Unit(benchmark::kMillisecond);

void BM_ReanchorCells(benchmark::State& state) {
  const Scene& scene = GetScene(state.range(0), 300);
  const Cells& cells = GetCells(state.range(0), state.range(1));
  for (auto _ : state) {
    auto moved =
        ReanchorCells(scene.nodes, cells.after, cells.anchors, cells.positions);
    benchmark::DoNotOptimize(moved);
  }
  state.counters["cells"] = cells.positions.size();
}
BENCHMARK(BM_ReanchorCells)
    ->Args({10000, 100000})
    ->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace topomap::optimization
