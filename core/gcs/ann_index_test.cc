#include "core/gcs/ann_index.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <random>
#include <set>

#include "core/gcs/bmu_search.h"
#include "core/gcs/gcs_test_util.h"
#include "core/gcs/growing_cell_structures.h"

namespace topomap::gcs {
namespace {

using testing_util::ExpectStatesIdentical;
using testing_util::Frame;
using testing_util::RandomFrame;

constexpr int kDim = 16;

// A network that grows (eq. 5 insertion every lambda signals, the second
// paper's insertion of far inputs) and deletes (first paper 2.2.2).
GcsOptions GrowingOptions() {
  GcsOptions o;
  o.dimension = kDim;
  o.lambda = 20;
  o.insertion_distance = 1.2;
  o.deletion_interval = 60;
  return o;
}

GrowingCellStructures Grown(int frames, std::mt19937& rng) {
  GrowingCellStructures g(GrowingOptions());
  for (int t = 0; t < frames; ++t) {
    Frame f = RandomFrame(40, kDim, rng);
    EXPECT_TRUE(g.Train(f.inputs, f.positions, t).ok());
  }
  return g;
}

// Every live cell is indexed, at most the drift threshold from its
// current prototype, and found by a search for that prototype; nothing
// else is indexed.
void ExpectIndexMatches(const GrowingCellStructures& g) {
  const AnnIndex& index = g.ann_index();
  EXPECT_EQ(index.size(), g.size());
  std::vector<int64_t> found;
  int self_found = 0;
  g.ForEachNode([&](const Node& n) {
    const double drift = index.IndexedDistance2(n.id, n.prototype.data());
    ASSERT_GE(drift, 0.0) << "cell " << n.id.value() << " is not indexed";
    EXPECT_LE(drift, index.reindex_threshold2() + 1e-9) << n.id.value();
    index.Search(n.prototype.data(), found);
    for (int64_t id : found) {
      EXPECT_NE(g.node(NodeId(id)), nullptr) << "deleted cell " << id;
    }
    if (std::find(found.begin(), found.end(), n.id.value()) != found.end()) {
      ++self_found;
    }
  });
  // HNSW is approximate, but a cell's own (drift-bounded) copy is nearly
  // always among the candidates for its prototype.
  EXPECT_GE(self_found, 0.97 * g.size());
}

TEST(AnnIndexTest, BuildIndexesEveryCell) {
  std::mt19937 rng(1);
  GrowingCellStructures g = Grown(30, rng);
  ASSERT_GT(g.size(), 100);
  EXPECT_FALSE(g.ann_index_built());
  ExpectIndexMatches(g);
  EXPECT_TRUE(g.ann_index_built());
  EXPECT_GT(g.ann_index().reindex_threshold2(), 0.0);
  EXPECT_GT(g.ann_index().memory_bytes(), 0u);
}

TEST(AnnIndexTest, FollowsInsertionsDeletionsAndAdaptation) {
  std::mt19937 rng(2);
  GrowingCellStructures g = Grown(20, rng);
  g.ann_index();  // built now: the frames below only update it
  const int64_t next_before = g.next_id().value();
  int inserted = 0, removed = 0;
  std::set<int64_t> gone;
  for (int t = 20; t < 60; ++t) {
    Frame f = RandomFrame(40, kDim, rng);
    auto s = g.Train(f.inputs, f.positions, t);
    ASSERT_TRUE(s.ok());
    inserted += static_cast<int>(s->inserted.size());
    removed += static_cast<int>(s->removed.size());
    for (NodeId id : s->removed) gone.insert(id.value());
  }
  ASSERT_GT(inserted, 0);
  ASSERT_GT(removed, 0);
  EXPECT_GT(g.next_id().value(), next_before);
  const std::vector<float> zero(kDim, 0.0f);
  for (int64_t id : gone) {
    EXPECT_LT(g.ann_index().IndexedDistance2(NodeId(id), zero.data()), 0.0)
        << "deleted cell " << id << " is still indexed";
  }
  ExpectIndexMatches(g);
}

TEST(AnnIndexTest, ReindexesAPrototypeOnlyPastTheDriftThreshold) {
  std::mt19937 rng(3);
  GrowingCellStructures g = Grown(30, rng);
  const AnnIndex& index = g.ann_index();
  EXPECT_EQ(index.reindexed(), 0);
  // Adaptation only (eq. 4): cells move, none is created or deleted.
  for (int t = 30; t < 80; ++t) {
    Frame f = RandomFrame(40, kDim, rng);
    ASSERT_TRUE(g.Train(f.inputs, f.positions, t, TrainMode::kAdaptOnly).ok());
  }
  // Winners move by eps_b of their distance to the input per win: some
  // drift past a tenth of the typical neighbour distance, most do not.
  EXPECT_GT(index.reindexed(), 0);
  EXPECT_LT(index.reindexed(), 50 * 40);
  ExpectIndexMatches(g);
}

TEST(AnnIndexTest, TrainingIsTheSameWithAndWithoutTheIndex) {
  std::mt19937 rng(4);
  GrowingCellStructures a = Grown(20, rng);
  auto b = GrowingCellStructures::FromState(GrowingOptions(), a.ExportState());
  ASSERT_TRUE(b.ok());
  a.ann_index();
  for (int t = 20; t < 50; ++t) {
    Frame f = RandomFrame(40, kDim, rng);
    ASSERT_TRUE(a.Train(f.inputs, f.positions, t).ok());
    ASSERT_TRUE(b->Train(f.inputs, f.positions, t).ok());
  }
  EXPECT_TRUE(a.ann_index_built());
  EXPECT_FALSE(b->ann_index_built());
  ExpectStatesIdentical(a.ExportState(), b->ExportState());
}

TEST(AnnIndexTest, ACopyOrARestoreBuildsItsOwnAMoveKeepsIt) {
  std::mt19937 rng(5);
  GrowingCellStructures g = Grown(20, rng);
  g.ann_index();
  GrowingCellStructures copy = g;
  EXPECT_FALSE(copy.ann_index_built());
  auto restored =
      GrowingCellStructures::FromState(g.options(), g.ExportState());
  ASSERT_TRUE(restored.ok());
  EXPECT_FALSE(restored->ann_index_built());
  ExpectIndexMatches(copy);
  // A move keeps it.
  GrowingCellStructures moved = std::move(g);
  EXPECT_TRUE(moved.ann_index_built());
  ExpectIndexMatches(moved);
}

TEST(AnnIndexTest, IndexedSearchScoresExactlyAndHonoursTheIdBound) {
  std::mt19937 rng(6);
  GrowingCellStructures g = Grown(30, rng);
  Frame q = RandomFrame(64, kDim, rng);
  // Below ann_min_cells() it is the exact search.
  ASSERT_LT(g.size(), g.ann_min_cells());
  const auto exact = g.FindBestMatches(q.inputs);
  const auto same = g.FindBestMatchesIndexed(q.inputs);
  EXPECT_FALSE(g.ann_index_built());
  ASSERT_EQ(same.size(), exact.size());
  for (size_t i = 0; i < exact.size(); ++i) {
    EXPECT_EQ(same[i].best, exact[i].best);
    EXPECT_EQ(same[i].second, exact[i].second);
  }
  g.set_ann_min_cells(0);
  const NodeId before(g.next_id().value() / 2);
  int agree = 0;
  for (const BmuMatch& m : g.FindBestMatchesIndexed(q.inputs, before)) {
    if (m.best.value() < 0) continue;  // every candidate was at or after it
    EXPECT_LT(m.best, before);
    if (m.second.value() >= 0) {
      EXPECT_LT(m.second, before);
    }
    const float d = SquaredDistance(q.inputs.row(m.query).data(),
                                    g.node(m.best)->prototype.data(), kDim);
    EXPECT_EQ(d, m.best_distance2);  // exact, bit for bit
    EXPECT_LE(m.best_distance2, m.second_distance2);
  }
  for (const BmuMatch& m : g.FindBestMatchesIndexed(q.inputs)) {
    if (m.best == exact[m.query].best) ++agree;
  }
  EXPECT_GE(agree, 0.9 * exact.size());
}

}  // namespace
}  // namespace topomap::gcs
