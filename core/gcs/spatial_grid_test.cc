#include "core/gcs/spatial_grid.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <random>
#include <vector>

namespace topomap::gcs {
namespace {

std::vector<int> Sorted(std::vector<int> v) {
  std::sort(v.begin(), v.end());
  return v;
}

std::vector<int> QueryOf(const SpatialGrid& grid, const WorldBox& box) {
  std::vector<int> out;
  grid.Query(box, out);
  return Sorted(std::move(out));
}

// The reference: every live handle tested against the box.
std::vector<int> BruteForce(const std::vector<Eigen::Vector2d>& where,
                            const std::vector<bool>& live,
                            const WorldBox& box) {
  std::vector<int> out;
  for (size_t h = 0; h < where.size(); ++h) {
    if (live[h] && box.Contains(where[h])) out.push_back(static_cast<int>(h));
  }
  return out;
}

TEST(SpatialGridTest, InsertMoveRemoveQuery) {
  SpatialGrid grid(2.0);
  grid.Insert(0, {0.5, 0.5});
  grid.Insert(1, {3.0, 0.5});
  grid.Insert(5, {-0.5, -0.5});
  EXPECT_EQ(grid.size(), 3);
  EXPECT_TRUE(grid.contains(5));
  EXPECT_FALSE(grid.contains(2));
  EXPECT_EQ(QueryOf(grid, WorldBox::Around({0, 0}, 1.0)),
            (std::vector<int>{0, 5}));
  // A move within a bucket and across buckets.
  grid.Move(0, {0.9, 0.9});
  grid.Move(1, {0.1, -0.2});
  EXPECT_EQ(QueryOf(grid, WorldBox::Around({0, 0}, 1.0)),
            (std::vector<int>{0, 1, 5}));
  grid.Remove(5);
  EXPECT_FALSE(grid.contains(5));
  EXPECT_EQ(grid.size(), 2);
  EXPECT_EQ(QueryOf(grid, WorldBox::Around({0, 0}, 1.0)),
            (std::vector<int>{0, 1}));
  // Boundary included; an inverted box holds nothing.
  EXPECT_EQ(QueryOf(grid, WorldBox{{0.9, 0.9}, {0.9, 0.9}}),
            (std::vector<int>{0}));
  EXPECT_TRUE(QueryOf(grid, WorldBox{{1, 1}, {0, 0}}).empty());
  // The handle comes back.
  grid.Insert(5, {10, 10});
  EXPECT_EQ(QueryOf(grid, WorldBox::Around({10, 10}, 0.1)),
            (std::vector<int>{5}));
}

TEST(SpatialGridTest, AgreesWithBruteForceUnderRandomEdits) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-20.0, 20.0);
  std::uniform_int_distribution<int> op(0, 9);
  constexpr int kHandles = 300;
  SpatialGrid grid(1.5);
  std::vector<Eigen::Vector2d> where(kHandles);
  std::vector<bool> live(kHandles, false);
  for (int step = 0; step < 5000; ++step) {
    const int h = std::uniform_int_distribution<int>(0, kHandles - 1)(rng);
    const Eigen::Vector2d p(u(rng), u(rng));
    if (!live[h]) {
      grid.Insert(h, p);
      where[h] = p;
      live[h] = true;
    } else if (op(rng) < 2) {
      grid.Remove(h);
      live[h] = false;
    } else {
      // Mostly small steps, as running means make them.
      where[h] = op(rng) < 7 ? where[h] + 0.05 * (p - where[h]) : p;
      grid.Move(h, where[h]);
    }
    if (step % 50 == 0) {
      const WorldBox box = WorldBox::Around({u(rng), u(rng)}, 4.0);
      ASSERT_EQ(QueryOf(grid, box), BruteForce(where, live, box))
          << "step " << step;
    }
  }
  // A box wider than every occupied bucket, and the same entries in other
  // buckets, give the same answers.
  const WorldBox all = WorldBox::Around({0, 0}, 1e9);
  EXPECT_EQ(QueryOf(grid, all), BruteForce(where, live, all));
  const WorldBox some = WorldBox::Around({2, -3}, 6.0);
  const std::vector<int> before = QueryOf(grid, some);
  grid.Rebucket(0.25);
  EXPECT_EQ(grid.bucket_m(), 0.25);
  EXPECT_EQ(QueryOf(grid, some), before);
  EXPECT_EQ(QueryOf(grid, all), BruteForce(where, live, all));
}

TEST(SpatialGridTest, FarPositionsAndBadBucketSizes) {
  SpatialGrid grid(0.0);  // taken as 1 m
  EXPECT_EQ(grid.bucket_m(), 1.0);
  grid.Insert(0, {1e300, -1e300});  // clamped to the edge bucket
  grid.Insert(1, {0, 0});
  EXPECT_EQ(QueryOf(grid, WorldBox{{1e299, -1e301}, {1e301, -1e299}}),
            (std::vector<int>{0}));
  EXPECT_EQ(QueryOf(grid, WorldBox::Around({0, 0}, 1e200)),
            (std::vector<int>{1}));
}

}  // namespace
}  // namespace topomap::gcs
