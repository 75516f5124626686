// Local search: FindBestMatchesAmong against the global search, the
// spatial index of a network through training and restore, and training
// in a region (determinism, winners in the region).
#include <gtest/gtest.h>

#include <algorithm>
#include <random>
#include <set>
#include <vector>

#include "core/gcs/bmu_search.h"
#include "core/gcs/gcs_test_util.h"
#include "core/gcs/growing_cell_structures.h"
#include "core/gcs/prototype_store.h"

namespace topomap::gcs {
namespace {

using testing_util::ExpectStatesIdentical;
using testing_util::SameBits;

constexpr int kDim = 16;

DescriptorMatrix RandomRows(int rows, std::mt19937& rng) {
  std::uniform_real_distribution<float> u(0.0f, 100.0f);
  DescriptorMatrix m(rows, kDim);
  for (int i = 0; i < rows; ++i) {
    for (int j = 0; j < kDim; ++j) m(i, j) = u(rng);
  }
  return m;
}

TEST(FindBestMatchesAmongTest, AgreesWithGlobalWhenTheWinnerIsListed) {
  std::mt19937 rng(11);
  PrototypeStore store(kDim);
  const DescriptorMatrix protos = RandomRows(3000, rng);
  for (int i = 0; i < protos.rows(); ++i)
    store.Add(NodeId(i), protos.row(i).data());
  // Free some slots, so the live ones are not contiguous.
  for (int slot = 0; slot < 3000; slot += 7) store.Remove(slot);
  const DescriptorMatrix queries = RandomRows(300, rng);
  const std::vector<BmuMatch> global = FindBestMatchesBatched(queries, store);

  // A random 30% of the slots, listed out of order, with free ones and
  // duplicates among them.
  std::vector<int> slots;
  std::bernoulli_distribution keep(0.3);
  for (int slot = 2999; slot >= 0; --slot) {
    if (keep(rng)) slots.push_back(slot);
  }
  slots.push_back(slots.front());
  const std::set<int> listed(slots.begin(), slots.end());
  auto slot_of = [&](NodeId id) { return static_cast<int>(id.value()); };
  const std::vector<BmuMatch> local =
      FindBestMatchesAmong(queries, store, slots, kAnyNode, 256, 64);
  int checked = 0;
  for (int i = 0; i < queries.rows(); ++i) {
    const BmuMatch& g = global[i];
    const BmuMatch& l = local[i];
    EXPECT_EQ(l.query, i);
    ASSERT_GE(l.best.value(), 0);
    EXPECT_TRUE(listed.count(slot_of(l.best)));
    EXPECT_TRUE(store.live(slot_of(l.best)));
    EXPECT_GE(l.best_distance2, g.best_distance2);
    if (!listed.count(slot_of(g.best))) continue;
    ++checked;
    EXPECT_EQ(l.best, g.best) << "query " << i;
    EXPECT_TRUE(SameBits(l.best_distance2, g.best_distance2));
    if (listed.count(slot_of(g.second))) {
      EXPECT_EQ(l.second, g.second) << "query " << i;
      EXPECT_TRUE(SameBits(l.second_distance2, g.second_distance2));
    }
  }
  EXPECT_GT(checked, 50);

  // Every live slot listed: the global answer, bit for bit.
  std::vector<int> all;
  for (int slot = 0; slot < store.slot_limit(); ++slot) all.push_back(slot);
  const std::vector<BmuMatch> everything =
      FindBestMatchesAmong(queries, store, all);
  for (int i = 0; i < queries.rows(); ++i) {
    EXPECT_EQ(everything[i].best, global[i].best);
    EXPECT_EQ(everything[i].second, global[i].second);
    EXPECT_TRUE(
        SameBits(everything[i].best_distance2, global[i].best_distance2));
    EXPECT_TRUE(
        SameBits(everything[i].second_distance2, global[i].second_distance2));
  }
  // `before` applies as in the global search; no slot left, no match.
  const std::vector<BmuMatch> early =
      FindBestMatchesAmong(queries, store, all, NodeId(1000));
  const std::vector<BmuMatch> early_global = FindBestMatchesBatched(
      queries, store, kBmuBlockNodes, kBmuBlockQueries, NodeId(1000));
  for (int i = 0; i < queries.rows(); ++i) {
    EXPECT_EQ(early[i].best, early_global[i].best);
    EXPECT_LT(early[i].best.value(), 1000);
  }
  for (const BmuMatch& m : FindBestMatchesAmong(queries, store, {0, 7, -3})) {
    EXPECT_EQ(m.best.value(), -1);  // 0 and 7 are free, -3 no slot
  }
}

// Landmarks with a descriptor and a world position over a 40 m square; a
// frame sees those within 3 m of the vehicle, with descriptor noise.
struct World {
  DescriptorMatrix descriptors;
  std::vector<Eigen::Vector2d> positions;
};

World MakeWorld(std::mt19937& rng) {
  World w;
  w.descriptors = RandomRows(1500, rng);
  std::uniform_real_distribution<double> u(0.0, 40.0);
  for (int i = 0; i < 1500; ++i) w.positions.emplace_back(u(rng), u(rng));
  return w;
}

testing_util::Frame See(const World& w, const Eigen::Vector2d& at,
                        std::mt19937& rng) {
  std::normal_distribution<float> noise(0.0f, 3.0f);
  std::vector<int> seen;
  for (size_t k = 0; k < w.positions.size(); ++k) {
    if ((w.positions[k] - at).norm() <= 3.0)
      seen.push_back(static_cast<int>(k));
  }
  testing_util::Frame f;
  f.inputs.resize(static_cast<Eigen::Index>(seen.size()), kDim);
  for (size_t r = 0; r < seen.size(); ++r) {
    for (int j = 0; j < kDim; ++j) {
      f.inputs(r, j) = w.descriptors(seen[r], j) + noise(rng);
    }
    f.positions.push_back(w.positions[seen[r]]);
  }
  return f;
}

// The vehicle's position at frame k: a lawnmower over the square.
Eigen::Vector2d Track(int k) {
  const int leg = k / 20, step = k % 20;
  const double x = 2.0 + 1.8 * (leg % 2 == 0 ? step : 19 - step);
  return {x, 3.0 + 4.0 * (leg % 9)};
}

WorldBox RegionAt(int k) { return WorldBox::Around(Track(k), 4.0); }

GcsOptions LandmarkOptions(bool periodic) {
  GcsOptions o;
  o.dimension = kDim;
  o.insertion_distance = 40.0;  // noise distances are ~12, landmarks ~160
  o.lambda = periodic ? 50 : 0;
  o.deletion_interval = periodic ? 300 : 0;
  return o;
}

void ExpectIndexMatchesPositions(const GrowingCellStructures& gcs) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-5.0, 45.0);
  for (int b = 0; b < 20; ++b) {
    const WorldBox box = WorldBox::Around({u(rng), u(rng)}, 5.0);
    std::vector<NodeId> want;
    gcs.ForEachNode([&](const Node& n) {
      if (box.Contains(n.position)) want.push_back(n.id);
    });
    ASSERT_EQ(gcs.CellsIn(box), want) << "box " << b;
  }
}

