#include "core/gcs/prototype_rounding.h"

#include <gtest/gtest.h>

#include <Eigen/Core>
#include <cmath>
#include <random>
#include <vector>

#include "core/gcs/gcs_test_util.h"
#include "core/gcs/growing_cell_structures.h"

namespace topomap::gcs {
namespace {

using testing_util::ExpectStatesIdentical;
using testing_util::Frame;
using testing_util::MakeNode;
using testing_util::MakeState;
using testing_util::RandomFrame;

constexpr auto kNearest = PrototypeRounding::kNearest;
constexpr auto kDithered = PrototypeRounding::kDithered;

bool IsHalf(float v) {
  return static_cast<float>(static_cast<Eigen::half>(v)) == v;
}

TEST(PrototypeRoundingTest, Uint8RoundsToIntegersAndClamps) {
  const auto u8 = PrototypePrecision::kUint8;
  EXPECT_EQ(RoundValue(u8, kNearest, 0, 0, 3.4f), 3.0f);
  EXPECT_EQ(RoundValue(u8, kNearest, 0, 0, 3.6f), 4.0f);
  EXPECT_EQ(RoundValue(u8, kNearest, 0, 0, 3.5f), 4.0f);
  EXPECT_EQ(RoundValue(u8, kNearest, 0, 0, -2.0f), 0.0f);
  EXPECT_EQ(RoundValue(u8, kNearest, 0, 0, 300.0f), 255.0f);
  for (uint64_t key = 0; key < 200; ++key) {
    const float r = RoundValue(u8, kDithered, key, 5, 7.3f);
    EXPECT_TRUE(r == 7.0f || r == 8.0f) << r;
  }
}

TEST(PrototypeRoundingTest, Float16GivesBinary16Values) {
  const auto f16 = PrototypePrecision::kFloat16;
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> u(-300.0f, 300.0f);
  for (int i = 0; i < 2000; ++i) {
    const float v = u(rng) * (i % 3 == 0 ? 1e-6f : 1.0f);
    const float n = RoundValue(f16, kNearest, 0, 0, v);
    const float d = RoundValue(f16, kDithered, i, 0, v);
    ASSERT_TRUE(IsHalf(n)) << v << " -> " << n;
    ASSERT_TRUE(IsHalf(d)) << v << " -> " << d;
    // Nearest is within half a binary16 step (2^-11 relative, or 2^-25
    // below the normal range).
    EXPECT_LE(std::fabs(n - v),
              std::max(std::fabs(v) * 0x1p-11f, 0x1p-25f) * 1.0001f);
  }
  EXPECT_EQ(RoundValue(f16, kNearest, 0, 0, 1e6f), 65504.0f);
  EXPECT_EQ(RoundValue(f16, kNearest, 0, 0, -1e6f), -65504.0f);
}

TEST(PrototypeRoundingTest, IdempotentAndDeterministic) {
  for (auto p : {PrototypePrecision::kFloat16, PrototypePrecision::kUint8}) {
    for (auto r : {kNearest, kDithered}) {
      std::mt19937 rng(9);
      std::uniform_real_distribution<float> u(0.0f, 200.0f);
      std::vector<float> w(128), again;
      for (float& x : w) x = u(rng);
      std::vector<float> copy = w;
      RoundPrototype(p, r, 42, w.data(), 128);
      RoundPrototype(p, r, 42, copy.data(), 128);
      EXPECT_EQ(w, copy);  // same call, same bits
      again = w;
      RoundPrototype(p, r, 7, again.data(), 128);
      EXPECT_EQ(w, again);  // on the grid: unchanged whatever the key
    }
  }
  std::vector<float> w = {1.2345f, -7.77f};
  RoundPrototype(PrototypePrecision::kFloat32, kDithered, 1, w.data(), 2);
  EXPECT_EQ(w, (std::vector<float>{1.2345f, -7.77f}));
}

// Dithering is unbiased: a value a quarter of the way between two grid
// points rounds up about a quarter of the time over cells and components.
TEST(PrototypeRoundingTest, DitheredRoundingIsUnbiased) {
  double sum = 0.0;
  int n = 0;
  for (uint64_t key = 0; key < 400; ++key) {
    for (int j = 0; j < 128; ++j) {
      sum += RoundValue(PrototypePrecision::kUint8, kDithered, key, j, 10.25f);
      ++n;
    }
  }
  EXPECT_NEAR(sum / n, 10.25, 0.01);
}

// Eq. 4's neighbour step eps_n (x - w) is far below one uint8 step: to the
// nearest integer it is lost every time, dithered it moves the neighbours
// toward x as float32 does, on average.
TEST(PrototypeRoundingTest, SmallStepsMoveDitheredPrototypesOnly) {
  const int dim = 32;
  auto state =
      MakeState(dim, {MakeNode(0, std::vector<float>(dim, 0.0f), {1, 2}),
                      MakeNode(1, std::vector<float>(dim, 100.0f), {0, 2}),
                      MakeNode(2, std::vector<float>(dim, 200.0f), {0, 1})});
  DescriptorMatrix x = DescriptorMatrix::Constant(1, dim, 10.0f);
  double moved[3] = {0, 0, 0};  // float32, nearest, dithered: cell 1's mean
  int k = 0;
  for (auto [p, r] : {std::pair{PrototypePrecision::kFloat32, kNearest},
                      std::pair{PrototypePrecision::kUint8, kNearest},
                      std::pair{PrototypePrecision::kUint8, kDithered}}) {
    GcsOptions o;
    o.dimension = dim;
    o.lambda = 0;
    o.eps_b = 0.05;
    o.eps_n = 0.002;  // 0.18 per step at a distance of 90
    o.precision = p;
    o.rounding = r;
    auto g = GrowingCellStructures::FromState(o, state);
    ASSERT_TRUE(g.ok());
    for (int t = 0; t < 200; ++t) {
      ASSERT_TRUE(g->Train(x, {Eigen::Vector2d::Zero()}, t).ok());
    }
    const GcsState s = g->ExportState();
    moved[k++] = 100.0 - s.nodes[1].prototype.mean();
  }
  // 200 steps of 0.2% from 100 toward 10: 100 - (10 + 90 * 0.998^200).
  EXPECT_NEAR(moved[0], 90.0 * (1.0 - std::pow(0.998, 200)), 0.01);
  EXPECT_EQ(moved[1], 0.0);
  EXPECT_NEAR(moved[2], moved[0], 0.1 * moved[0]);
}

// Compact prototypes keep the network's determinism: the same frames give
// the same bits, and a restored network continues bit for bit.
TEST(PrototypeRoundingTest, CompactNetworksReplayBitForBit) {
  for (auto p : {PrototypePrecision::kFloat16, PrototypePrecision::kUint8}) {
    for (auto r : {kNearest, kDithered}) {
      GcsOptions o;
      o.dimension = 16;
      o.lambda = 7;
      o.deletion_interval = 23;
      o.max_nodes = 60;
      o.insertion_distance = 190.0;
      o.eps_b = 0.1;
      o.eps_n = 0.01;
      o.precision = p;
      o.rounding = r;
      std::mt19937 rng(5);
      std::vector<Frame> frames;
      for (int i = 0; i < 80; ++i) {
        frames.push_back(RandomFrame(25, 16, rng, 150.0f));
      }
      GrowingCellStructures straight(o);
      for (int i = 0; i < 40; ++i) {
        ASSERT_TRUE(
            straight.Train(frames[i].inputs, frames[i].positions, i).ok());
      }
      auto restored =
          GrowingCellStructures::FromState(o, straight.ExportState());
      ASSERT_TRUE(restored.ok());
      GrowingCellStructures twin(o);
      for (int i = 0; i < 40; ++i) {
        ASSERT_TRUE(twin.Train(frames[i].inputs, frames[i].positions, i).ok());
      }
      for (int i = 40; i < 80; ++i) {
        auto sa = straight.Train(frames[i].inputs, frames[i].positions, i);
        auto sb = restored->Train(frames[i].inputs, frames[i].positions, i);
        auto sc = twin.Train(frames[i].inputs, frames[i].positions, i);
        ASSERT_TRUE(sa.ok() && sb.ok() && sc.ok());
        EXPECT_EQ(sa->winners, sb->winners) << "frame " << i;
      }
      const GcsState s = straight.ExportState();
      ExpectStatesIdentical(s, restored->ExportState());
      ExpectStatesIdentical(s, twin.ExportState());
      for (const Node& n : s.nodes) {
        for (int j = 0; j < n.prototype.size(); ++j) {
          const float v = n.prototype[j];
          ASSERT_TRUE(p == PrototypePrecision::kUint8
                          ? (v == std::floor(v) && v >= 0.0f && v <= 255.0f)
                          : IsHalf(v))
              << v;
        }
      }
    }
  }
}

}  // namespace
}  // namespace topomap::gcs
