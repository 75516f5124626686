#ifndef TOPOMAP_CORE_GCS_GCS_TEST_UTIL_H_
#define TOPOMAP_CORE_GCS_GCS_TEST_UTIL_H_

// Helpers shared by the gcs tests (test-only, header-only).

#include <gtest/gtest.h>

#include <cstring>
#include <initializer_list>
#include <random>
#include <vector>

#include "core/common/descriptors.h"
#include "core/gcs/gcs_types.h"

namespace topomap::gcs::testing_util {

inline Node MakeNode(int64_t id, const std::vector<float>& prototype,
                     std::initializer_list<int64_t> neighbours,
                     Eigen::Vector2d position = Eigen::Vector2d::Zero(),
                     double signal_counter = 1.0) {
  Node n;
  n.id = NodeId(id);
  n.prototype = Eigen::Map<const Eigen::VectorXf>(
      prototype.data(), static_cast<Eigen::Index>(prototype.size()));
  n.position = position;
  n.win_count = 1;
  n.signal_counter = signal_counter;
  for (int64_t nb : neighbours) n.neighbours.push_back(NodeId(nb));
  return n;
}

// A state from nodes given in ascending id order.
inline GcsState MakeState(int dimension, std::vector<Node> nodes) {
  GcsState s;
  s.dimension = dimension;
  s.next_id = nodes.empty() ? 0 : nodes.back().id.value() + 1;
  s.nodes = std::move(nodes);
  return s;
}

struct Frame {
  DescriptorMatrix inputs;
  std::vector<Eigen::Vector2d> positions;
};

inline Frame RandomFrame(int rows, int dim, std::mt19937& rng,
                         float scale = 1.0f) {
  std::uniform_real_distribution<float> u(0.0f, scale);
  std::uniform_real_distribution<double> p(-50.0, 50.0);
  Frame f;
  f.inputs.resize(rows, dim);
  for (int i = 0; i < rows; ++i) {
    for (int j = 0; j < dim; ++j) f.inputs(i, j) = u(rng);
    f.positions.emplace_back(p(rng), p(rng));
  }
  return f;
}

template <typename T>
bool SameBits(const T& a, const T& b) {
  return std::memcmp(&a, &b, sizeof(T)) == 0;
}

// Every field, floating point compared bit for bit.
inline void ExpectStatesIdentical(const GcsState& a, const GcsState& b) {
  ASSERT_EQ(a.dimension, b.dimension);
  EXPECT_EQ(a.next_id, b.next_id);
  EXPECT_EQ(a.signals, b.signals);
  EXPECT_TRUE(SameBits(a.counter_scale, b.counter_scale));
  ASSERT_EQ(a.nodes.size(), b.nodes.size());
  for (size_t i = 0; i < a.nodes.size(); ++i) {
    const Node& x = a.nodes[i];
    const Node& y = b.nodes[i];
    SCOPED_TRACE(::testing::Message() << "node " << x.id);
    ASSERT_EQ(x.id, y.id);
    ASSERT_EQ(x.prototype.size(), y.prototype.size());
    EXPECT_EQ(std::memcmp(x.prototype.data(), y.prototype.data(),
                          sizeof(float) * x.prototype.size()),
              0);
    EXPECT_TRUE(SameBits(x.position.x(), y.position.x()));
    EXPECT_TRUE(SameBits(x.position.y(), y.position.y()));
    EXPECT_EQ(x.win_count, y.win_count);
    EXPECT_TRUE(SameBits(x.signal_counter, y.signal_counter));
    EXPECT_TRUE(SameBits(x.error, y.error));
    EXPECT_EQ(x.last_update, y.last_update);
    EXPECT_EQ(x.neighbours, y.neighbours);
  }
}

}  // namespace topomap::gcs::testing_util

#endif  // TOPOMAP_CORE_GCS_GCS_TEST_UTIL_H_
