#include "core/map/place_graph.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <random>
#include <set>
#include <utility>
#include <vector>

#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace topomap::map {
namespace {

using ::testing::HasSubstr;

const VehicleId kAuv("auv1");

Pose2d At(double x, double y) { return Pose2d{x, y, 0.0}; }

TEST(PlaceGraphOptionsTest, RejectsNonPositiveCellSize) {
  EXPECT_TRUE(PlaceGraphOptions{}.Validate().ok());
  for (double bad : {0.0, -1.0, std::numeric_limits<double>::quiet_NaN(),
                     std::numeric_limits<double>::infinity()}) {
    PlaceGraphOptions o;
    o.grid_cell_size_m = bad;
    EXPECT_EQ(o.Validate().code(), absl::StatusCode::kInvalidArgument) << bad;
    EXPECT_FALSE(PlaceGraph::Create(o).ok());
  }
}

TEST(PlaceGraphTest, AddPlaceNumbersFromOneAndStoresThePlace) {
  PlaceGraph g;
  EXPECT_TRUE(g.empty());
  const PlaceId a = g.AddPlace({1.0, 2.0, 0.5}, kAuv, 100);
  const PlaceId b = g.AddPlace(At(3.0, 4.0), VehicleId("auv2"), 200);
  EXPECT_EQ(a, PlaceId(1));
  EXPECT_EQ(b, PlaceId(2));
  EXPECT_EQ(g.size(), 2);
  const Place* p = g.place(a);
  ASSERT_NE(p, nullptr);
  EXPECT_EQ(p->id, a);
  EXPECT_DOUBLE_EQ(p->pose.x, 1.0);
  EXPECT_DOUBLE_EQ(p->pose.y, 2.0);
  EXPECT_DOUBLE_EQ(p->pose.heading, 0.5);
  EXPECT_EQ(p->vehicle, kAuv);
  EXPECT_EQ(p->timestamp, 100);
  EXPECT_EQ(g.place(b)->vehicle, VehicleId("auv2"));
  EXPECT_EQ(g.place(PlaceId(3)), nullptr);
}

TEST(PlaceGraphTest, RestorePlaceKeepsIdsAndCounterAbove) {
  PlaceGraph g;
  Place p{PlaceId(10), At(5, 5), kAuv, 7, {{SensorId("cam"), NodeId(3)}}};
  ASSERT_TRUE(g.RestorePlace(p).ok());
  EXPECT_EQ(g.place(PlaceId(10))->observed_nodes.size(), 1u);
  EXPECT_EQ(g.AddPlace(At(0, 0), kAuv, 8), PlaceId(11));
  // A lower id restored later does not pull the counter back.
  p.id = PlaceId(4);
  ASSERT_TRUE(g.RestorePlace(p).ok());
  EXPECT_EQ(g.AddPlace(At(0, 0), kAuv, 9), PlaceId(12));

  absl::Status dup = g.RestorePlace(p);
  EXPECT_EQ(dup.code(), absl::StatusCode::kAlreadyExists);
  EXPECT_THAT(dup.message(), HasSubstr("4"));
  p.id = PlaceId(0);
  EXPECT_EQ(g.RestorePlace(p).code(), absl::StatusCode::kInvalidArgument);
  p.id = PlaceId(20);
  p.pose.x = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(g.RestorePlace(p).code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(g.size(), 4);
}

TEST(PlaceGraphTest, EdgesWeighTheDistanceAndRejectBadEnds) {
  PlaceGraph g;
  const PlaceId a = g.AddPlace(At(0, 0), kAuv, 0);
  const PlaceId b = g.AddPlace(At(3, 4), kAuv, 1);
  const PlaceId c = g.AddPlace(At(3, -4), kAuv, 2);
  ASSERT_TRUE(g.AddEdge(a, b, EdgeKind::kOdometry).ok());
  ASSERT_TRUE(g.AddEdge(c, a, EdgeKind::kRevisit).ok());
  EXPECT_EQ(g.edge_count(), 2);

  // Idempotent: same edge either way round, first kind kept.
  ASSERT_TRUE(g.AddEdge(b, a, EdgeKind::kRevisit).ok());
  EXPECT_EQ(g.edge_count(), 2);

  std::vector<PlaceEdge> edges = g.edges();
  ASSERT_EQ(edges.size(), 2u);
  std::map<std::pair<int64_t, int64_t>, PlaceEdge> by_ends;
  for (const PlaceEdge& e : edges) {
    EXPECT_LT(e.a, e.b);
    by_ends[{e.a.value(), e.b.value()}] = e;
  }
  EXPECT_DOUBLE_EQ(by_ends.at({1, 2}).weight, 5.0);
  EXPECT_EQ(by_ends.at({1, 2}).kind, EdgeKind::kOdometry);
  EXPECT_DOUBLE_EQ(by_ends.at({1, 3}).weight, 5.0);
  EXPECT_EQ(by_ends.at({1, 3}).kind, EdgeKind::kRevisit);

  absl::StatusOr<std::vector<PlaceEdge>> n = g.Neighbours(a);
  ASSERT_TRUE(n.ok());
  std::set<int64_t> others;
  for (const PlaceEdge& e : *n) {
    EXPECT_EQ(e.a, a);
    others.insert(e.b.value());
  }
  EXPECT_EQ(others, (std::set<int64_t>{2, 3}));

  EXPECT_EQ(g.AddEdge(a, PlaceId(99), EdgeKind::kOdometry).code(),
            absl::StatusCode::kNotFound);
  EXPECT_EQ(g.AddEdge(PlaceId(99), a, EdgeKind::kOdometry).code(),
            absl::StatusCode::kNotFound);
  EXPECT_EQ(g.AddEdge(a, a, EdgeKind::kOdometry).code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(g.Neighbours(PlaceId(99)).status().code(),
            absl::StatusCode::kNotFound);
  EXPECT_EQ(g.edge_count(), 2);
}

TEST(PlaceGraphTest, SetPosesMovesPlacesTheirEdgesAndTheSearch) {
  PlaceGraph g;
  const PlaceId a = g.AddPlace({0, 0, 0}, VehicleId("v"), 0);
  const PlaceId b = g.AddPlace({1, 0, 0}, VehicleId("v"), 0);
  ASSERT_TRUE(g.AddEdge(a, b, EdgeKind::kOdometry).ok());
  const std::vector<PlaceId> ids = {b};
  const std::vector<Pose2d> poses = {{4, 3, 0.5}};
  ASSERT_TRUE(g.SetPoses(ids, poses).ok());
  EXPECT_EQ(g.place(b)->pose.heading, 0.5);
  EXPECT_EQ(g.PositionAt(g.SlotOf(b)), Eigen::Vector2d(4, 3));
  EXPECT_DOUBLE_EQ(g.edges()[0].weight, 5.0);
  auto back = g.Neighbours(b);
  ASSERT_TRUE(back.ok());
  EXPECT_DOUBLE_EQ((*back)[0].weight, 5.0);
  EXPECT_EQ(*g.NearestPlace({4.1, 3.0}), b);
  EXPECT_EQ(*g.NearestPlace({1.0, 0.0}), a);
  EXPECT_DOUBLE_EQ(g.csr().weights[0], 5.0);

  // All or nothing.
  const std::vector<PlaceId> bad_ids = {a, PlaceId(99)};
  const std::vector<Pose2d> two = {{7, 7, 0}, {8, 8, 0}};
  EXPECT_EQ(g.SetPoses(bad_ids, two).code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(g.place(a)->pose.x, 0.0);
  const std::vector<Pose2d> nan = {
      {std::numeric_limits<double>::quiet_NaN(), 0, 0}};
  EXPECT_EQ(g.SetPoses(ids, nan).code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(g.SetPoses(ids, two).code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(g.place(b)->pose.x, 4.0);
}

TEST(PlaceGraphTest, LinkNodesAppends) {
  PlaceGraph g;
  const PlaceId a = g.AddPlace(At(0, 0), kAuv, 0);
  ASSERT_TRUE(g.LinkNodes(a, SensorId("cam"), {NodeId(1), NodeId(2)}).ok());
  ASSERT_TRUE(g.LinkNodes(a, SensorId("sonar"), {NodeId(1)}).ok());
  const auto& links = g.place(a)->observed_nodes;
  ASSERT_EQ(links.size(), 3u);
  EXPECT_EQ(links[0], std::make_pair(SensorId("cam"), NodeId(1)));
  EXPECT_EQ(links[1], std::make_pair(SensorId("cam"), NodeId(2)));
  EXPECT_EQ(links[2], std::make_pair(SensorId("sonar"), NodeId(1)));
  EXPECT_EQ(g.LinkNodes(PlaceId(5), SensorId("cam"), {NodeId(1)}).code(),
            absl::StatusCode::kNotFound);
}

// The CSR snapshot must list exactly the edges, from both ends, after any
// sequence of changes.
void ExpectCsrMatchesEdges(const PlaceGraph& g) {
  std::multiset<std::pair<int64_t, int64_t>> from_edges, from_csr;
  for (const PlaceEdge& e : g.edges()) {
    from_edges.insert({e.a.value(), e.b.value()});
    from_edges.insert({e.b.value(), e.a.value()});
  }
  const PlaceGraph::Csr& csr = g.csr();
  ASSERT_EQ(csr.offsets.size(), static_cast<size_t>(g.size()) + 1);
  for (int s = 0; s < g.size(); ++s) {
    EXPECT_EQ(g.SlotOf(g.IdAt(s)), s);
    for (int k = csr.offsets[s]; k < csr.offsets[s + 1]; ++k) {
      const int t = csr.targets[k];
      from_csr.insert({g.IdAt(s).value(), g.IdAt(t).value()});
      EXPECT_DOUBLE_EQ(csr.weights[k],
                       (g.PositionAt(s) - g.PositionAt(t)).norm());
    }
  }
  EXPECT_EQ(from_edges, from_csr);
  EXPECT_EQ(from_edges.size(), 2u * g.edge_count());
}

TEST(PlaceGraphTest, RemovePlaceDropsItsEdgesAndKeepsTheRest) {
  PlaceGraph g;
  // A ring of 6 places plus two chords.
  std::vector<PlaceId> ids;
  for (int i = 0; i < 6; ++i) {
    ids.push_back(g.AddPlace(At(std::cos(i), std::sin(i)), kAuv, i));
  }
  for (int i = 0; i < 6; ++i) {
    ASSERT_TRUE(g.AddEdge(ids[i], ids[(i + 1) % 6], EdgeKind::kOdometry).ok());
  }
  ASSERT_TRUE(g.AddEdge(ids[0], ids[3], EdgeKind::kRevisit).ok());
  ASSERT_TRUE(g.AddEdge(ids[1], ids[5], EdgeKind::kRevisit).ok());
  ExpectCsrMatchesEdges(g);

  ASSERT_TRUE(g.RemovePlace(ids[1]).ok());  // degree 3, not the last slot
  EXPECT_EQ(g.size(), 5);
  EXPECT_EQ(g.edge_count(), 5);
  EXPECT_EQ(g.place(ids[1]), nullptr);
  for (const PlaceEdge& e : g.edges()) {
    EXPECT_NE(e.a, ids[1]);
    EXPECT_NE(e.b, ids[1]);
  }
  // The place that moved into the freed slot kept its pose and edges.
  EXPECT_DOUBLE_EQ(g.place(ids[5])->pose.x, std::cos(5));
  EXPECT_EQ(g.Neighbours(ids[5])->size(), 2u);  // 4 and 0
  ExpectCsrMatchesEdges(g);
  EXPECT_EQ(g.NearestPlace({std::cos(1.2), std::sin(1.2)}).value(), ids[2]);

  EXPECT_EQ(g.RemovePlace(ids[1]).code(), absl::StatusCode::kNotFound);
  for (int i : {0, 2, 3, 4, 5}) ASSERT_TRUE(g.RemovePlace(ids[i]).ok());
  EXPECT_TRUE(g.empty());
  EXPECT_EQ(g.edge_count(), 0);
  EXPECT_EQ(g.NearestPlace({0, 0}).status().code(),
            absl::StatusCode::kNotFound);
  // Ids are never reused.
  EXPECT_EQ(g.AddPlace(At(0, 0), kAuv, 0), PlaceId(7));
}

TEST(PlaceGraphTest, NearestPlaceErrors) {
  PlaceGraph g;
  EXPECT_EQ(g.NearestPlace({0, 0}).status().code(),
            absl::StatusCode::kNotFound);
  g.AddPlace(At(1, 1), kAuv, 0);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(g.NearestPlace({nan, 0}).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(g.NearestPlaceWithin({0, 0}, -1.0).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(g.NearestPlaceWithin({0, 0}, nan).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(g.NearestPlaceWithin({0, 0}, 1.0).status().code(),
            absl::StatusCode::kNotFound);
  EXPECT_EQ(g.NearestPlaceWithin({0, 0}, std::sqrt(2.0)).value(), PlaceId(1));
  EXPECT_EQ(g.NearestPlace({1e9, -1e9}).value(), PlaceId(1));
}

TEST(PlaceGraphTest, PlacesWithinListsTheDiscNearestFirst) {
  PlaceGraph g;
  EXPECT_TRUE(g.PlacesWithin({0, 0}, 5.0).value().empty());
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-6.0, 6.0);
  std::vector<Eigen::Vector2d> at;
  for (int i = 0; i < 400; ++i) {
    at.emplace_back(u(rng), u(rng));
    g.AddPlace(At(at.back().x(), at.back().y()), kAuv, i);
  }
  g.AddPlace(At(at[7].x(), at[7].y()), kAuv, 400);  // a tie with place 8
  at.push_back(at[7]);
  for (const Eigen::Vector2d q :
       {Eigen::Vector2d(0.3, -0.2), Eigen::Vector2d(5.5, 5.9), at[7]}) {
    for (double r : {0.0, 0.7, 2.5}) {
      std::vector<std::pair<double, int64_t>> brute;
      for (size_t i = 0; i < at.size(); ++i) {
        const double d2 = (at[i] - q).squaredNorm();
        if (d2 <= r * r) brute.emplace_back(d2, static_cast<int64_t>(i) + 1);
      }
      std::sort(brute.begin(), brute.end());
      std::vector<PlaceId> expected;
      for (const auto& [d2, id] : brute) expected.emplace_back(id);
      EXPECT_EQ(g.PlacesWithin(q, r).value(), expected)
          << q.transpose() << " " << r;
    }
  }
  EXPECT_EQ(g.PlacesWithin(at[7], 0.0).value(),
            (std::vector<PlaceId>{PlaceId(8), PlaceId(401)}));
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  EXPECT_EQ(g.PlacesWithin({nan, 0}, 1.0).status().code(),
            absl::StatusCode::kInvalidArgument);
  for (double bad : {-1.0, nan, inf}) {
    EXPECT_EQ(g.PlacesWithin({0, 0}, bad).status().code(),
              absl::StatusCode::kInvalidArgument);
  }
}

// Brute force: nearest by squared distance, ties to the smaller id.
int64_t BruteNearest(const PlaceGraph& g, const Eigen::Vector2d& q) {
  int64_t best = -1;
  double best_d2 = std::numeric_limits<double>::infinity();
  for (int s = 0; s < g.size(); ++s) {
    const double d2 = (g.PositionAt(s) - q).squaredNorm();
    const int64_t id = g.IdAt(s).value();
    if (d2 < best_d2 || (d2 == best_d2 && id < best)) {
      best_d2 = d2;
      best = id;
    }
  }
  return best;
}

class NearestPlaceRandomTest : public ::testing::TestWithParam<double> {};

TEST_P(NearestPlaceRandomTest, MatchesBruteForce) {
  PlaceGraphOptions options;
  options.grid_cell_size_m = GetParam();
  PlaceGraph g(options);
  std::mt19937 rng(42);
  // Two clusters far apart plus scattered places, so queries cross empty
  // cells, land between clusters and far outside everything.
  std::uniform_real_distribution<double> u(0.0, 20.0), far(-500.0, 500.0);
  for (int i = 0; i < 1500; ++i) g.AddPlace(At(u(rng), u(rng)), kAuv, i);
  for (int i = 0; i < 500; ++i) {
    g.AddPlace(At(300 + u(rng), -200 + u(rng)), kAuv, i);
  }
  for (int i = 0; i < 50; ++i) g.AddPlace(At(far(rng), far(rng)), kAuv, i);
  // Remove some, so the grid also works after slot renumbering.
  std::uniform_int_distribution<int64_t> pick(1, g.size());
  for (int i = 0; i < 300; ++i) g.RemovePlace(PlaceId(pick(rng))).IgnoreError();

  std::uniform_real_distribution<double> wide(-2000.0, 2000.0),
      radius(0.0, 30.0);
  for (int i = 0; i < 2000; ++i) {
    const Eigen::Vector2d q = i % 2 ? Eigen::Vector2d(u(rng), u(rng))
                                    : Eigen::Vector2d(wide(rng), wide(rng));
    const int64_t want = BruteNearest(g, q);
    absl::StatusOr<PlaceId> got = g.NearestPlace(q);
    ASSERT_TRUE(got.ok()) << got.status();
    ASSERT_EQ(got->value(), want) << q.transpose();

    const double r = radius(rng);
    const double d = (g.place(PlaceId(want))->pose.translation() - q).norm();
    absl::StatusOr<PlaceId> within = g.NearestPlaceWithin(q, r);
    if (d <= r) {
      ASSERT_TRUE(within.ok()) << within.status();
      EXPECT_EQ(within->value(), want);
    } else {
      EXPECT_EQ(within.status().code(), absl::StatusCode::kNotFound);
    }
  }
}

INSTANTIATE_TEST_SUITE_P(CellSizes, NearestPlaceRandomTest,
                         ::testing::Values(0.05, 1.0, 7.0, 1000.0));

TEST(PlaceGraphTest, NearestPlaceBreaksTiesBySmallerId) {
  PlaceGraph g;
  g.AddPlace(At(2, 0), kAuv, 0);
  g.AddPlace(At(-2, 0), kAuv, 0);
  g.AddPlace(At(0, 2), kAuv, 0);
  EXPECT_EQ(g.NearestPlace({0, 0}).value(), PlaceId(1));
  ASSERT_TRUE(g.RemovePlace(PlaceId(1)).ok());
  EXPECT_EQ(g.NearestPlace({0, 0}).value(), PlaceId(2));
}

// ------------------------------------------------------- change tracking

// Rows as storage keeps them: places by id (with their node links), edges
// by (a, b) owned by a.
struct Rows {
  std::map<int64_t, Place> places;
  std::map<std::pair<int64_t, int64_t>, PlaceEdge> edges;
};

Rows RowsOf(const PlaceGraph& g) {
  Rows r;
  for (int s = 0; s < g.size(); ++s) {
    const Place* p = g.place(g.IdAt(s));
    r.places[p->id.value()] = *p;
  }
  for (const PlaceEdge& e : g.edges()) r.edges[{e.a.value(), e.b.value()}] = e;
  return r;
}

void ApplyChanges(Rows& rows, const PlaceGraphChanges& c) {
  for (PlaceId id : c.removed) {
    rows.places.erase(id.value());
    std::erase_if(rows.edges, [&](const auto& kv) {
      return kv.first.first == id.value() || kv.first.second == id.value();
    });
  }
  for (const Place& p : c.places) {
    const bool relinked =
        std::binary_search(c.relinked.begin(), c.relinked.end(), p.id);
    Place& row = rows.places[p.id.value()];
    const auto links = row.observed_nodes;
    row = p;
    if (!relinked) row.observed_nodes = links;
    std::erase_if(rows.edges, [&](const auto& kv) {
      return kv.first.first == p.id.value();
    });
  }
  for (const PlaceEdge& e : c.edges) rows.edges[{e.a.value(), e.b.value()}] = e;
}

void ExpectSameRows(const Rows& want, const Rows& got) {
  ASSERT_EQ(want.places.size(), got.places.size());
  for (const auto& [id, p] : want.places) {
    SCOPED_TRACE(id);
    ASSERT_TRUE(got.places.count(id));
    const Place& q = got.places.at(id);
    EXPECT_EQ(p.pose.x, q.pose.x);
    EXPECT_EQ(p.pose.y, q.pose.y);
    EXPECT_EQ(p.pose.heading, q.pose.heading);
    EXPECT_EQ(p.vehicle, q.vehicle);
    EXPECT_EQ(p.timestamp, q.timestamp);
    EXPECT_EQ(p.observed_nodes, q.observed_nodes);
  }
  ASSERT_EQ(want.edges.size(), got.edges.size());
  for (const auto& [key, e] : want.edges) {
    ASSERT_TRUE(got.edges.count(key));
    EXPECT_EQ(e.weight, got.edges.at(key).weight);
    EXPECT_EQ(e.kind, got.edges.at(key).kind);
  }
}

// Adds, links, edges, moves (a loop closure's SetPoses) and removals:
// each round's changes written over the last round's rows give the rows
// of now, and a round that only adds a place names only what it touched.
TEST(PlaceGraphTest, ChangesWrittenOverTheLastRowsGiveTheGraphOfNow) {
  PlaceGraph g;
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(0.0, 20.0);
  Rows rows;
  PlaceId last(0);
  for (int round = 0; round < 40; ++round) {
    const PlaceId id = g.AddPlace(At(u(rng), u(rng)), kAuv, round);
    ASSERT_TRUE(g.LinkNodes(id, SensorId("cam"), {NodeId(round)}).ok());
    if (last.value() > 0 && g.place(last) != nullptr) {
      ASSERT_TRUE(g.AddEdge(id, last, EdgeKind::kOdometry).ok());
    }
    if (round > 3) {
      ASSERT_TRUE(
          g.AddEdge(PlaceId(round / 2 + 1), id, EdgeKind::kRevisit).ok() ||
          g.place(PlaceId(round / 2 + 1)) == nullptr);
    }
    if (round % 9 == 8) {
      std::vector<PlaceId> ids;
      std::vector<Pose2d> poses;
      for (int s = 0; s < g.size(); s += 2) {
        ids.push_back(g.IdAt(s));
        poses.push_back(At(u(rng), u(rng)));
      }
      ASSERT_TRUE(g.SetPoses(ids, poses).ok());
    }
    if (round % 11 == 10) {
      ASSERT_TRUE(g.RemovePlace(PlaceId(round - 3)).ok());
    }
    last = id;
    const int pending = g.changes_pending();
    const PlaceGraphChanges c = g.TakeChanges();
    EXPECT_EQ(g.changes_pending(), 0);
    EXPECT_LE(c.places.size() + c.removed.size(), static_cast<size_t>(pending));
    EXPECT_EQ(c.next_id, g.next_id());
    if (round % 9 != 8 && round % 11 != 10) {
      // Only the new place and the owners of its new edges.
      EXPECT_LE(c.places.size(), 3u) << round;
    }
    ApplyChanges(rows, c);
    ExpectSameRows(RowsOf(g), rows);
  }
}

}  // namespace
}  // namespace topomap::map
