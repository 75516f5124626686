#include "core/gcs/bmu_search.h"

#include <algorithm>
#include <cstdint>
#include <cstring>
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
// order. The bits depend only on the values and on the build: GCC's C++
// modes contract acc += d * d into a fused multiply-add where the target has
// one (-march=native here), so two builds may differ in the last bit, one
// build never does.
namespace {
constexpr int kLanes = 8;

double SumLanes(const double (&acc)[kLanes]) {
  double sum = 0.0;
  for (int l = 0; l < kLanes; ++l) sum += acc[l];
  return sum;
}

// One SquaredDistance is a chain of dimension / 8 dependent multiply-adds
// per lane, bound by their latency; kRows distances from the same `a` run
// side by side, which keeps the units busy, and convert `a` once. Every
// lane of every row sees exactly the arithmetic of the one-row case.
typedef float FloatLanes __attribute__((vector_size(kLanes * sizeof(float))));
typedef double DoubleLanes
    __attribute__((vector_size(kLanes * sizeof(double))));
constexpr int kDistanceRows = 4;

// Out-parameters rather than vector return values: those change the ABI
// between builds with and without AVX-512, which GCC warns about.
void WidenLanes(const float* p, DoubleLanes& out) {
  FloatLanes f;
  std::memcpy(&f, p, sizeof(f));
  out = __builtin_convertvector(f, DoubleLanes);
}

template <int kRows>
void DistanceKernel(const float* a, const float* const* rows, int dimension,
                    float* out) {
  DoubleLanes acc[kRows] = {};
  int j = 0;
  for (; j + kLanes <= dimension; j += kLanes) {
    DoubleLanes x;
    WidenLanes(a + j, x);
    // Unrolled, or GCC keeps acc[] in memory and chains every update
    // through a store and a load.
#pragma GCC unroll 8
    for (int r = 0; r < kRows; ++r) {
      DoubleLanes w;
      WidenLanes(rows[r] + j, w);
      const DoubleLanes d = x - w;
      acc[r] += d * d;
    }
  }
  for (int r = 0; r < kRows; ++r) {
    double sum = 0.0;
    for (int l = 0; l < kLanes; ++l) sum += acc[r][l];
    for (int t = j; t < dimension; ++t) {
      const double d =
          static_cast<double>(a[t]) - static_cast<double>(rows[r][t]);
      sum += d * d;
    }
    out[r] = static_cast<float>(sum);
  }
}

// The two lowest keys of one query, ties to the lower slot: exactly what a
// sequential scan with strict comparisons keeps (the first minimum, then the
// first minimum of the rest). Free slots have +inf keys and never enter.
struct TopTwo {
  float first_key = kInf;
  int first_slot = -1;
  float second_key = kInf;
  int second_slot = -1;

