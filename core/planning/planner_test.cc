#include "core/planning/planner.h"

#include <cmath>
#include <limits>
#include <map>
#include <random>
#include <utility>
#include <vector>

#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace topomap::planning {
namespace {

using map::EdgeKind;
using map::PlaceGraph;
using ::testing::HasSubstr;

const VehicleId kAuv("auv1");
constexpr double kInf = std::numeric_limits<double>::infinity();

PlanOptions With(Algorithm a) {
  PlanOptions o;
  o.algorithm = a;
  return o;
}

// Places uniform in a square, an edge between every pair closer than
// `radius`. Small radii give disconnected graphs.
PlaceGraph RandomGeometricGraph(int n, double side, double radius,
                                std::mt19937& rng) {
  PlaceGraph g;
  std::uniform_real_distribution<double> u(0.0, side);
  for (int i = 0; i < n; ++i) g.AddPlace({u(rng), u(rng), 0.0}, kAuv, i);
  for (int i = 1; i <= n; ++i) {
    for (int j = i + 1; j <= n; ++j) {
      const double d = (g.place(PlaceId(i))->pose.translation() -
                        g.place(PlaceId(j))->pose.translation())
                           .norm();
      if (d < radius) {
        EXPECT_TRUE(
            g.AddEdge(PlaceId(i), PlaceId(j), EdgeKind::kOdometry).ok());
      }
    }
  }
  return g;
}

// All-pairs shortest path costs by Floyd-Warshall, indexed by dense slot.
std::vector<std::vector<double>> FloydWarshall(const PlaceGraph& g) {
  const int n = g.size();
  std::vector<std::vector<double>> d(n, std::vector<double>(n, kInf));
  for (int i = 0; i < n; ++i) d[i][i] = 0.0;
  for (const map::PlaceEdge& e : g.edges()) {
    const int a = g.SlotOf(e.a), b = g.SlotOf(e.b);
    d[a][b] = d[b][a] = std::min(d[a][b], e.weight);
  }
  for (int k = 0; k < n; ++k) {
    for (int i = 0; i < n; ++i) {
      if (d[i][k] == kInf) continue;
      for (int j = 0; j < n; ++j) {
        d[i][j] = std::min(d[i][j], d[i][k] + d[k][j]);
      }
    }
  }
  return d;
}

// The path must start and end right, follow real edges whose weights add up
// to the reported cost, and carry the places' positions.
void ExpectRealPath(const PlaceGraph& g, const PathResult& r, PlaceId start,
                    PlaceId goal) {
  ASSERT_FALSE(r.places.empty());
  EXPECT_EQ(r.places.front(), start);
  EXPECT_EQ(r.places.back(), goal);
  ASSERT_EQ(r.positions.size(), r.places.size());
  std::map<std::pair<int64_t, int64_t>, double> weight;
  for (const map::PlaceEdge& e : g.edges()) {
    weight[{e.a.value(), e.b.value()}] = e.weight;
    weight[{e.b.value(), e.a.value()}] = e.weight;
  }
  double sum = 0.0;
  for (size_t i = 0; i < r.places.size(); ++i) {
    EXPECT_EQ(r.positions[i], g.place(r.places[i])->pose.translation());
    if (i == 0) continue;
    auto it = weight.find({r.places[i - 1].value(), r.places[i].value()});
    ASSERT_NE(it, weight.end())
        << "no edge " << r.places[i - 1] << "-" << r.places[i];
    sum += it->second;
  }
  EXPECT_NEAR(sum, r.cost, 1e-9 * std::max(1.0, r.cost));
}

TEST(PlannerTest, MatchesFloydWarshallOnRandomGeometricGraphs) {
  std::mt19937 rng(7);
  std::uniform_int_distribution<int> size(2, 60);
  std::uniform_real_distribution<double> radius(1.0, 4.0);
  Planner planner;  // reused across graphs of different sizes on purpose
  int found = 0, unreachable = 0, strictly_fewer = 0;
  for (int graph = 0; graph < 150; ++graph) {
    PlaceGraph g = RandomGeometricGraph(size(rng), 10.0, radius(rng), rng);
    // Some graphs also lose places, so ids are no longer dense slots.
    if (graph % 3 == 0) {
      std::uniform_int_distribution<int64_t> pick(1, g.size());
      for (int i = 0; i < 3 && g.size() > 2; ++i) {
        g.RemovePlace(PlaceId(pick(rng))).IgnoreError();
      }
    }
    const std::vector<std::vector<double>> d = FloydWarshall(g);
    std::uniform_int_distribution<int> slot(0, g.size() - 1);
    for (int q = 0; q < 20; ++q) {
      const int s = slot(rng), t = slot(rng);
      const PlaceId start = g.IdAt(s), goal = g.IdAt(t);
      absl::StatusOr<PathResult> dij =
          planner.Plan(g, start, goal, With(Algorithm::kDijkstra));
      absl::StatusOr<PathResult> astar =
          planner.Plan(g, start, goal, With(Algorithm::kAStar));
      absl::StatusOr<PathResult> fresh =
          PlanPath(g, start, goal, With(Algorithm::kAStar));
      if (d[s][t] == kInf) {
        ++unreachable;
        for (const auto* r : {&dij, &astar, &fresh}) {
          EXPECT_EQ(r->status().code(), absl::StatusCode::kNotFound);
          EXPECT_THAT(
              r->status().message(),
              HasSubstr("no path from " + std::to_string(start.value()) +
                        " to " + std::to_string(goal.value())));
        }
        continue;
      }
      ++found;
      ASSERT_TRUE(dij.ok()) << dij.status();
      ASSERT_TRUE(astar.ok()) << astar.status();
      ASSERT_TRUE(fresh.ok()) << fresh.status();
      const double tol = 1e-9 * std::max(1.0, d[s][t]);
      EXPECT_NEAR(dij->cost, d[s][t], tol);
      EXPECT_NEAR(astar->cost, d[s][t], tol);
      EXPECT_EQ(fresh->places, astar->places);
      EXPECT_EQ(fresh->nodes_expanded, astar->nodes_expanded);
      ExpectRealPath(g, *dij, start, goal);
      ExpectRealPath(g, *astar, start, goal);
      EXPECT_EQ(dij->algorithm, Algorithm::kDijkstra);
      EXPECT_EQ(astar->algorithm, Algorithm::kAStar);
      // Every place on the path was settled on the way.
      EXPECT_GE(astar->nodes_expanded,
                static_cast<int64_t>(astar->places.size()));
      EXPECT_LE(astar->nodes_expanded, dij->nodes_expanded)
          << "graph " << graph << " " << start << "->" << goal;
      EXPECT_GE(dij->seconds, 0.0);
      if (astar->nodes_expanded < dij->nodes_expanded) ++strictly_fewer;
    }
  }
  // The random family must actually exercise both outcomes and give A* room
  // to save work; otherwise the assertions above prove little.
  EXPECT_GT(found, 500);
  EXPECT_GT(unreachable, 100);
  EXPECT_GT(strictly_fewer, 100);
}

TEST(PlannerTest, ErrorStatuses) {
  PlaceGraph g;
  for (Algorithm a : {Algorithm::kDijkstra, Algorithm::kAStar}) {
    absl::StatusOr<PathResult> r = PlanPath(g, PlaceId(1), PlaceId(2), With(a));
    EXPECT_EQ(r.status().code(), absl::StatusCode::kFailedPrecondition);
    EXPECT_THAT(r.status().message(), HasSubstr("map has no places"));
    EXPECT_EQ(PlanToPosition(g, PlaceId(1), {0, 0}, With(a)).status().code(),
              absl::StatusCode::kFailedPrecondition);
  }
  const PlaceId a = g.AddPlace({0, 0, 0}, kAuv, 0);
  const PlaceId b = g.AddPlace({1, 0, 0}, kAuv, 1);
  const PlaceId c = g.AddPlace({2, 0, 0}, kAuv, 2);
  ASSERT_TRUE(g.AddEdge(a, b, EdgeKind::kOdometry).ok());
  ASSERT_TRUE(g.AddEdge(b, c, EdgeKind::kOdometry).ok());

  absl::StatusOr<PathResult> r = PlanPath(g, PlaceId(9), a, {});
  EXPECT_EQ(r.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(r.status().message(), HasSubstr("start place 9"));
  r = PlanPath(g, a, PlaceId(8), {});
  EXPECT_EQ(r.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(r.status().message(), HasSubstr("goal place 8"));

  // A removed place is unknown, and removing b disconnects a from c.
  ASSERT_TRUE(g.RemovePlace(b).ok());
  r = PlanPath(g, a, b, {});
  EXPECT_EQ(r.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(r.status().message(), HasSubstr("goal place 2"));
  r = PlanPath(g, a, c, {});
  EXPECT_EQ(r.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(r.status().message(), HasSubstr("no path from 1 to 3"));

  PlanOptions bad;
  bad.max_expansions = -1;
  EXPECT_EQ(PlanPath(g, a, c, bad).status().code(),
            absl::StatusCode::kInvalidArgument);
  bad.max_expansions = 0;
  bad.algorithm = static_cast<Algorithm>(42);
  EXPECT_EQ(bad.Validate().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(PlanToPosition(g, a, {std::nan(""), 0}, {}).status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST(PlannerTest, StartEqualsGoalIsOnePlaceOfZeroCost) {
  PlaceGraph g;
  const PlaceId a = g.AddPlace({3, 4, 0}, kAuv, 0);  // isolated
  for (Algorithm alg : {Algorithm::kDijkstra, Algorithm::kAStar}) {
    absl::StatusOr<PathResult> r = PlanPath(g, a, a, With(alg));
    ASSERT_TRUE(r.ok()) << r.status();
    EXPECT_EQ(r->places, std::vector<PlaceId>{a});
    ASSERT_EQ(r->positions.size(), 1u);
    EXPECT_EQ(r->positions[0], Eigen::Vector2d(3, 4));
    EXPECT_EQ(r->cost, 0.0);
    EXPECT_EQ(r->nodes_expanded, 1);
  }
}

// A 30 x 30 grid: A* heads for the goal, Dijkstra floods the square.
PlaceGraph Grid(int n) {
  PlaceGraph g;
  for (int y = 0; y < n; ++y) {
    for (int x = 0; x < n; ++x) g.AddPlace({1.0 * x, 1.0 * y, 0}, kAuv, 0);
  }
  auto id = [n](int x, int y) { return PlaceId(1 + y * n + x); };
  for (int y = 0; y < n; ++y) {
    for (int x = 0; x < n; ++x) {
      if (x + 1 < n)
        g.AddEdge(id(x, y), id(x + 1, y), EdgeKind::kOdometry).IgnoreError();
      if (y + 1 < n)
        g.AddEdge(id(x, y), id(x, y + 1), EdgeKind::kOdometry).IgnoreError();
    }
  }
  return g;
}

TEST(PlannerTest, AStarExpandsFewerOnAGridAndMaxExpansionsStops) {
  PlaceGraph g = Grid(30);
  const PlaceId start(1), goal(1 + 15 * 30 + 29);  // (0,0) -> (29,15)
  absl::StatusOr<PathResult> dij =
      PlanPath(g, start, goal, With(Algorithm::kDijkstra));
  absl::StatusOr<PathResult> astar =
      PlanPath(g, start, goal, With(Algorithm::kAStar));
  ASSERT_TRUE(dij.ok() && astar.ok());
  EXPECT_DOUBLE_EQ(dij->cost, 44.0);
  EXPECT_DOUBLE_EQ(astar->cost, 44.0);
  EXPECT_EQ(astar->places.size(), 45u);
  // On a 4-connected grid the straight-line heuristic is loose, yet it still
  // saves a good share of the flood.
  EXPECT_LT(4 * astar->nodes_expanded, 3 * dij->nodes_expanded);

  PlanOptions limited = With(Algorithm::kDijkstra);
  limited.max_expansions = 10;
  EXPECT_EQ(PlanPath(g, start, goal, limited).status().code(),
            absl::StatusCode::kResourceExhausted);
  limited.max_expansions = dij->nodes_expanded;  // exactly enough
  EXPECT_TRUE(PlanPath(g, start, goal, limited).ok());
}

// Integer grids make f ties everywhere, and coincident places joined by
// zero-weight edges make ties at the goal itself: the tie-breaking must keep
// A*'s expansions a subset of Dijkstra's and the costs equal.
TEST(PlannerTest, TiesKeepAStarWithinDijkstra) {
  PlaceGraph g = Grid(12);
  // A second place on top of each of the first 12 places.
  for (int i = 1; i <= 12; ++i) {
    const PlaceId twin = g.AddPlace(g.place(PlaceId(i))->pose, kAuv, 0);
    ASSERT_TRUE(g.AddEdge(PlaceId(i), twin, EdgeKind::kRevisit).ok());
  }
  const std::vector<std::vector<double>> d = FloydWarshall(g);
  Planner planner;
  for (const PlaceId start : {PlaceId(1), PlaceId(1 + 6 * 12 + 6)}) {
    for (int t = 0; t < g.size(); ++t) {
      const PlaceId goal = g.IdAt(t);
      absl::StatusOr<PathResult> dij =
          planner.Plan(g, start, goal, With(Algorithm::kDijkstra));
      absl::StatusOr<PathResult> astar =
          planner.Plan(g, start, goal, With(Algorithm::kAStar));
      ASSERT_TRUE(dij.ok() && astar.ok());
      EXPECT_DOUBLE_EQ(dij->cost, d[g.SlotOf(start)][t]);
      EXPECT_DOUBLE_EQ(astar->cost, d[g.SlotOf(start)][t]);
      ExpectRealPath(g, *astar, start, goal);
      EXPECT_LE(astar->nodes_expanded, dij->nodes_expanded)
          << start << "->" << goal;
      // Deterministic: the same query gives the same answer.
      absl::StatusOr<PathResult> again =
          planner.Plan(g, start, goal, With(Algorithm::kAStar));
      EXPECT_EQ(again->places, astar->places);
      EXPECT_EQ(again->nodes_expanded, astar->nodes_expanded);
    }
  }
}

TEST(PlannerTest, SeesGraphChangesBetweenQueries) {
  PlaceGraph g = Grid(10);
  Planner planner;
  const PlaceId start(1), goal(100);  // opposite corners
  absl::StatusOr<PathResult> r = planner.Plan(g, start, goal, {});
  ASSERT_TRUE(r.ok());
  EXPECT_DOUBLE_EQ(r->cost, 18.0);
  // A revisit edge across the diagonal is the new shortest path.
  ASSERT_TRUE(g.AddEdge(start, goal, EdgeKind::kRevisit).ok());
  r = planner.Plan(g, start, goal, {});
  ASSERT_TRUE(r.ok());
  EXPECT_NEAR(r->cost, 9.0 * std::sqrt(2.0), 1e-12);
  EXPECT_EQ(r->places, (std::vector<PlaceId>{start, goal}));
  // Growing the graph after the planner sized its scratch arrays.
  const PlaceId far = g.AddPlace({50, 50, 0}, kAuv, 0);
  ASSERT_TRUE(g.AddEdge(goal, far, EdgeKind::kOdometry).ok());
  r = planner.Plan(g, start, far, With(Algorithm::kDijkstra));
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_NEAR(r->cost, 9.0 * std::sqrt(2.0) + 41.0 * std::sqrt(2.0), 1e-9);
}

TEST(PlannerTest, PlanToPositionGoesToTheNearestPlace) {
  std::mt19937 rng(3);
  PlaceGraph g = RandomGeometricGraph(200, 10.0, 2.0, rng);
  const std::vector<std::vector<double>> d = FloydWarshall(g);
  std::uniform_real_distribution<double> u(-1.0, 11.0);
  Planner planner;
  int checked = 0;
  for (int i = 0; i < 50; ++i) {
    const Eigen::Vector2d target(u(rng), u(rng));
    const PlaceId goal = g.NearestPlace(target).value();
    const PlaceId start = g.IdAt(i);
    absl::StatusOr<PathResult> r = planner.PlanToPosition(g, start, target, {});
    if (d[i][g.SlotOf(goal)] == kInf) {
      EXPECT_EQ(r.status().code(), absl::StatusCode::kNotFound);
      continue;
    }
    ASSERT_TRUE(r.ok()) << r.status();
    EXPECT_EQ(r->places.back(), goal);
    EXPECT_NEAR(r->cost, d[i][g.SlotOf(goal)], 1e-9);
    ++checked;
  }
  EXPECT_GT(checked, 25);
}

TEST(PlannerTest, AlgorithmNames) {
  EXPECT_EQ(AlgorithmName(Algorithm::kDijkstra), "Dijkstra");
  EXPECT_EQ(AlgorithmName(Algorithm::kAStar), "A*");
}

}  // namespace
}  // namespace topomap::planning