TEST(LocalSearchTest, IndexFollowsEveryPositionChangeAndRestore) {
  for (bool periodic : {false, true}) {
    SCOPED_TRACE(periodic ? "lambda and deletion" : "insertion only");
    std::mt19937 rng(21);
    const World world = MakeWorld(rng);
    auto gcs = GrowingCellStructures::Create(LandmarkOptions(periodic)).value();
    int removed = 0;
    for (int k = 0; k < 60; ++k) {
      const testing_util::Frame f = See(world, Track(k), rng);
      auto s = gcs.Train(f.inputs, f.positions, k);
      ASSERT_TRUE(s.ok()) << s.status();
      removed += static_cast<int>(s->removed.size());
      ExpectIndexMatchesPositions(gcs);
    }
    if (periodic) EXPECT_GT(removed, 0);
    // Fusion and loop closure move cells by MoveNodePosition.
    for (NodeId id : gcs.node_ids()) {
      if (id.value() % 3 == 0) {
        ASSERT_TRUE(gcs.MoveNodePosition(id, {1.7, -2.3}).ok());
      }
    }
    ExpectIndexMatchesPositions(gcs);
    gcs.DeleteWorstCell();
    ExpectIndexMatchesPositions(gcs);
    // Rebuilt from the positions on restore, whatever the bucket size.
    auto restored =
        GrowingCellStructures::FromState(gcs.options(), gcs.ExportState())
            .value();
    ExpectIndexMatchesPositions(restored);
    restored.SetIndexBucket(0.3);
    ExpectIndexMatchesPositions(restored);
  }
}

