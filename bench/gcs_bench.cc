// Best-matching-unit search and GCS training speed, single thread.
//
// BM_Bmu*: 500 queries x 128 dims against 1k / 10k / 100k cells.
//  * Batched: FindBestMatchesBatched (blocked float GEMM, Eigen).
//  * NaiveLoop: the obvious triple loop, float accumulation.
//  * NaiveEigen: one Eigen (w - x).squaredNorm() per pair (vectorised, but
//    no GEMM), a stronger baseline.
// BM_BmuCompact/cells/precision: the kernel a compact store would run
//   (docs/EVALUATION.md, "Compact cells"): prototypes held as float32 (0),
//   Eigen::half (1) or uint8 (2), widened to float block by block (2048
//   rows) and ranked by the same GEMM expansion as FindBestMatchesBatched
//   (best cell per query only); bytes_per_cell is what the rows take.
// BM_TrainStep: one Train() of a 500 x 128 frame against a 1k / 10k-cell
// network (a triangulated grid restored with FromState).
// BM_MovePositions: a loop closure's move of every cell (see below).

#include <benchmark/benchmark.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <ctime>
#include <limits>
#include <optional>
#include <random>
#include <type_traits>
#include <vector>

#include "core/gcs/bmu_search.h"
#include "core/gcs/growing_cell_structures.h"
#include "core/gcs/prototype_store.h"