  // A finite key of any slot not offered before, in any order.
  void Merge(float key, int slot) {
    if (!(key < kInf)) return;
    if (first_slot < 0 || key < first_key ||
        (key == first_key && slot < first_slot)) {
      second_key = first_key;
      second_slot = first_slot;
      first_key = key;
      first_slot = slot;
    } else if (second_slot < 0 || key < second_key ||
               (key == second_key && slot < second_slot)) {
      second_key = key;
      second_slot = slot;
    }
  }
  // A key of a slot above every slot offered before.
  void Push(float key, int slot) {
    if (key < second_key) {
      if (key < first_key) {
        second_key = first_key;
        second_slot = first_slot;
        first_key = key;
        first_slot = slot;
      } else {
        second_key = key;
        second_slot = slot;
      }
    }
  }
};

// The scan of the distance tiles was 30% of the search when it kept the two
// best keys one element at a time, a branch per element (500 queries x 1k
// cells: 1.53 ms, 1.10 ms now, which is the GEMM's time; bench/gcs_bench); here
// kKeyLanes independent lanes each keep their own two best with branch-free
// selects (GCC vector extensions: AVX-512, AVX2 or SSE, whatever the build
// targets), and the lanes are merged at the end. Per lane the selects are the
// sequential scan's, so the merged result is the same slot pair.
constexpr int kKeyLanes = 16;
typedef float KeyVector __attribute__((vector_size(kKeyLanes * sizeof(float))));
typedef int32_t SlotVector
    __attribute__((vector_size(kKeyLanes * sizeof(int32_t))));

void LoadKeys(const float* p, KeyVector& out) {
  std::memcpy(&out, p, sizeof(out));
}

// Offers key_j = norms[j] - 2 dots[j] of slots first_slot + j, j < n (all
// above the slots `top` holds) to `top`.
void ScanKeys(const float* norms, const float* dots, int n, int first_slot,
              TopTwo& top) {
  int j = 0;
  if (n >= kKeyLanes) {
    KeyVector key1, key2;
    SlotVector slot1, slot2, slot;
    for (int l = 0; l < kKeyLanes; ++l) {
      key1[l] = key2[l] = kInf;
      slot1[l] = slot2[l] = -1;
      slot[l] = first_slot + l;
    }
    for (; j + kKeyLanes <= n; j += kKeyLanes) {
      KeyVector norm, dot;
      LoadKeys(norms + j, norm);
      LoadKeys(dots + j, dot);
      const KeyVector key = norm - 2.0f * dot;
      const SlotVector below1 = key < key1;
      const SlotVector below2 = key < key2;
      key2 = below1 ? key1 : (below2 ? key : key2);
      slot2 = below1 ? slot1 : (below2 ? slot : slot2);
      key1 = below1 ? key : key1;
      slot1 = below1 ? slot : slot1;
      slot += kKeyLanes;
    }
    // The lowest (key, slot) of the lanes' firsts is the first of the
    // block; the second is the lowest of the other lanes' firsts and that
    // lane's second (within a lane the first precedes the second).
    for (int pick = 0; pick < 2; ++pick) {
      float key = kInf;
      for (int l = 0; l < kKeyLanes; ++l) key = std::min(key, key1[l]);
      if (!(key < kInf)) break;
      int lane = -1;
      for (int l = 0; l < kKeyLanes; ++l) {
        if (key1[l] == key && (lane < 0 || slot1[l] < slot1[lane])) lane = l;
      }
      top.Merge(key, slot1[lane]);
      key1[lane] = key2[lane];
      slot1[lane] = slot2[lane];
    }
  }
  for (; j < n; ++j) top.Push(norms[j] - 2.0f * dots[j], first_slot + j);
}

}  // namespace

float SquaredDistance(const float* a, const float* b, int dimension) {
  float out;
  DistanceKernel<1>(a, &b, dimension, &out);
  return out;
}