TEST(LocalSearchTest, WinnersLieInTheRegionOrWereMadeThisFrame) {
  std::mt19937 rng(8);
  const World world = MakeWorld(rng);
  auto gcs = GrowingCellStructures::Create(LandmarkOptions(false)).value();
  int local_frames = 0;
  for (int k = 0; k < 80; ++k) {
    const testing_util::Frame f = See(world, Track(k), rng);
    const WorldBox region = RegionAt(k);
    const std::vector<NodeId> inside = gcs.CellsIn(region);
    const bool local =
        !inside.empty() &&
        inside.size() <= GrowingCellStructures::kLocalSearchMaxShare *
                             static_cast<double>(gcs.size());
    // Where the global winner lies in the region, it is the local one.
    const std::vector<BmuMatch> global = gcs.FindBestMatches(f.inputs);
    const std::vector<BmuMatch> near =
        gcs.FindBestMatches(f.inputs, kAnyNode, region);
    const std::set<NodeId> in(inside.begin(), inside.end());
    for (size_t r = 0; r < global.size(); ++r) {
      if (in.count(global[r].best)) EXPECT_EQ(near[r].best, global[r].best);
      if (local) EXPECT_TRUE(in.count(near[r].best));
    }
    auto s = gcs.Train(f.inputs, f.positions, k, TrainMode::kGrow, 1.0,
                       kAnyNode, region);
    ASSERT_TRUE(s.ok()) << s.status();
    if (!local || gcs.size() < 3) continue;
    ++local_frames;
    const std::set<NodeId> made(s->inserted.begin(), s->inserted.end());
    for (NodeId w : s->winners) {
      EXPECT_TRUE(in.count(w) || made.count(w)) << "frame " << k;
    }
  }
  EXPECT_GT(local_frames, 40);
  EXPECT_TRUE(ValidateGraph(gcs).ok());
}

TEST(LocalSearchTest, RegionTrainingReplaysBitForBitAfterRestore) {
  for (bool periodic : {false, true}) {
    SCOPED_TRACE(periodic ? "lambda and deletion" : "insertion only");
    std::mt19937 rng(13);
    const World world = MakeWorld(rng);
    std::vector<testing_util::Frame> frames;
    for (int k = 0; k < 70; ++k) frames.push_back(See(world, Track(k), rng));
    const GcsOptions options = LandmarkOptions(periodic);
    auto a = GrowingCellStructures::Create(options).value();
    std::optional<GrowingCellStructures> b;
    for (int k = 0; k < 70; ++k) {
      if (k == 35) {
        b.emplace(
            GrowingCellStructures::FromState(options, a.ExportState()).value());
        b->SetIndexBucket(2.5);  // buckets change speed only
      }
      const auto& f = frames[k];
      ASSERT_TRUE(a.Train(f.inputs, f.positions, k, TrainMode::kGrow, 0.7,
                          NodeId(k * 5), RegionAt(k))
                      .ok());
      if (b) {
        ASSERT_TRUE(b->Train(f.inputs, f.positions, k, TrainMode::kGrow, 0.7,
                             NodeId(k * 5), RegionAt(k))
                        .ok());
      }
    }
    ExpectStatesIdentical(a.ExportState(), b->ExportState());
  }
}

TEST(LocalSearchTest, RegionHoldingMostOfTheMapIsTheGlobalSearch) {
  std::mt19937 rng(17);
  const World world = MakeWorld(rng);
  auto with = GrowingCellStructures::Create(LandmarkOptions(true)).value();
  auto without = GrowingCellStructures::Create(LandmarkOptions(true)).value();
  for (int k = 0; k < 40; ++k) {
    const testing_util::Frame f = See(world, Track(k), rng);
    const WorldBox everything = WorldBox::Around({20, 20}, 1000.0);
    ASSERT_TRUE(with.Train(f.inputs, f.positions, k, TrainMode::kGrow, 1.0,
                           kAnyNode, everything)
                    .ok());
    ASSERT_TRUE(without.Train(f.inputs, f.positions, k).ok());
  }
  ExpectStatesIdentical(with.ExportState(), without.ExportState());
}

}  // namespace
}  // namespace topomap::gcs
