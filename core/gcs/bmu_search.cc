#include "core/gcs/bmu_search.h"

#include <algorithm>
#include <limits>
#include <utility>

#include "core/gcs/prototype_store.h"

namespace topomap::gcs {
namespace {

constexpr float kInf = std::numeric_limits<float>::infinity();

// (distance, id) ordering with the lower id winning ties.
bool Better(float d, NodeId id, float best_d, NodeId best_id) {
  if (best_id.value() < 0) return true;
  return d < best_d || (d == best_d && id < best_id);
}

void Offer(float d, NodeId id, BmuMatch& m) {
  if (Better(d, id, m.best_distance2, m.best)) {
    m.second = m.best;
    m.second_distance2 = m.best_distance2;
    m.best = id;
    m.best_distance2 = d;
  } else if (Better(d, id, m.second_distance2, m.second)) {
    m.second = id;
    m.second_distance2 = d;
  }
}

}  // namespace

// Both sums run in double over eight independent lanes added up in a fixed
// order: the same bits on every build (ISO C++ mode keeps GCC from fusing
// multiply-adds), and the compiler can vectorise the lanes.
namespace {
constexpr int kLanes = 8;

double SumLanes(const double (&acc)[kLanes]) {
  double sum = 0.0;
  for (int l = 0; l < kLanes; ++l) sum += acc[l];
  return sum;
}
}  // namespace

float SquaredDistance(const float* a, const float* b, int dimension) {
  double acc[kLanes] = {};
  int j = 0;
  for (; j + kLanes <= dimension; j += kLanes) {
    for (int l = 0; l < kLanes; ++l) {
      const double d =
          static_cast<double>(a[j + l]) - static_cast<double>(b[j + l]);
      acc[l] += d * d;
    }
  }
  double sum = SumLanes(acc);
  for (; j < dimension; ++j) {
    const double d = static_cast<double>(a[j]) - static_cast<double>(b[j]);
    sum += d * d;
  }
  return static_cast<float>(sum);
}

float SquaredNorm(const float* a, int dimension) {
  double acc[kLanes] = {};
  int j = 0;
  for (; j + kLanes <= dimension; j += kLanes) {
    for (int l = 0; l < kLanes; ++l) {
      acc[l] += static_cast<double>(a[j + l]) * static_cast<double>(a[j + l]);
    }
  }
  double sum = SumLanes(acc);
  for (; j < dimension; ++j) {
    sum += static_cast<double>(a[j]) * static_cast<double>(a[j]);
  }
  return static_cast<float>(sum);
}

std::vector<BmuMatch> FindBestMatchesBatched(const DescriptorMatrix& queries,
                                             const PrototypeStore& store,
                                             int block_nodes,
                                             int block_queries) {
  const int m = static_cast<int>(queries.rows());
  std::vector<BmuMatch> out(m);
  for (int i = 0; i < m; ++i) out[i].query = i;
  const int dim = store.dimension();
  const int limit = store.slot_limit();
  if (queries.cols() != dim || store.size() == 0 || m == 0) return out;
  block_nodes = std::max(1, block_nodes);
  block_queries = std::max(1, block_queries);

  // Candidate slots by approximate key ||w||^2 - 2 x.w (||x||^2 is constant
  // per query and cannot change the ranking).
  std::vector<std::pair<float, int>> best(m, {kInf, -1});
  std::vector<std::pair<float, int>> second(m, {kInf, -1});
  const DescriptorMatrix& protos = store.matrix();
  const Eigen::VectorXf& norms = store.squared_norms();
  DescriptorMatrix tile;  // one allocation reused by every block
  for (int q0 = 0; q0 < m; q0 += block_queries) {
    const int qn = std::min(block_queries, m - q0);
    for (int s0 = 0; s0 < limit; s0 += block_nodes) {
      const int sn = std::min(block_nodes, limit - s0);
      tile.resize(qn, sn);
      tile.noalias() =
          queries.middleRows(q0, qn) * protos.middleRows(s0, sn).transpose();
      const float* norm = norms.data() + s0;
      for (int i = 0; i < qn; ++i) {
        const float* dot = tile.data() + static_cast<Eigen::Index>(i) * sn;
        auto& b = best[q0 + i];
        auto& s = second[q0 + i];
        for (int j = 0; j < sn; ++j) {
          const float key = norm[j] - 2.0f * dot[j];
          if (key < s.first) {
            if (key < b.first) {
              s = b;
              b = {key, s0 + j};
            } else {
              s = {key, s0 + j};
            }
          }
        }
      }
    }
  }
  // Free slots have +inf keys, so a candidate slot is always live.
  for (int i = 0; i < m; ++i) {
    const float* x = queries.data() + static_cast<Eigen::Index>(i) * dim;
    for (int slot : {best[i].second, second[i].second}) {
      if (slot < 0) continue;
      Offer(SquaredDistance(x, store.row(slot), dim), store.id(slot), out[i]);
    }
  }
  return out;
}

BmuMatch FindBestMatchExact(const float* query, const PrototypeStore& store) {
  BmuMatch m;
  const int dim = store.dimension();
  for (int slot = 0; slot < store.slot_limit(); ++slot) {
    if (!store.live(slot)) continue;
    Offer(SquaredDistance(query, store.row(slot), dim), store.id(slot), m);
  }
  return m;
}

}  // namespace topomap::gcs