void SquaredDistances(const float* a, const float* const* rows, int count,
                      int dimension, float* out) {
  int k = 0;
  for (; k + kDistanceRows <= count; k += kDistanceRows) {
    DistanceKernel<kDistanceRows>(a, rows + k, dimension, out + k);
  }
  for (; k < count; ++k) DistanceKernel<1>(a, rows + k, dimension, out + k);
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

namespace {

// The approximate two best of every query among rows [0, limit) of `rows`
// whose key norms[r] - 2 x.w_r is finite (free and masked rows carry +inf
// norms), by row index: one Eigen float GEMM per (query block, row block),
// reusing one tile buffer.
std::vector<TopTwo> RankRows(const DescriptorMatrix& queries,
                             const DescriptorMatrix& rows,
                             const Eigen::VectorXf& norms, int limit,
                             int block_nodes, int block_queries) {
  const int m = static_cast<int>(queries.rows());
  std::vector<TopTwo> top(m);
  block_nodes = std::max(1, block_nodes);
  block_queries = std::max(1, block_queries);
  DescriptorMatrix tile;  // one allocation reused by every block
  for (int q0 = 0; q0 < m; q0 += block_queries) {
    const int qn = std::min(block_queries, m - q0);
    for (int s0 = 0; s0 < limit; s0 += block_nodes) {
      const int sn = std::min(block_nodes, limit - s0);
      tile.resize(qn, sn);
      tile.noalias() =
          queries.middleRows(q0, qn) * rows.middleRows(s0, sn).transpose();
      for (int i = 0; i < qn; ++i) {
        ScanKeys(norms.data() + s0,
                 tile.data() + static_cast<Eigen::Index>(i) * sn, sn, s0,
                 top[q0 + i]);
      }
    }
  }
  return top;
}

// Re-scores the two candidates of each query exactly (SquaredDistance) and
// orders them by (distance, NodeId). `slot_of(index)` maps a row index of
// the ranking to its store slot.
template <typename SlotOf>
std::vector<BmuMatch> Rescore(const DescriptorMatrix& queries,
                              const PrototypeStore& store,
                              const std::vector<TopTwo>& top, SlotOf slot_of) {
  const int m = static_cast<int>(queries.rows());
  const int dim = store.dimension();
  std::vector<BmuMatch> out(m);
  for (int i = 0; i < m; ++i) {
    out[i].query = i;
    const float* x = queries.data() + static_cast<Eigen::Index>(i) * dim;
    const int index[2] = {top[i].first_slot, top[i].second_slot};
    const int count = index[1] >= 0 ? 2 : (index[0] >= 0 ? 1 : 0);
    int slots[2];
    const float* rows[2];
    float d2[2];
    for (int k = 0; k < count; ++k) {
      slots[k] = slot_of(index[k]);
      rows[k] = store.row(slots[k]);
    }
    SquaredDistances(x, rows, count, dim, d2);
    for (int k = 0; k < count; ++k) Offer(d2[k], store.id(slots[k]), out[i]);
  }
  return out;
}

std::vector<BmuMatch> NoMatches(int m) {
  std::vector<BmuMatch> out(m);
  for (int i = 0; i < m; ++i) out[i].query = i;
  return out;
}

}  // namespace

std::vector<BmuMatch> FindBestMatchesBatched(const DescriptorMatrix& queries,
                                             const PrototypeStore& store,
                                             int block_nodes, int block_queries,
                                             NodeId before) {
  const int m = static_cast<int>(queries.rows());
  const int limit = store.slot_limit();
  if (queries.cols() != store.dimension() || store.size() == 0 || m == 0) {
    return NoMatches(m);
  }
  // Candidate slots by approximate key ||w||^2 - 2 x.w (||x||^2 is constant
  // per query and cannot change the ranking).
  // Cells at or after `before` get +inf keys, as free slots have.
  Eigen::VectorXf masked;
  if (before.value() != kAnyNode.value()) {
    masked = store.squared_norms();
    for (int slot = 0; slot < limit; ++slot) {
      if (store.id(slot).value() >= before.value()) {
        masked[slot] = std::numeric_limits<float>::infinity();
      }
    }
  }
  const Eigen::VectorXf& norms =
      masked.size() > 0 ? masked : store.squared_norms();
  // Free (and masked) slots have +inf keys, so a candidate slot is always
  // live and allowed.
  return Rescore(queries, store,
                 RankRows(queries, store.matrix(), norms, limit, block_nodes,
                          block_queries),
                 [](int slot) { return slot; });
}

std::vector<BmuMatch> FindBestMatchesAmong(const DescriptorMatrix& queries,
                                           const PrototypeStore& store,
                                           std::vector<int> slots,
                                           NodeId before, int block_nodes,
                                           int block_queries) {
  const int m = static_cast<int>(queries.rows());
  const int dim = store.dimension();
  if (queries.cols() != dim || m == 0) return NoMatches(m);
  // Only live allowed slots, in NodeId order: the ranking's ties then go
  // to the lower id whatever order the caller listed them in, and the
  // gathered rows are the same wherever the cells sit in the store.
  slots.erase(std::remove_if(slots.begin(), slots.end(),
                             [&](int s) {
                               return s < 0 || s >= store.slot_limit() ||
                                      !store.live(s) ||
                                      store.id(s).value() >= before.value();
                             }),
              slots.end());
  std::sort(slots.begin(), slots.end(),
            [&](int a, int b) { return store.id(a) < store.id(b); });
  slots.erase(std::unique(slots.begin(), slots.end()), slots.end());
  const int n = static_cast<int>(slots.size());
  if (n == 0) return NoMatches(m);
  DescriptorMatrix rows(n, dim);
  Eigen::VectorXf norms(n);
  for (int k = 0; k < n; ++k) {
    rows.row(k) =
        Eigen::Map<const Eigen::RowVectorXf>(store.row(slots[k]), dim);
    norms[k] = store.squared_norms()[slots[k]];
  }
  return Rescore(queries, store,
                 RankRows(queries, rows, norms, n, block_nodes, block_queries),
                 [&](int index) { return slots[index]; });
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

BmuMatch FindBestMatchExactAmong(const float* query,
                                 const PrototypeStore& store,
                                 const std::vector<int>& slots) {
  BmuMatch m;
  const int dim = store.dimension();
  for (int slot : slots) {
    if (slot < 0 || slot >= store.slot_limit() || !store.live(slot)) continue;
    Offer(SquaredDistance(query, store.row(slot), dim), store.id(slot), m);
  }
  return m;
}

}  // namespace topomap::gcs
