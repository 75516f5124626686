#include "core/gcs/ann_index.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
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

// The share of queries whose exact best cell (FindBestMatches) the indexed
// search of `g` finds.
double Recall(const GrowingCellStructures& g, const DescriptorMatrix& q) {
  const auto exact = g.FindBestMatches(q);
  const auto indexed = g.FindBestMatchesIndexed(q);
  int same = 0;
  for (size_t i = 0; i < exact.size(); ++i)
    same += indexed[i].best == exact[i].best;
  return exact.empty() ? 0.0 : static_cast<double>(same) / exact.size();
}

// Built off the lock (docs/ARCHITECTURE.md, "Global search"): the cells
// copied, the network trained on (cells created, moved and deleted) before,
// during and after the build, the changes caught up in a round off the
// lock and the rest at the swap. Afterwards the index is what the network's
// own upkeep keeps (every live cell indexed within the drift threshold,
// nothing deleted) and finds the right cells as often as an index built
// from scratch on the same cells.
TEST(AnnIndexTest, ABuildOffTheLockCatchesUpAndFindsWhatAFreshBuildFinds) {
  std::mt19937 rng(7);
  GrowingCellStructures g = Grown(30, rng);
  g.set_ann_min_cells(0);
  AnnBuild build = g.StartAnnBuild();
  ASSERT_EQ(build.cells.ids.size(), static_cast<size_t>(g.size()));
  EXPECT_FALSE(g.ann_index_built());
  int t = 30;
  std::set<int64_t> gone;
  auto train = [&](int frames) {
    for (int end = t + frames; t < end; ++t) {
      Frame f = RandomFrame(40, kDim, rng);
      auto s = g.Train(f.inputs, f.positions, t);
      ASSERT_TRUE(s.ok());
      for (NodeId id : s->removed) gone.insert(id.value());
    }
  };
  const int64_t first_new = g.next_id().value();
  train(10);  // after the copy, before the build
  ASSERT_TRUE(build.Run(nullptr));
  EXPECT_TRUE(build.cells.ids.empty());  // the copy is dropped once built
  EXPECT_GT(g.ann_changes_pending(), 0);
  const AnnChanges round = g.TakeAnnChanges(build);
  EXPECT_FALSE(round.live.ids.empty());
  EXPECT_FALSE(round.removed.empty());
  EXPECT_EQ(g.ann_changes_pending(), 0);
  build.CatchUp(round);
  train(10);  // after the catch-up round: caught up at the swap
  ASSERT_GT(g.ann_changes_pending(), 0);
  EXPECT_FALSE(g.ann_index_built());  // nothing reads the build until then
  ASSERT_TRUE(g.InstallAnnIndex(std::move(build)));
  EXPECT_EQ(g.ann_changes_pending(), 0);
  ASSERT_TRUE(g.ann_index_built());
  ASSERT_GT(g.next_id().value(), first_new);
  ASSERT_FALSE(gone.empty());
  const std::vector<float> zero(kDim, 0.0f);
  for (int64_t id : gone) {
    EXPECT_LT(g.ann_index().IndexedDistance2(NodeId(id), zero.data()), 0.0)
        << "deleted cell " << id << " is still indexed";
  }
  ExpectIndexMatches(g);
  // Queries near the cells (a prototype plus noise) and anywhere.
  Frame near = RandomFrame(400, kDim, rng, 0.05f);
  const std::vector<NodeId> ids = g.node_ids();
  std::uniform_int_distribution<size_t> pick(0, ids.size() - 1);
  for (int i = 0; i < near.inputs.rows(); ++i) {
    near.inputs.row(i) += g.node(ids[pick(rng)])->prototype.transpose();
  }
  const Frame anywhere = RandomFrame(400, kDim, rng);
  GrowingCellStructures fresh = g;  // a copy builds its own from scratch
  fresh.set_ann_min_cells(0);
  for (const DescriptorMatrix* q :
       {static_cast<const DescriptorMatrix*>(&near.inputs), &anywhere.inputs}) {
    const double swapped = Recall(g, *q);
    const double scratch = Recall(fresh, *q);
    EXPECT_GE(swapped, 0.95);
    EXPECT_GE(swapped, scratch - 0.02) << "fresh build: " << scratch;
  }
  // Training after the swap keeps it up to date as before.
  train(10);
  ExpectIndexMatches(g);
}

