// Dijkstra and A* on the place graph against the Boost Graph Library's
// dijkstra_shortest_paths, on the same jittered-grid graphs and queries.
//
//   build-planning/bench/planning_bench --benchmark_min_time=1
//
// Graphs: an n x n grid of places 1 m apart, each jittered by up to 0.3 m,
// joined to its right and lower neighbours and, with probability 1/2, to each
// of its two lower diagonal neighbours (mean degree 6), like overlapping
// lawn-mower survey tracks with revisits. Edge weights are Euclidean. One
// extra isolated place lets a query run Dijkstra to completion (no path).
// n = 100 gives 10k places, n = 1000 gives 1M. Graphs are built once per
// size, outside the timed loops.

#include <benchmark/benchmark.h>

#include <boost/graph/adjacency_list.hpp>
#include <boost/graph/compressed_sparse_row_graph.hpp>
#include <boost/graph/dijkstra_shortest_paths.hpp>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <memory>
#include <random>
#include <utility>
#include <vector>

#include "core/map/place_graph.h"
#include "core/planning/planner.h"

namespace topomap::planning {
namespace {

using BoostList =
    boost::adjacency_list<boost::vecS, boost::vecS, boost::undirectedS,
                          boost::no_property,
                          boost::property<boost::edge_weight_t, double>>;
struct CsrWeight {
  double weight;
};
using BoostCsr =
    boost::compressed_sparse_row_graph<boost::directedS, boost::no_property,
                                       CsrWeight>;

struct Fixture {
  int n = 0;
  map::PlaceGraph graph;
  std::unique_ptr<BoostList> list;
  std::unique_ptr<BoostCsr> csr;
  // Dense slot == place id - 1 == Boost vertex, by construction.
  int corner = 0, opposite = 0, isolated = 0, near = 0;
};

Fixture& GetFixture(int n) {
  static auto* fixtures = new std::map<int, std::unique_ptr<Fixture>>();
  auto& f = (*fixtures)[n];
  if (f) return *f;
  f = std::make_unique<Fixture>();
  f->n = n;
  std::mt19937 rng(1234);
  std::uniform_real_distribution<double> jitter(-0.3, 0.3);
  std::bernoulli_distribution coin(0.5);
  const VehicleId auv("auv");
  for (int y = 0; y < n; ++y) {
    for (int x = 0; x < n; ++x) {
      f->graph.AddPlace({x + jitter(rng), y + jitter(rng), 0.0}, auv,
                        y * n + x);
    }
  }
  f->graph.AddPlace({-1000.0, -1000.0, 0.0}, auv, 0);  // isolated
  std::vector<std::pair<int, int>> edges;
  auto slot = [n](int x, int y) { return y * n + x; };
  for (int y = 0; y < n; ++y) {
    for (int x = 0; x < n; ++x) {
      if (x + 1 < n) edges.push_back({slot(x, y), slot(x + 1, y)});
      if (y + 1 < n) edges.push_back({slot(x, y), slot(x, y + 1)});
      if (x + 1 < n && y + 1 < n && coin(rng)) {
        edges.push_back({slot(x, y), slot(x + 1, y + 1)});
      }
      if (x > 0 && y + 1 < n && coin(rng)) {
        edges.push_back({slot(x, y), slot(x - 1, y + 1)});
      }
    }
  }
  std::vector<double> weights;
  std::vector<std::pair<int, int>> arcs;
  std::vector<CsrWeight> arc_weights;
  for (auto [a, b] : edges) {
    if (!f->graph
             .AddEdge(PlaceId(a + 1), PlaceId(b + 1), map::EdgeKind::kOdometry)
             .ok()) {
      std::abort();
    }
    const double w = (f->graph.PositionAt(a) - f->graph.PositionAt(b)).norm();
    weights.push_back(w);
    arcs.push_back({a, b});
    arcs.push_back({b, a});
    arc_weights.push_back({w});
    arc_weights.push_back({w});
  }
  const int vertices = n * n + 1;
  f->list = std::make_unique<BoostList>(edges.begin(), edges.end(),
                                        weights.begin(), vertices);
  f->csr =
      std::make_unique<BoostCsr>(boost::edges_are_unsorted, arcs.begin(),
                                 arcs.end(), arc_weights.begin(), vertices);
  f->corner = slot(0, 0);
  f->opposite = slot(n - 1, n - 1);
  f->isolated = n * n;
  f->near = slot(std::min(n - 1, 30), std::min(n - 1, 20));
  f->graph.csr();  // build the snapshot outside the timed loops
  return *f;
}

struct GoalReached {};
struct StopAtGoal : boost::default_dijkstra_visitor {
  explicit StopAtGoal(size_t goal) : goal(goal) {}
  template <typename Graph>
  void examine_vertex(size_t u, const Graph&) const {
    if (u == goal) throw GoalReached{};
  }
  size_t goal;
};

// Runs Boost's Dijkstra from `start`; if `goal` >= 0 it stops when the goal
// is popped. Returns the distance to `goal` (or to the opposite corner).
template <typename Graph, typename WeightMap>
double BoostDijkstra(const Graph& g, WeightMap weight, int start, int goal,
                     std::vector<size_t>& pred, std::vector<double>& dist,
                     int report) {
  auto params = boost::weight_map(weight)
                    .predecessor_map(boost::make_iterator_property_map(
                        pred.begin(), get(boost::vertex_index, g)))
                    .distance_map(boost::make_iterator_property_map(
                        dist.begin(), get(boost::vertex_index, g)));
  if (goal >= 0) {
    try {
      boost::dijkstra_shortest_paths(g, start,
                                     params.visitor(StopAtGoal(goal)));
    } catch (const GoalReached&) {
    }
  } else {
    boost::dijkstra_shortest_paths(g, start, params);
  }
  return dist[report];
}

enum class Query { kFarStop, kNearStop, kFull };

void Describe(benchmark::State& state, const Fixture& f, double cost) {
  state.counters["places"] = f.graph.size();
  state.counters["cost_m"] = cost;
}

void BM_Ours(benchmark::State& state, Algorithm algorithm, Query query,
             bool reuse) {
  Fixture& f = GetFixture(state.range(0));
  const int goal = query == Query::kFarStop    ? f.opposite
                   : query == Query::kNearStop ? f.near
                                               : f.isolated;
  PlanOptions options;
  options.algorithm = algorithm;
  Planner planner;
  int64_t expanded = 0;
  double cost = 0;
  for (auto _ : state) {
    absl::StatusOr<PathResult> r =
        reuse ? planner.Plan(f.graph, PlaceId(f.corner + 1), PlaceId(goal + 1),
                             options)
              : PlanPath(f.graph, PlaceId(f.corner + 1), PlaceId(goal + 1),
                         options);
    if (query == Query::kFull) {
      if (!absl::IsNotFound(r.status())) state.SkipWithError("expected none");
    } else if (!r.ok()) {
      state.SkipWithError(std::string(r.status().message()).c_str());
      break;
    } else {
      expanded = r->nodes_expanded;
      cost = r->cost;
    }
    benchmark::DoNotOptimize(r);
  }
  Describe(state, f, cost);
  // A run to completion has no result (no path), hence no count.
  if (query != Query::kFull) {
    state.counters["expanded"] = static_cast<double>(expanded);
  }
}

void BM_Boost(benchmark::State& state, bool use_csr, Query query) {
  Fixture& f = GetFixture(state.range(0));
  const int goal = query == Query::kFarStop    ? f.opposite
                   : query == Query::kNearStop ? f.near
                                               : -1;
  const int report = goal >= 0 ? goal : f.opposite;
  std::vector<size_t> pred(f.graph.size());
  std::vector<double> dist(f.graph.size());
  double cost = 0;
  for (auto _ : state) {
    cost = use_csr ? BoostDijkstra(*f.csr, get(&CsrWeight::weight, *f.csr),
                                   f.corner, goal, pred, dist, report)
                   : BoostDijkstra(*f.list, get(boost::edge_weight, *f.list),
                                   f.corner, goal, pred, dist, report);
    benchmark::DoNotOptimize(dist.data());
  }
  Describe(state, f, cost);
}

#define TOPOMAP_SIZES Arg(100)->Arg(1000)->Unit(benchmark::kMillisecond)

// Both stop when the goal is settled (the far corner: most of the graph).
BENCHMARK_CAPTURE(BM_Ours, Dijkstra_FarStop, Algorithm::kDijkstra,
                  Query::kFarStop, true)
    ->TOPOMAP_SIZES;
BENCHMARK_CAPTURE(BM_Ours, AStar_FarStop, Algorithm::kAStar, Query::kFarStop,
                  true)
    ->TOPOMAP_SIZES;
BENCHMARK_CAPTURE(BM_Boost, AdjList_Dijkstra_FarStop, false, Query::kFarStop)
    ->TOPOMAP_SIZES;
BENCHMARK_CAPTURE(BM_Boost, Csr_Dijkstra_FarStop, true, Query::kFarStop)
    ->TOPOMAP_SIZES;
// Both run to completion (ours: the goal is the unreachable isolated place).
BENCHMARK_CAPTURE(BM_Ours, Dijkstra_Full, Algorithm::kDijkstra, Query::kFull,
                  true)
    ->TOPOMAP_SIZES;
BENCHMARK_CAPTURE(BM_Boost, AdjList_Dijkstra_Full, false, Query::kFull)
    ->TOPOMAP_SIZES;
BENCHMARK_CAPTURE(BM_Boost, Csr_Dijkstra_Full, true, Query::kFull)
    ->TOPOMAP_SIZES;
// A short query (about 36 m): scratch reuse vs a fresh planner vs Boost,
// whose initialisation is O(places) whatever the query.
BENCHMARK_CAPTURE(BM_Ours, Dijkstra_NearStop, Algorithm::kDijkstra,
                  Query::kNearStop, true)
    ->TOPOMAP_SIZES;
BENCHMARK_CAPTURE(BM_Ours, AStar_NearStop, Algorithm::kAStar, Query::kNearStop,
                  true)
    ->TOPOMAP_SIZES;
BENCHMARK_CAPTURE(BM_Ours, AStar_NearStop_FreshPlanner, Algorithm::kAStar,
                  Query::kNearStop, false)
    ->TOPOMAP_SIZES;
BENCHMARK_CAPTURE(BM_Boost, Csr_Dijkstra_NearStop, true, Query::kNearStop)
    ->TOPOMAP_SIZES;

// NearestPlace (uniform grid hash) against a linear scan.
void BM_NearestPlace(benchmark::State& state, bool brute) {
  Fixture& f = GetFixture(state.range(0));
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-2.0, f.n + 2.0);
  std::vector<Eigen::Vector2d> queries(1024);
  for (auto& q : queries) q = {u(rng), u(rng)};
  size_t i = 0;
  for (auto _ : state) {
    const Eigen::Vector2d& q = queries[i++ & 1023];
    if (brute) {
      int best = 0;
      double best_d2 = 1e300;
      for (int s = 0; s < f.graph.size(); ++s) {
        const double d2 = (f.graph.PositionAt(s) - q).squaredNorm();
        if (d2 < best_d2) best_d2 = d2, best = s;
      }
      benchmark::DoNotOptimize(best);
    } else {
      benchmark::DoNotOptimize(f.graph.NearestPlace(q));
    }
  }
}
BENCHMARK_CAPTURE(BM_NearestPlace, Grid, false)->Arg(100)->Arg(1000);
BENCHMARK_CAPTURE(BM_NearestPlace, BruteForce, true)->Arg(100)->Arg(1000);

// Cost of rebuilding the CSR snapshot after a change (paid once by the first
// query after any mutation).
void BM_CsrRebuild(benchmark::State& state) {
  Fixture& f = GetFixture(state.range(0));
  for (auto _ : state) {
    state.PauseTiming();
    // Adding and removing a scratch place (in the last slot) leaves the graph
    // as it was but the snapshot stale.
    const PlaceId scratch = f.graph.AddPlace({0.0, 0.0, 0.0}, VehicleId(""), 0);
    if (!f.graph.RemovePlace(scratch).ok()) std::abort();
    state.ResumeTiming();
    benchmark::DoNotOptimize(&f.graph.csr());
  }
  state.counters["places"] = f.graph.size();
}
BENCHMARK(BM_CsrRebuild)->TOPOMAP_SIZES;

}  // namespace
}  // namespace topomap::planning
