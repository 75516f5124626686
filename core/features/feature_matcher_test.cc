#include "core/features/feature_matcher.h"

#include <algorithm>
#include <numeric>
#include <random>

#include "gtest/gtest.h"

namespace topomap::features {
namespace {

DescriptorMatrix Random(int rows, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(0, 100);
  DescriptorMatrix m(rows, 128);
  for (int r = 0; r < rows; ++r) {
    for (int c = 0; c < 128; ++c) m(r, c) = u(rng);
  }
  return m;
}

TEST(FeatureMatcherTest, FindsPermutedNoisyRows) {
  const DescriptorMatrix train = Random(200, 1);
  std::vector<int> perm(150);
  std::iota(perm.begin(), perm.end(), 25);
  std::shuffle(perm.begin(), perm.end(), std::mt19937(2));
  const DescriptorMatrix noise = Random(150, 3) * 0.02f;
  DescriptorMatrix query(150, 128);
  for (int i = 0; i < 150; ++i)
    query.row(i) = train.row(perm[i]) + noise.row(i);

  for (bool cross : {false, true}) {
    const auto matches = MatchFeatures(query, train, {0.8f, cross});
    ASSERT_EQ(matches.size(), 150u);
    for (size_t i = 0; i < matches.size(); ++i) {
      EXPECT_EQ(matches[i].query, static_cast<int>(i));
      EXPECT_EQ(matches[i].train, perm[i]);
      EXPECT_NEAR(matches[i].distance,
                  (query.row(i) - train.row(perm[i])).norm(), 1e-2);
    }
  }
}

TEST(FeatureMatcherTest, RatioTestDropsAmbiguousMatches) {
  DescriptorMatrix train = Random(50, 4);
  train.row(1) = train.row(0);
  train(1, 0) += 20.0f;  // two train rows 20 apart
  DescriptorMatrix query(2, 128);
  query.row(0) = train.row(0);
  query(0, 0) += 9.0f;          // 9 from row 0, 11 from row 1: ratio 0.82
  query.row(1) = train.row(7);  // unique
  const auto matches = MatchFeatures(query, train, {});
  ASSERT_EQ(matches.size(), 1u);
  EXPECT_EQ(matches[0].query, 1);
  EXPECT_EQ(matches[0].train, 7);
  // A looser ratio accepts the ambiguous one, with its nearest neighbour.
  const auto loose = MatchFeatures(query, train, {0.85f, false});
  ASSERT_EQ(loose.size(), 2u);
  EXPECT_EQ(loose[0].train, 0);
  EXPECT_NEAR(loose[0].distance, 9.0f, 1e-3);
}

TEST(FeatureMatcherTest, CrossCheckKeepsMutualBestOnly) {
  const DescriptorMatrix train = Random(50, 5);
  DescriptorMatrix query(2, 128);
  query.row(0) = train.row(9);
  query.row(1) = train.row(9);
  query(1, 3) += 5.0f;  // also nearest to train 9, but farther than query 0
  EXPECT_EQ(MatchFeatures(query, train, {0.8f, false}).size(), 2u);
  const auto mutual = MatchFeatures(query, train, {0.8f, true});
  ASSERT_EQ(mutual.size(), 1u);
  EXPECT_EQ(mutual[0].query, 0);
  EXPECT_EQ(mutual[0].train, 9);
}

TEST(FeatureMatcherTest, DegenerateInputsGiveNoMatches) {
  const DescriptorMatrix train = Random(10, 6);
  EXPECT_TRUE(MatchFeatures(DescriptorMatrix(0, 128), train, {}).empty());
  EXPECT_TRUE(MatchFeatures(train, DescriptorMatrix(0, 128), {}).empty());
  EXPECT_TRUE(MatchFeatures(train, train.topRows(1), {}).empty());
  EXPECT_TRUE(MatchFeatures(train.leftCols(64), train, {}).empty());
  EXPECT_TRUE(MatchFeatures(train, train, {0.0f, false}).empty());
  EXPECT_FALSE((MatcherOptions{1.5f, false}).Validate().ok());
}

}  // namespace
}  // namespace topomap::features