// The copy in slices (CopyAnnCells), with training between slices: cells
// created (above every copied id), moved and deleted, copied or not yet.
// Nothing is missed: once caught up and installed the index is what the
// network's own upkeep keeps, and a slice of a superseded build copies
// nothing.
TEST(AnnIndexTest, ACopyInSlicesWithTrainingBetweenMissesNothing) {
  std::mt19937 rng(9);
  GrowingCellStructures g = Grown(30, rng);
  g.set_ann_min_cells(0);
  const int slice = g.size() / 5 + 1;
  AnnBuild build = g.StartAnnBuild(0);
  build.Prefault();
  EXPECT_TRUE(build.cells.ids.empty());
  int t = 30, slices = 0;
  std::set<int64_t> gone;
  while (!g.CopyAnnCells(build, slice)) {
    ++slices;
    for (int end = t + 2; t < end; ++t) {
      Frame f = RandomFrame(40, kDim, rng);
      auto s = g.Train(f.inputs, f.positions, t);
      ASSERT_TRUE(s.ok());
      for (NodeId id : s->removed) gone.insert(id.value());
    }
  }
  EXPECT_GE(slices, 4);
  ASSERT_FALSE(gone.empty());
  EXPECT_TRUE(std::is_sorted(build.cells.ids.begin(), build.cells.ids.end()));
  EXPECT_EQ(build.cells.prototypes.size(), build.cells.ids.size() * kDim);
  ASSERT_TRUE(build.Run(nullptr));
  build.CatchUp(g.TakeAnnChanges(build));
  ASSERT_TRUE(g.InstallAnnIndex(std::move(build)));
  const std::vector<float> zero(kDim, 0.0f);
  for (int64_t id : gone) {
    EXPECT_LT(g.ann_index().IndexedDistance2(NodeId(id), zero.data()), 0.0)
        << "deleted cell " << id << " is still indexed";
  }
  ExpectIndexMatches(g);
  // A later build supersedes an earlier one mid-copy: the earlier copies
  // no more, and its install is refused.
  GrowingCellStructures h = Grown(30, rng);
  AnnBuild old = h.StartAnnBuild(1);
  AnnBuild current = h.StartAnnBuild(0);
  EXPECT_TRUE(h.CopyAnnCells(old, h.size()));
  EXPECT_EQ(old.cells.ids.size(), 1u);
  EXPECT_FALSE(h.CopyAnnCells(current, 1));
  EXPECT_TRUE(h.CopyAnnCells(current, h.size()));
  EXPECT_EQ(current.cells.ids.size(), static_cast<size_t>(h.size()));
  ASSERT_TRUE(old.Run(nullptr));
  EXPECT_FALSE(h.InstallAnnIndex(std::move(old)));
}

// A build that is not this network's current one changes nothing: another
// network's, one superseded by a later StartAnnBuild, or one abandoned.
// Training goes on the same either way.
TEST(AnnIndexTest, OnlyTheCurrentBuildIsInstalled) {
  std::mt19937 rng(8);
  GrowingCellStructures g = Grown(20, rng);
  GrowingCellStructures other = g;
  AnnBuild foreign = other.StartAnnBuild();
  ASSERT_TRUE(foreign.Run(nullptr));
  EXPECT_TRUE(g.TakeAnnChanges(foreign).empty());
  EXPECT_FALSE(g.InstallAnnIndex(std::move(foreign)));
  AnnBuild old = g.StartAnnBuild();
  AnnBuild current = g.StartAnnBuild();
  ASSERT_TRUE(old.Run(nullptr));
  ASSERT_TRUE(current.Run(nullptr));
  EXPECT_FALSE(g.InstallAnnIndex(std::move(old)));
  EXPECT_FALSE(g.ann_index_built());
  g.AbandonAnnBuild(current);
  Frame f = RandomFrame(40, kDim, rng);
  ASSERT_TRUE(g.Train(f.inputs, f.positions, 20).ok());
  EXPECT_EQ(g.ann_changes_pending(), 0);  // nothing recorded once abandoned
  EXPECT_FALSE(g.InstallAnnIndex(std::move(current)));
  EXPECT_FALSE(g.ann_index_built());
}

// A cancelled build stops (a map deleted or a server shutting down does not
// wait for minutes of insertions) and says so.
TEST(AnnIndexTest, ACancelledBuildStops) {
  std::mt19937 rng(9);
  GrowingCellStructures g = Grown(20, rng);
  AnnBuild build = g.StartAnnBuild();
  const std::atomic<bool> cancel{true};
  EXPECT_FALSE(build.Run(&cancel));
  const std::atomic<bool> go{false};
  AnnBuild again = g.StartAnnBuild();
  EXPECT_TRUE(again.Run(&go));
  EXPECT_EQ(again.index->size(), g.size());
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
