#include "core/gcs/bmu_search.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <limits>
#include <random>
#include <vector>

#include "core/gcs/prototype_store.h"

namespace topomap::gcs {
namespace {

DescriptorMatrix RandomMatrix(int rows, int cols, std::mt19937& rng) {
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  DescriptorMatrix m(rows, cols);
  for (int i = 0; i < rows; ++i) {
    for (int j = 0; j < cols; ++j) m(i, j) = u(rng);
  }
  return m;
}

// The reference: every query against every live slot, one difference at a
// time.
BmuMatch Naive(const DescriptorMatrix& q, int i, const PrototypeStore& s) {
  BmuMatch m;
  m.query = i;
  for (int slot = 0; slot < s.slot_limit(); ++slot) {
    if (!s.live(slot)) continue;
    double sum = 0.0;
    for (int j = 0; j < s.dimension(); ++j) {
      const double d = q(i, j) - s.row(slot)[j];
      sum += d * d;
    }
    const float d = static_cast<float>(sum);
    if (d < m.best_distance2) {
      m.second = m.best;
      m.second_distance2 = m.best_distance2;
      m.best = s.id(slot);
      m.best_distance2 = d;
    } else if (d < m.second_distance2) {
      m.second = s.id(slot);
      m.second_distance2 = d;
    }
  }
  return m;
}

void ExpectSameAsNaive(const DescriptorMatrix& queries,
                       const PrototypeStore& store, int block_nodes,
                       int block_queries) {
  const std::vector<BmuMatch> got =
      FindBestMatchesBatched(queries, store, block_nodes, block_queries);
  ASSERT_EQ(got.size(), static_cast<size_t>(queries.rows()));
  for (int i = 0; i < queries.rows(); ++i) {
    const BmuMatch want = Naive(queries, i, store);
    SCOPED_TRACE(::testing::Message()
                 << "query " << i << " of " << queries.rows() << ", "
                 << store.size() << " cells, block " << block_nodes);
    EXPECT_EQ(got[i].query, i);
    EXPECT_EQ(got[i].best, want.best);
    EXPECT_FLOAT_EQ(got[i].best_distance2, want.best_distance2);
    EXPECT_EQ(got[i].second, want.second);
    if (want.second.value() >= 0) {
      EXPECT_FLOAT_EQ(got[i].second_distance2, want.second_distance2);
    } else {
      EXPECT_EQ(got[i].second_distance2,
                std::numeric_limits<float>::infinity());
    }
  }
}

PrototypeStore RandomStore(int cells, int dim, std::mt19937& rng) {
  PrototypeStore store(dim);
  const DescriptorMatrix protos = RandomMatrix(cells, dim, rng);
  for (int i = 0; i < cells; ++i) store.Add(NodeId(100 + i), &protos(i, 0));
  return store;
}

TEST(BmuSearchTest, MatchesNaiveLoopAcrossBlockBoundaries) {
  std::mt19937 rng(7);
  const int b = kBmuBlockNodes;
  for (int cells : {1, 2, 3, 50, b - 1, b, b + 1, 2 * b + 5}) {
    PrototypeStore store = RandomStore(cells, 32, rng);
    const DescriptorMatrix queries = RandomMatrix(40, 32, rng);
    ExpectSameAsNaive(queries, store, kBmuBlockNodes, kBmuBlockQueries);
  }
}

TEST(BmuSearchTest, MatchesNaiveLoopWithSmallBlocksAndQueryBlocks) {
  std::mt19937 rng(11);
  PrototypeStore store = RandomStore(61, 128, rng);
  const DescriptorMatrix queries = RandomMatrix(kBmuBlockQueries + 3, 128, rng);
  for (int block : {1, 7, 60, 61, 62}) {
    ExpectSameAsNaive(queries, store, block, 5);
  }
  ExpectSameAsNaive(queries, store, kBmuBlockNodes, kBmuBlockQueries);
}

TEST(BmuSearchTest, SkipsFreedSlotsAndReusesThem) {
  std::mt19937 rng(3);
  PrototypeStore store = RandomStore(300, 16, rng);
  for (int slot = 0; slot < 300; slot += 3) store.Remove(slot);
  EXPECT_EQ(store.size(), 200);
  const DescriptorMatrix queries = RandomMatrix(25, 16, rng);
  ExpectSameAsNaive(queries, store, 64, 8);
  // A freed slot is reused (last freed first) and found again.
  const int slot = store.Add(NodeId(5000), &queries(0, 0));
  EXPECT_EQ(slot, 297);
  const auto got = FindBestMatchesBatched(queries, store, 64, 8);
  EXPECT_EQ(got[0].best, NodeId(5000));
  EXPECT_EQ(got[0].best_distance2, 0.0f);
  ExpectSameAsNaive(queries, store, 64, 8);
}

// Only cells below the id bound take part: the same answers as a store that
// holds only them.
TEST(BmuSearchTest, IdBoundSearchesOnlyTheEarlierCells) {
  std::mt19937 rng(13);
  PrototypeStore all = RandomStore(500, 32, rng);  // ids 100..599
  PrototypeStore early(32);
  for (int slot = 0; slot < all.slot_limit(); ++slot) {
    if (all.id(slot).value() < 350) early.Add(all.id(slot), all.row(slot));
  }
  const DescriptorMatrix queries = RandomMatrix(60, 32, rng);
  const auto got = FindBestMatchesBatched(queries, all, 64, 16, NodeId(350));
  for (int i = 0; i < queries.rows(); ++i) {
    const BmuMatch want = Naive(queries, i, early);
    EXPECT_EQ(got[i].best, want.best) << i;
    EXPECT_EQ(got[i].second, want.second) << i;
    EXPECT_FLOAT_EQ(got[i].best_distance2, want.best_distance2) << i;
    EXPECT_LT(got[i].best.value(), 350);
  }
  // A bound below every id leaves nothing to match.
  for (const BmuMatch& m :
       FindBestMatchesBatched(queries, all, 64, 16, NodeId(100))) {
    EXPECT_EQ(m.best, NodeId(-1));
  }
}

TEST(BmuSearchTest, InvalidMatchesForEmptyStoreAndWrongDimension) {
  std::mt19937 rng(5);
  PrototypeStore empty(8);
  const DescriptorMatrix q = RandomMatrix(3, 8, rng);
  for (const BmuMatch& m : FindBestMatchesBatched(q, empty)) {
    EXPECT_EQ(m.best, NodeId(-1));
    EXPECT_EQ(m.second, NodeId(-1));
  }
  PrototypeStore one = RandomStore(1, 8, rng);
  const auto single = FindBestMatchesBatched(q, one);
  EXPECT_EQ(single[2].best, NodeId(100));
  EXPECT_EQ(single[2].second, NodeId(-1));
  EXPECT_EQ(single[2].second_distance2, std::numeric_limits<float>::infinity());
  const DescriptorMatrix wrong = RandomMatrix(2, 9, rng);
  const auto bad = FindBestMatchesBatched(wrong, one);
  ASSERT_EQ(bad.size(), 2u);
  EXPECT_EQ(bad[0].best, NodeId(-1));
}

TEST(BmuSearchTest, TiesGoToTheLowerId) {
  PrototypeStore store(4);
  const float w[4] = {1, 2, 3, 4};
  store.Add(NodeId(9), w);
  store.Add(NodeId(4), w);
  store.Add(NodeId(6), w);
  DescriptorMatrix q(1, 4);
  q << 1, 2, 3, 5;
  const BmuMatch m = FindBestMatchExact(q.data(), store);
  EXPECT_EQ(m.best, NodeId(4));
  EXPECT_EQ(m.second, NodeId(6));
  EXPECT_EQ(m.best_distance2, 1.0f);
  const BmuMatch b = FindBestMatchesBatched(q, store)[0];
  EXPECT_EQ(b.best_distance2, 1.0f);
  EXPECT_EQ(b.second_distance2, 1.0f);
  EXPECT_LT(b.best, b.second);
}

TEST(BmuSearchTest, SquaredDistancesEqualsSquaredDistanceBitForBit) {
  std::mt19937 rng(11);
  for (int dim : {1, 7, 8, 13, 128}) {
    const DescriptorMatrix a = RandomMatrix(1, dim, rng) * 200.0f;
    const DescriptorMatrix b = RandomMatrix(11, dim, rng) * 200.0f;
    std::vector<const float*> rows;
    for (int k = 0; k < b.rows(); ++k) rows.push_back(b.row(k).data());
    for (int count = 0; count <= 11; ++count) {
      std::vector<float> got(count + 1, -1.0f);
      SquaredDistances(a.data(), rows.data(), count, dim, got.data());
      for (int k = 0; k < count; ++k) {
        EXPECT_EQ(got[k], SquaredDistance(a.data(), rows[k], dim))
            << "dim " << dim << " count " << count << " row " << k;
      }
      EXPECT_EQ(got[count], -1.0f) << "wrote past count " << count;
    }
  }
}

// The scan keeps its two best keys in 16 lanes and merges them; ties between
// equal prototypes must still go to the lowest slots, whichever lanes, scan
// blocks or tail they fall in.
TEST(BmuSearchTest, EqualPrototypesInAnyLaneGoToTheLowestSlots) {
  constexpr int kCells = 45;  // two full 16-lane chunks and a tail of 13
  std::mt19937 rng(12);
  const DescriptorMatrix far = RandomMatrix(kCells, 8, rng) +
                               DescriptorMatrix::Constant(kCells, 8, 5.0f);
  DescriptorMatrix q = RandomMatrix(1, 8, rng);
  const std::vector<std::vector<int>> tie_sets = {
      {5, 21},         // same lane, two chunks
      {5, 22, 33},     // different lanes, and the tail
      {21, 37, 38},    // second chunk and tail
      {40, 44},        // tail only
      {3, 4, 19, 35},  // neighbouring lanes
      {2, 6, 9, 40},   // three lanes of the first chunk
      {3, 17, 30}};    // three lanes over two chunks
  for (const auto& ties : tie_sets) {
    PrototypeStore store(8);
    for (int slot = 0; slot < kCells; ++slot) {
      const bool tie = std::find(ties.begin(), ties.end(), slot) != ties.end();
      // Ids ascend with slots, so the lowest slots are the lowest ids.
      store.Add(NodeId(slot), tie ? q.data() : far.row(slot).data());
    }
    for (int block : {kBmuBlockNodes, 20, 16, 7}) {
      SCOPED_TRACE(::testing::Message()
                   << "block " << block << ", first tie " << ties[0]);
      const BmuMatch m = FindBestMatchesBatched(q, store, block)[0];
      EXPECT_EQ(m.best, NodeId(ties[0]));
      EXPECT_EQ(m.second, NodeId(ties[1]));
      EXPECT_EQ(m.best_distance2, 0.0f);
      EXPECT_EQ(m.second_distance2, 0.0f);
    }
  }
}

}  // namespace
}  // namespace topomap::gcs