namespace topomap::gcs {
namespace {

constexpr int kDim = 128;
constexpr int kQueries = 500;

DescriptorMatrix RandomDescriptors(int rows, uint32_t seed) {
  // SIFT-like magnitudes: non-negative, a few tens.
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(0.0f, 40.0f);
  DescriptorMatrix m(rows, kDim);
  for (int i = 0; i < rows; ++i) {
    for (int j = 0; j < kDim; ++j) m(i, j) = u(rng);
  }
  return m;
}

PrototypeStore MakeStore(int cells) {
  PrototypeStore store(kDim);
  const DescriptorMatrix p = RandomDescriptors(cells, 1);
  for (int i = 0; i < cells; ++i) store.Add(NodeId(i), &p(i, 0));
  return store;
}

void SetCounters(benchmark::State& state, int cells) {
  state.counters["pairs/s"] =
      benchmark::Counter(static_cast<double>(kQueries) * cells,
                         benchmark::Counter::kIsIterationInvariantRate);
}

void BM_BmuBatched(benchmark::State& state) {
  const int cells = static_cast<int>(state.range(0));
  const PrototypeStore store = MakeStore(cells);
  const DescriptorMatrix q = RandomDescriptors(kQueries, 2);
  for (auto _ : state) {
    auto m = FindBestMatchesBatched(q, store);
    benchmark::DoNotOptimize(m.data());
  }
  SetCounters(state, cells);
}

// The block-size sweep used to pick kBmuBlockNodes (10k cells).
void BM_BmuBatchedBlock(benchmark::State& state) {
  const int block = static_cast<int>(state.range(0));
  const PrototypeStore store = MakeStore(10000);
  const DescriptorMatrix q = RandomDescriptors(kQueries, 2);
  for (auto _ : state) {
    auto m = FindBestMatchesBatched(q, store, block);
    benchmark::DoNotOptimize(m.data());
  }
  SetCounters(state, 10000);
}

void BM_BmuNaiveLoop(benchmark::State& state) {
  const int cells = static_cast<int>(state.range(0));
  const PrototypeStore store = MakeStore(cells);
  const DescriptorMatrix q = RandomDescriptors(kQueries, 2);
  std::vector<int> best(kQueries);
  for (auto _ : state) {
    for (int i = 0; i < kQueries; ++i) {
      const float* x = &q(i, 0);
      float b1 = std::numeric_limits<float>::infinity(), b2 = b1;
      int s1 = -1;
      for (int s = 0; s < cells; ++s) {
        const float* w = store.row(s);
        float d = 0.0f;
        for (int j = 0; j < kDim; ++j) d += (x[j] - w[j]) * (x[j] - w[j]);
        if (d < b2) {
          if (d < b1) {
            b2 = b1;
            b1 = d;
            s1 = s;
          } else {
            b2 = d;
          }
        }
      }
      best[i] = s1;
    }
    benchmark::DoNotOptimize(best.data());
  }
  SetCounters(state, cells);
}

void BM_BmuNaiveEigen(benchmark::State& state) {
  const int cells = static_cast<int>(state.range(0));
  const PrototypeStore store = MakeStore(cells);
  const DescriptorMatrix q = RandomDescriptors(kQueries, 2);
  const DescriptorMatrix& p = store.matrix();
  std::vector<int> best(kQueries);
  for (auto _ : state) {
    for (int i = 0; i < kQueries; ++i) {
      float b1 = std::numeric_limits<float>::infinity(), b2 = b1;
      int s1 = -1;
      for (int s = 0; s < cells; ++s) {
        const float d = (p.row(s) - q.row(i)).squaredNorm();
        if (d < b2) {
          if (d < b1) {
            b2 = b1;
            b1 = d;
            s1 = s;
          } else {
            b2 = d;
          }
        }
      }
      best[i] = s1;
    }
    benchmark::DoNotOptimize(best.data());
  }
  SetCounters(state, cells);
}

// A rows x cols grid, each square split by a diagonal: every cell is in a
// triangle, degree <= 6, as a grown GCS.
GcsState GridState(int cells) {
  const int cols = 100;
  const int rows = cells / cols;
  const DescriptorMatrix p = RandomDescriptors(rows * cols, 3);
  GcsState s;
  s.dimension = kDim;
  s.next_id = rows * cols;
  const auto id = [&](int r, int c) { return NodeId(r * cols + c); };
  for (int r = 0; r < rows; ++r) {
    for (int c = 0; c < cols; ++c) {
      Node n;
      n.id = id(r, c);
      n.prototype = p.row(r * cols + c).transpose();
      n.position = {c * 0.1, r * 0.1};
      n.win_count = 1;
      n.signal_counter = 1.0 + (r * cols + c) % 7;
      // Neighbours in ascending id order.
      if (r > 0) n.neighbours.push_back(id(r - 1, c));
      if (r > 0 && c + 1 < cols) n.neighbours.push_back(id(r - 1, c + 1));
      if (c > 0) n.neighbours.push_back(id(r, c - 1));
      if (c + 1 < cols) n.neighbours.push_back(id(r, c + 1));
      if (r + 1 < rows && c > 0) n.neighbours.push_back(id(r + 1, c - 1));
      if (r + 1 < rows) n.neighbours.push_back(id(r + 1, c));
      s.nodes.push_back(std::move(n));
    }
  }
  return s;
}

void BM_TrainStep(benchmark::State& state) {
  const int cells = static_cast<int>(state.range(0));
  GcsOptions o;  // defaults: kDirect, lambda 100, kNearest
  o.dimension = kDim;
  o.deletion_interval = 250;
  auto gcs = GrowingCellStructures::FromState(o, GridState(cells));
  if (!gcs.ok()) {
    state.SkipWithError(std::string(gcs.status().message()).c_str());
    return;
  }
  std::vector<DescriptorMatrix> frames;
  for (int i = 0; i < 8; ++i)
    frames.push_back(RandomDescriptors(kQueries, 10 + i));
  const std::vector<Eigen::Vector2d> positions(kQueries, {1.0, 2.0});
  int64_t t = 0;
  for (auto _ : state) {
    auto s = gcs->Train(frames[t % frames.size()], positions, t);
    ++t;
    benchmark::DoNotOptimize(s);
  }
  state.counters["cells_end"] = gcs->size();
}

// BM_MovePositions/N/G: a loop closure's move of every cell of an N-cell
// network (GridState, 0.1 m apart, re-filed in the 1.6 m buckets of a
// camera map) by a rigid correction (0.01 rad about the origin and a
// 0.3 m shift: most cells change bucket), every move prepared as the
// solve's thread prepares them (ExportPositions, the delta, and with G = 1
// GridAfter, untimed); then MovePositions alone, timed: what
// MapState::CloseLoops holds the map's writer lock for, per sensor. G = 0
// re-files every cell in the grid under the lock (the control). move_ms is
// wall clock, move_cpu_ms the thread's CPU time (the same on an idle
// machine; on a loaded one the difference is time spent preempted).
void BM_MovePositions(benchmark::State& state) {
  const int cells = static_cast<int>(state.range(0));
  const bool prepared_grid = state.range(1) != 0;
  GcsOptions o;
  o.dimension = kDim;
  auto gcs = GrowingCellStructures::FromState(o, GridState(cells));
  if (!gcs.ok()) {
    state.SkipWithError(std::string(gcs.status().message()).c_str());
    return;
  }
  gcs->SetIndexBucket(1.6);
  const Eigen::Matrix2d r = Eigen::Rotation2Dd(0.01).toRotationMatrix();
  const Eigen::Vector2d t(0.3, -0.2);
  const auto delta = [&](const Eigen::Vector2d& x) -> Eigen::Vector2d {
    return Eigen::Vector2d(r * x + t) - x;
  };
  const auto cpu_now = [] {
    timespec ts;
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
  };
  double wall_s = 0.0, cpu_s = 0.0, worst_s = 0.0;
  int moves = 0;
  for (auto _ : state) {
    state.PauseTiming();
    std::vector<GrowingCellStructures::PositionMove> prepared =
        gcs->ExportPositions();
    for (auto& m : prepared) {
      m.delta = delta(m.from);
      m.prepared = true;
    }
    std::optional<SpatialGrid> grid;
    if (prepared_grid) {
      grid = GrowingCellStructures::GridAfter(prepared, gcs->index_bucket());
    }
    gcs->TakeChanges();  // as a checkpoint between two loop closures
    state.ResumeTiming();
    const auto w0 = std::chrono::steady_clock::now();
    const double c0 = cpu_now();
    const int fell_back = gcs->MovePositions(
        prepared,
        [&](const Node& n) { return std::optional(delta(n.position)); },
        grid ? &*grid : nullptr);
    const double c = cpu_now() - c0;
    const double w =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - w0)
            .count();
    state.PauseTiming();
    grid.reset();  // the old grid, destroyed after the lock
    state.ResumeTiming();
    benchmark::DoNotOptimize(fell_back);
    wall_s += w;
    cpu_s += c;
    worst_s = std::max(worst_s, w);
    ++moves;
  }
  state.counters["move_ms"] = 1e3 * wall_s / std::max(1, moves);
  state.counters["move_cpu_ms"] = 1e3 * cpu_s / std::max(1, moves);
  state.counters["move_max_ms"] = 1e3 * worst_s;
  state.counters["cells"] = gcs->size();
}

template <typename T>
void RunCompactSearch(benchmark::State& state, int cells) {
  using Rows =
      Eigen::Matrix<T, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  const DescriptorMatrix p = RandomDescriptors(cells, 1);
  Rows compact(cells, kDim);
  for (int i = 0; i < cells; ++i) {
    for (int j = 0; j < kDim; ++j) {
      if constexpr (std::is_same_v<T, uint8_t>) {
        compact(i, j) = static_cast<uint8_t>(std::lround(p(i, j)));
      } else {
        compact(i, j) = static_cast<T>(p(i, j));
      }
    }
  }
  Eigen::VectorXf norms(cells);
  for (int i = 0; i < cells; ++i) {
    norms[i] = compact.row(i).template cast<float>().squaredNorm();
  }
  const DescriptorMatrix q = RandomDescriptors(kQueries, 2);
  constexpr int kBlock = 2048;
  DescriptorMatrix tile(kBlock, kDim);
  Eigen::MatrixXf dots(kQueries, kBlock);
  std::vector<float> best(kQueries);
  std::vector<int> arg(kQueries);
  for (auto _ : state) {
    std::fill(best.begin(), best.end(), std::numeric_limits<float>::infinity());
    for (int start = 0; start < cells; start += kBlock) {
      const int n = std::min(kBlock, cells - start);
      tile.topRows(n) = compact.middleRows(start, n).template cast<float>();
      dots.leftCols(n).noalias() = q * tile.topRows(n).transpose();
      for (int c = 0; c < n; ++c) {
        const float wn = norms[start + c];
        for (int k = 0; k < kQueries; ++k) {
          const float d = wn - 2.0f * dots(k, c);
          if (d < best[k]) {
            best[k] = d;
            arg[k] = start + c;
          }
        }
      }
    }
    benchmark::DoNotOptimize(arg.data());
  }
  SetCounters(state, cells);
  state.counters["bytes_per_cell"] = kDim * sizeof(T);
}

void BM_BmuCompact(benchmark::State& state) {
  const int cells = static_cast<int>(state.range(0));
  switch (state.range(1)) {
    case 0:
      RunCompactSearch<float>(state, cells);
      break;
    case 1:
      RunCompactSearch<Eigen::half>(state, cells);
      break;
    default:
      RunCompactSearch<uint8_t>(state, cells);
  }
}

BENCHMARK(BM_BmuCompact)
    ->ArgsProduct({{10000, 100000}, {0, 1, 2}})
    ->Unit(benchmark::kMillisecond);
BENCHMARK(BM_BmuBatched)
    ->Arg(1000)
    ->Arg(10000)
    ->Arg(100000)
    ->Unit(benchmark::kMillisecond);
BENCHMARK(BM_BmuBatchedBlock)
    ->RangeMultiplier(2)
    ->Range(128, 8192)
    ->Unit(benchmark::kMillisecond);
BENCHMARK(BM_BmuNaiveLoop)
    ->Arg(1000)
    ->Arg(10000)
    ->Arg(100000)
    ->Unit(benchmark::kMillisecond);
BENCHMARK(BM_BmuNaiveEigen)
    ->Arg(1000)
    ->Arg(10000)
    ->Arg(100000)
    ->Unit(benchmark::kMillisecond);
BENCHMARK(BM_TrainStep)->Arg(1000)->Arg(10000)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_MovePositions)
    ->ArgsProduct({{100000, 1000000}, {0, 1}})
    ->Iterations(5)
    ->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace topomap::gcs
