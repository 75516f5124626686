// Localisation of one 500-descriptor frame against maps of 1k, 10k and
// 100k cells (issue "Core II"): the batched best/second-best search plus
// the RANSAC over the votes.
//
//   build/bench/localization_bench
#include <benchmark/benchmark.h>

#include <random>

#include "core/gcs/growing_cell_structures.h"
#include "core/localization/localizer.h"

namespace topomap {
namespace {

constexpr int kDim = 128;
constexpr int kQueries = 500;

struct Scene {
  gcs::GrowingCellStructures map;
  DescriptorMatrix descriptors;
  localization::OffsetMatrix offsets;
};

// Cells with SIFT-like prototypes (whole numbers in 0..120) spread over a
// 100 m x 100 m floor in a strip of triangles; the frame sees 500 of them
// from a known pose, with descriptor noise.
Scene MakeScene(int cells) {
  std::mt19937 rng(7);
  std::uniform_int_distribution<int> value(0, 120);
  std::uniform_real_distribution<double> where(0.0, 100.0);
  gcs::GcsState state;
  state.dimension = kDim;
  for (int i = 0; i < cells; ++i) {
    gcs::Node n;
    n.id = NodeId(i);
    n.prototype = Eigen::VectorXf::NullaryExpr(
        kDim, [&] { return static_cast<float>(value(rng)); });
    n.position = {where(rng), where(rng)};
    n.win_count = 1;
    for (int j : {i - 2, i - 1, i + 1, i + 2}) {
      if (j >= 0 && j < cells) n.neighbours.push_back(NodeId(j));
    }
    state.nodes.push_back(std::move(n));
  }
  state.next_id = cells;
  gcs::GcsOptions options;
  options.dimension = kDim;
  auto map = gcs::GrowingCellStructures::FromState(options, state).value();

  const Pose2d pose{50.0, 50.0, 0.3};
  std::normal_distribution<float> noise(0.0f, 4.0f);
  DescriptorMatrix d(kQueries, kDim);
  localization::OffsetMatrix o(kQueries, 2);
  for (int k = 0; k < kQueries; ++k) {
    const gcs::Node* n = map.node(NodeId((k * 7919) % cells));
    d.row(k) = n->prototype.transpose() + Eigen::RowVectorXf::NullaryExpr(
                                              kDim, [&] { return noise(rng); });
    o.row(k) =
        (pose.rotation().transpose() * (n->position - pose.translation()))
            .transpose();
  }
  return {std::move(map), std::move(d), std::move(o)};
}

void BM_Localize(benchmark::State& state) {
  const Scene scene = MakeScene(static_cast<int>(state.range(0)));
  localization::LocalizerOptions options;
  options.max_descriptor_distance = 200.0;
  options.inlier_radius_m = 0.05;
  int supported = 0;
  for (auto _ : state) {
    auto fix = localization::Localize(scene.map, scene.descriptors,
                                      scene.offsets, std::nullopt, options);
    if (!fix.ok()) state.SkipWithError("localisation failed");
    supported = fix->supporting_matches;
  }
  state.counters["support"] = supported;
}
BENCHMARK(BM_Localize)
    ->Arg(1000)
    ->Arg(10000)
    ->Arg(100000)
    ->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace topomap
