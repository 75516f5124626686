// Localisation of one 500-descriptor frame against maps of 1k, 10k and
// 100k cells (issue "Core II"): the batched best/second-best search plus
// the RANSAC over the votes.
//
//   build/bench/localization_bench
#include <benchmark/benchmark.h>

#include <cmath>
#include <random>
#include <vector>

#include "core/gcs/growing_cell_structures.h"
#include "core/gcs/prototype_rounding.h"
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

// Compact cells (docs/EVALUATION.md, "Compact cells"): the same map with
// its prototypes rounded to float32 (0), float16 (1) or uint8 (2), 10
// frames of 500 descriptors from 10 poses (the descriptors float32, from
// the unrounded prototypes plus noise). Prototypes are SIFT-like: |N(0,1)|
// per component, L2-normalised * 512, not whole numbers. Counters:
// `localised` (fraction of the 10 frames with a fix within 5 cm and 0.01
// rad), `error_mm` (mean position error of those), `bytes_per_cell` (the
// prototype at that precision).
struct CompactScene {
  gcs::GrowingCellStructures map;
  std::vector<DescriptorMatrix> descriptors;
  std::vector<localization::OffsetMatrix> offsets;
  std::vector<Pose2d> poses;
};

CompactScene MakeCompactScene(int cells, gcs::PrototypePrecision precision) {
  std::mt19937 rng(11);
  std::normal_distribution<float> gauss(0.0f, 1.0f);
  std::uniform_real_distribution<double> where(0.0, 100.0);
  gcs::GcsState state;
  state.dimension = kDim;
  std::vector<Eigen::VectorXf> exact;
  for (int i = 0; i < cells; ++i) {
    Eigen::VectorXf w = Eigen::VectorXf::NullaryExpr(
        kDim, [&] { return std::fabs(gauss(rng)); });
    w *= 512.0f / w.norm();
    exact.push_back(w);
    gcs::Node n;
    n.id = NodeId(i);
    n.prototype = w;
    gcs::RoundPrototype(precision, gcs::PrototypeRounding::kNearest, 0,
                        n.prototype.data(), kDim);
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
  options.precision = precision;
  auto map = gcs::GrowingCellStructures::FromState(options, state).value();
  CompactScene scene{std::move(map), {}, {}, {}};
  std::normal_distribution<float> noise(0.0f, 4.0f);
  for (int f = 0; f < 10; ++f) {
    const Pose2d pose{20.0 + 6.0 * f, 30.0 + 4.0 * f, -1.0 + 0.2 * f};
    DescriptorMatrix d(kQueries, kDim);
    localization::OffsetMatrix o(kQueries, 2);
    for (int k = 0; k < kQueries; ++k) {
      const int cell = (k * 7919 + f * 104729) % cells;
      d.row(k) =
          exact[cell].transpose() +
          Eigen::RowVectorXf::NullaryExpr(kDim, [&] { return noise(rng); });
      o.row(k) = (pose.rotation().transpose() *
                  (scene.map.node(NodeId(cell))->position - pose.translation()))
                     .transpose();
    }
    scene.descriptors.push_back(std::move(d));
    scene.offsets.push_back(std::move(o));
    scene.poses.push_back(pose);
  }
  return scene;
}

void BM_LocalizeCompact(benchmark::State& state) {
  const auto precision = static_cast<gcs::PrototypePrecision>(state.range(1));
  const CompactScene scene =
      MakeCompactScene(static_cast<int>(state.range(0)), precision);
  localization::LocalizerOptions options;
  options.max_descriptor_distance = 200.0;
  options.inlier_radius_m = 0.05;
  int localised = 0;
  double error_m = 0.0;
  for (size_t f = 0; f < scene.poses.size(); ++f) {
    auto fix = localization::Localize(scene.map, scene.descriptors[f],
                                      scene.offsets[f], std::nullopt, options);
    if (!fix.ok()) continue;
    const double e =
        (fix->pose.translation() - scene.poses[f].translation()).norm();
    const double h =
        std::remainder(fix->pose.heading - scene.poses[f].heading, 2.0 * M_PI);
    if (e < 0.05 && std::fabs(h) < 0.01) {
      ++localised;
      error_m += e;
    }
  }
  size_t f = 0;
  for (auto _ : state) {
    auto fix = localization::Localize(scene.map, scene.descriptors[f],
                                      scene.offsets[f], std::nullopt, options);
    benchmark::DoNotOptimize(fix);
    f = (f + 1) % scene.poses.size();
  }
  state.counters["localised"] =
      static_cast<double>(localised) / scene.poses.size();
  state.counters["error_mm"] = localised ? 1000.0 * error_m / localised : -1.0;
  state.counters["bytes_per_cell"] = kDim * gcs::BytesPerComponent(precision);
}
BENCHMARK(BM_LocalizeCompact)
    ->ArgsProduct({{10000, 100000}, {0, 1, 2}})
    ->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace topomap
