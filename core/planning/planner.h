#ifndef TOPOMAP_CORE_PLANNING_PLANNER_H_
#define TOPOMAP_CORE_PLANNING_PLANNER_H_

#include <Eigen/Core>
#include <cstdint>
#include <string_view>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "core/common/ids.h"
#include "core/map/place_graph.h"

namespace topomap::planning {

// Shortest paths over the place graph, as in Botelho et al., "Self organizing
// maps for AUVs mapping", section 3: "search algorithms in graphs such as
// Dijkstra [12] or the algorithm A* [13] can be used to find a path to the
// target place", with a goal given either as a place or as a position.
//
// Dijkstra settles places in order of g(n), the cost from the start. A*
// settles them in order of f(n) = g(n) + h(n) with h(n) = |p(n) - p(goal)|,
// the straight-line distance. Edge weights are straight-line distances, so h
// is admissible and consistent (h(u) <= w(u,v) + h(v) by the triangle
// inequality): A* returns the same cost as Dijkstra and settles a subset of
// the places Dijkstra settles. Ties are broken deterministically: by f, then
// by larger g (compared to about 6 significant digits), then by smaller dense
// slot.

enum class Algorithm { kDijkstra, kAStar };

std::string_view AlgorithmName(Algorithm algorithm);

struct PlanOptions {
  // A* by default: same result as Dijkstra, fewer expansions.
  Algorithm algorithm = Algorithm::kAStar;
  // Give up with ResourceExhausted after settling this many places, to bound
  // the time of a query on a huge map. 0 (the default) means no limit.
  int64_t max_expansions = 0;

  absl::Status Validate() const;
};

// A summary of one query, whether it found a path or not.
struct PathResult {
  std::vector<PlaceId> places;             // start ... goal
  std::vector<Eigen::Vector2d> positions;  // world positions of `places`
  double cost = 0.0;                       // metres, the sum of edge weights
  int64_t nodes_expanded = 0;  // places popped from the queue and settled
  double seconds = 0.0;        // wall time of the query
  Algorithm algorithm = Algorithm::kAStar;
};

// Reuses its per-place scratch arrays and its queue across queries, so a
// query on a large graph costs what it explores, not the size of the graph
// (after the first query at that size).
//
// Threading: thread-compatible; use one Planner per thread. Plan() only reads
// the graph, so several Planners may search one graph at once as long as
// nobody mutates it.
class Planner {
 public:
  Planner() = default;

  // The cheapest path from `start` to `goal`.
  // Errors: InvalidArgument for invalid options; FailedPrecondition "map has
  // no places" for an empty graph; NotFound naming the start or the goal if
  // it is not in the graph; NotFound "no path from X to Y" if they are not
  // connected; ResourceExhausted if max_expansions is reached.
  // start == goal gives a one-place path of cost 0.
  absl::StatusOr<PathResult> Plan(const map::PlaceGraph& graph, PlaceId start,
                                  PlaceId goal, const PlanOptions& options);

  // As Plan(), to the place nearest to `goal_position`
  // (PlaceGraph::NearestPlace). InvalidArgument for a non-finite position.
  absl::StatusOr<PathResult> PlanToPosition(
      const map::PlaceGraph& graph, PlaceId start,
      const Eigen::Vector2d& goal_position, const PlanOptions& options);

 private:
  struct NodeState {
    double g;
    int32_t parent;
    // 2 * generation when reached in this query, + 1 once settled. Any other
    // value means untouched, so no O(size) reset is needed per query.
    uint32_t stamp;
  };
  // A queue entry packed into one integer whose natural order is the queue
  // order (see MakeKey in the .cc): a single branch-free comparison.
  using HeapKey = unsigned __int128;

  template <bool kAStar>
  absl::Status Search(const map::PlaceGraph& graph, int start, int goal,
                      int64_t max_expansions, int64_t* expanded);
  void PushHeap(HeapKey key);
  HeapKey PopHeap();

  std::vector<NodeState> nodes_;
  std::vector<HeapKey> heap_;
  uint32_t generation_ = 0;
};

// One-shot conveniences with a fresh Planner. Thread-safe for concurrent
// queries on an unchanging graph.
absl::StatusOr<PathResult> PlanPath(const map::PlaceGraph& graph, PlaceId start,
                                    PlaceId goal, const PlanOptions& options);
absl::StatusOr<PathResult> PlanToPosition(const map::PlaceGraph& graph,
                                          PlaceId start,
                                          const Eigen::Vector2d& goal_position,
                                          const PlanOptions& options);

}  // namespace topomap::planning

#endif  // TOPOMAP_CORE_PLANNING_PLANNER_H_
