#include "core/planning/planner.h"

#include <algorithm>
#include <bit>
#include <chrono>
#include <cmath>

#include "absl/strings/str_cat.h"

namespace topomap::planning {
namespace {

// A 4-ary heap: half the depth of a binary heap and its four children share
// a cache line or two, which pays off on million-place queues.
constexpr size_t kArity = 4;

// The queue order: by f, then larger g (deeper first, so A* reaches the goal
// among equal-f places without detours), then smaller slot, so ties never
// depend on insertion order. Packed as bits(f) | ~high32(bits(g)) | slot:
// the bit patterns of non-negative doubles order like their values, so one
// 128-bit compare (cmp + sbb, no branch) orders entries. A three-way compare
// of separate fields made the child scan of a pop a chain of mispredicted
// branches and measured 1.5-2x slower than Boost's heap.
using Key = unsigned __int128;

inline Key MakeKey(double f, double g, int32_t slot) {
  const uint64_t fb = std::bit_cast<uint64_t>(f);
  const uint64_t gb = std::bit_cast<uint64_t>(g);
  const uint64_t lo = (~(gb >> 32) << 32) | static_cast<uint32_t>(slot);
  return (static_cast<Key>(fb) << 64) | lo;
}

inline int32_t SlotOfKey(Key k) {
  return static_cast<int32_t>(static_cast<uint32_t>(k));
}

}  // namespace

std::string_view AlgorithmName(Algorithm algorithm) {
  switch (algorithm) {
    case Algorithm::kDijkstra:
      return "Dijkstra";
    case Algorithm::kAStar:
      return "A*";
  }
  return "unknown";
}

absl::Status PlanOptions::Validate() const {
  if (algorithm != Algorithm::kDijkstra && algorithm != Algorithm::kAStar) {
    return absl::InvalidArgumentError("unknown planning algorithm");
  }
  if (max_expansions < 0) {
    return absl::InvalidArgumentError(absl::StrCat(
        "max_expansions must be >= 0 (0 = no limit), got ", max_expansions));
  }
  return absl::OkStatus();
}

void Planner::PushHeap(HeapKey key) {
  size_t i = heap_.size();
  heap_.push_back(key);
  while (i > 0) {
    const size_t p = (i - 1) / kArity;
    if (!(key < heap_[p])) break;
    heap_[i] = heap_[p];
    i = p;
  }
  heap_[i] = key;
}

Planner::HeapKey Planner::PopHeap() {
  const HeapKey top = heap_.front();
  const HeapKey last = heap_.back();
  heap_.pop_back();
  const size_t n = heap_.size();
  if (n == 0) return top;
  size_t i = 0;
  for (;;) {
    const size_t c0 = i * kArity + 1;
    if (c0 >= n) break;
    size_t best = c0;
    HeapKey best_key = heap_[c0];
    const size_t c_end = std::min(c0 + kArity, n);
    for (size_t c = c0 + 1; c < c_end; ++c) {
      const HeapKey k = heap_[c];
      const bool less = k < best_key;
      best = less ? c : best;
      best_key = less ? k : best_key;
    }
    if (!(best_key < last)) break;
    heap_[i] = best_key;
    i = best;
  }
  heap_[i] = last;
  return top;
}

template <bool kAStar>
absl::Status Planner::Search(const map::PlaceGraph& graph, int start, int goal,
                             int64_t max_expansions, int64_t* expanded) {
  const map::PlaceGraph::Csr& csr = graph.csr();
  const Eigen::Vector2d* pos = graph.positions().data();
  const Eigen::Vector2d goal_pos = pos[goal];
  const int32_t* offsets = csr.offsets.data();
  const int32_t* targets = csr.targets.data();
  const double* weights = csr.weights.data();
  const uint32_t open = 2 * generation_, closed = open + 1;
  // The same expression as PlaceGraph's edge weights (see AddEdge).
  auto h = [&](int s) { return kAStar ? (pos[s] - goal_pos).norm() : 0.0; };

  heap_.clear();
  nodes_[start] = {0.0, -1, open};
  PushHeap(MakeKey(h(start), 0.0, start));
  int64_t count = 0;
  while (!heap_.empty()) {
    const int32_t top = SlotOfKey(PopHeap());
    NodeState& u = nodes_[top];
    // Lazy deletion: a place is queued once per improvement; only its first
    // (cheapest) pop counts.
    if (u.stamp == closed) continue;
    u.stamp = closed;
    ++count;
    if (top == goal) {
      *expanded = count;
      return absl::OkStatus();
    }
    if (max_expansions > 0 && count >= max_expansions) {
      *expanded = count;
      return absl::ResourceExhaustedError(absl::StrCat(
          "gave up after ", count, " expansions (max_expansions)"));
    }
    const double gu = u.g;
    for (int32_t k = offsets[top]; k < offsets[top + 1]; ++k) {
      const int32_t t = targets[k];
      NodeState& v = nodes_[t];
      const double gv = gu + weights[k];
      if (v.stamp == closed) continue;
      if (v.stamp != open || gv < v.g) {
        v = {gv, top, open};
        PushHeap(MakeKey(gv + h(t), gv, t));
      }
    }
  }
  *expanded = count;
  return absl::NotFoundError("");  // the caller names the places
}

absl::StatusOr<PathResult> Planner::Plan(const map::PlaceGraph& graph,
                                         PlaceId start, PlaceId goal,
                                         const PlanOptions& options) {
  const auto t0 = std::chrono::steady_clock::now();
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  if (graph.empty()) return absl::FailedPreconditionError("map has no places");
  const int s = graph.SlotOf(start);
  if (s < 0) {
    return absl::NotFoundError(
        absl::StrCat("start place ", start.value(), " not found"));
  }
  const int g = graph.SlotOf(goal);
  if (g < 0) {
    return absl::NotFoundError(
        absl::StrCat("goal place ", goal.value(), " not found"));
  }

  const size_t n = static_cast<size_t>(graph.size());
  if (nodes_.size() < n) nodes_.resize(n, NodeState{0.0, -1, 0});
  // Stamps of older generations must never look current: on wrap-around,
  // wipe them once.
  if (++generation_ >= (1u << 31)) {
    std::fill(nodes_.begin(), nodes_.end(), NodeState{0.0, -1, 0});
    generation_ = 1;
  }

  PathResult result;
  result.algorithm = options.algorithm;
  const absl::Status found =
      options.algorithm == Algorithm::kAStar
          ? Search<true>(graph, s, g, options.max_expansions,
                         &result.nodes_expanded)
          : Search<false>(graph, s, g, options.max_expansions,
                          &result.nodes_expanded);
  if (absl::IsNotFound(found)) {
    return absl::NotFoundError(
        absl::StrCat("no path from ", start.value(), " to ", goal.value()));
  }
  if (!found.ok()) return found;

  for (int v = g; v >= 0; v = nodes_[v].parent) {
    result.places.push_back(graph.IdAt(v));
    result.positions.push_back(graph.PositionAt(v));
  }
  std::reverse(result.places.begin(), result.places.end());
  std::reverse(result.positions.begin(), result.positions.end());
  result.cost = nodes_[g].g;
  result.seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0)
          .count();
  return result;
}

absl::StatusOr<PathResult> Planner::PlanToPosition(
    const map::PlaceGraph& graph, PlaceId start,
    const Eigen::Vector2d& goal_position, const PlanOptions& options) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  if (graph.empty()) return absl::FailedPreconditionError("map has no places");
  absl::StatusOr<PlaceId> goal = graph.NearestPlace(goal_position);
  if (!goal.ok()) return goal.status();
  return Plan(graph, start, *goal, options);
}

absl::StatusOr<PathResult> PlanPath(const map::PlaceGraph& graph, PlaceId start,
                                    PlaceId goal, const PlanOptions& options) {
  Planner planner;
  return planner.Plan(graph, start, goal, options);
}

absl::StatusOr<PathResult> PlanToPosition(const map::PlaceGraph& graph,
                                          PlaceId start,
                                          const Eigen::Vector2d& goal_position,
                                          const PlanOptions& options) {
  Planner planner;
  return planner.PlanToPosition(graph, start, goal_position, options);
}

}  // namespace topomap::planning
