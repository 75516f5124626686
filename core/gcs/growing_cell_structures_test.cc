#include "core/gcs/growing_cell_structures.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>
#include <map>
#include <random>
#include <set>

#include "core/gcs/bmu_search.h"
#include "core/gcs/gcs_test_util.h"

namespace topomap::gcs {
namespace {

using ::testing::ElementsAre;
using testing_util::ExpectStatesIdentical;
using testing_util::Frame;
using testing_util::MakeNode;
using testing_util::MakeState;
using testing_util::RandomFrame;

GcsOptions SmallOptions(int dim) {
  GcsOptions o;
  o.dimension = dim;
  return o;
}

GrowingCellStructures FromStateOrDie(const GcsOptions& o, GcsState s) {
  auto g = GrowingCellStructures::FromState(o, std::move(s));
  EXPECT_TRUE(g.ok()) << g.status();
  return *std::move(g);
}

Frame OneRow(const Eigen::VectorXf& x, Eigen::Vector2d p = {0, 0}) {
  Frame f;
  f.inputs = x.transpose();
  f.positions = {p};
  return f;
}

// ------------------------------------------------------------- options

TEST(GcsOptionsTest, DefaultsAreValidAndBadFieldsAreNamed) {
  EXPECT_TRUE(GcsOptions().Validate().ok());
  const auto bad = [](auto mutate) {
    GcsOptions o;
    mutate(o);
    return o.Validate();
  };
  EXPECT_EQ(bad([](GcsOptions& o) { o.dimension = 0; }).code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_FALSE(bad([](GcsOptions& o) { o.eps_b = 0; }).ok());
  EXPECT_FALSE(bad([](GcsOptions& o) { o.eps_n = std::nan(""); }).ok());
  EXPECT_FALSE(bad([](GcsOptions& o) { o.lambda = -1; }).ok());
  EXPECT_FALSE(bad([](GcsOptions& o) { o.beta = 1.0; }).ok());
  EXPECT_FALSE(bad([](GcsOptions& o) { o.max_nodes = 2; }).ok());
  EXPECT_FALSE(bad([](GcsOptions& o) { o.insertion_distance = -1; }).ok());
  EXPECT_FALSE(bad([](GcsOptions& o) { o.gaussian_radius_hops = 0; }).ok());
  EXPECT_THAT(std::string(bad([](GcsOptions& o) { o.alpha = 2; }).message()),
              ::testing::HasSubstr("alpha"));
  GcsOptions o;
  o.position_rate = 0;
  EXPECT_EQ(GrowingCellStructures::Create(o).status().code(),
            absl::StatusCode::kInvalidArgument);
}

// --------------------------------------------------------------- inputs

TEST(GrowingCellStructuresTest, RejectsBadInputsAndChangesNothing) {
  GrowingCellStructures gcs(SmallOptions(4));
  std::mt19937 rng(1);
  Frame f = RandomFrame(5, 4, rng);
  ASSERT_TRUE(gcs.Train(f.inputs, f.positions, 1).ok());
  const GcsState before = gcs.ExportState();

  Frame wrong_dim = RandomFrame(5, 3, rng);
  EXPECT_EQ(gcs.Train(wrong_dim.inputs, wrong_dim.positions, 2).status().code(),
            absl::StatusCode::kInvalidArgument);
  Frame mismatch = RandomFrame(5, 4, rng);
  mismatch.positions.pop_back();
  EXPECT_EQ(gcs.Train(mismatch.inputs, mismatch.positions, 2).status().code(),
            absl::StatusCode::kInvalidArgument);
  Frame nan = RandomFrame(5, 4, rng);
  nan.inputs(3, 2) = std::numeric_limits<float>::quiet_NaN();
  EXPECT_EQ(gcs.Train(nan.inputs, nan.positions, 2).status().code(),
            absl::StatusCode::kInvalidArgument);
  Frame inf = RandomFrame(5, 4, rng);
  inf.positions[4].y() = std::numeric_limits<double>::infinity();
  EXPECT_EQ(gcs.Train(inf.inputs, inf.positions, 2).status().code(),
            absl::StatusCode::kInvalidArgument);
  Frame inf_input = RandomFrame(5, 4, rng);
  inf_input.inputs(1, 0) = -std::numeric_limits<float>::infinity();
  const auto inf_status =
      gcs.Train(inf_input.inputs, inf_input.positions, 2).status();
  EXPECT_EQ(inf_status.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(inf_status.message()),
              ::testing::HasSubstr("row 1 "));
  ExpectStatesIdentical(before, gcs.ExportState());

  GrowingCellStructures empty(SmallOptions(4));
  EXPECT_EQ(empty.Train(f.inputs, f.positions, 1, TrainMode::kAdaptOnly)
                .status()
                .code(),
            absl::StatusCode::kFailedPrecondition);
  EXPECT_EQ(gcs.MoveNodePosition(NodeId(999), {1, 1}).code(),
            absl::StatusCode::kNotFound);
  EXPECT_EQ(gcs.MoveNodePosition(NodeId(0), {std::nan(""), 1}).code(),
            absl::StatusCode::kInvalidArgument);
}

// Issue 14 item 2: one finite but huge input (1e20 squares to inf in float)
// made a cell's error inf, the checkpoint stored it and FromState then
// refused the map. The error saturates instead, and an inf error written
// before the fix loads as the cap.
TEST(GrowingCellStructuresTest, HugeInputsLeaveErrorsFiniteAndLoadable) {
  GcsOptions o = SmallOptions(4);
  o.insertion_distance = 0.0;  // the huge row must win, not become a cell
  GrowingCellStructures gcs(o);
  std::mt19937 rng(2);
  Frame f = RandomFrame(5, 4, rng);
  ASSERT_TRUE(gcs.Train(f.inputs, f.positions, 1).ok());
  Frame huge = RandomFrame(3, 4, rng);
  huge.inputs.row(1).setConstant(1e20f);
  ASSERT_TRUE(gcs.Train(huge.inputs, huge.positions, 2).ok());
  GcsState state = gcs.ExportState();
  for (const Node& n : state.nodes) {
    EXPECT_TRUE(std::isfinite(n.error)) << "cell " << n.id.value();
    EXPECT_LE(n.error, kMaxCellError);
  }
  EXPECT_TRUE(GrowingCellStructures::FromState(o, state).ok());

  state.nodes[0].error = std::numeric_limits<double>::infinity();
  auto loaded = GrowingCellStructures::FromState(o, state);
  ASSERT_TRUE(loaded.ok()) << loaded.status();
  EXPECT_EQ(loaded->ExportState().nodes[0].error, kMaxCellError);
  state.nodes[0].error = std::nan("");
  EXPECT_FALSE(GrowingCellStructures::FromState(o, state).ok());
}

// A checkpoint damaged to the largest counts (fuzz/stored_map_fuzzer wrote
// INT64_MAX into gcs_nodes.win_count): training saturates them, where ++
// overflowed (undefined; UBSan aborted, a plain build wrapped to negative).
TEST(GrowingCellStructuresTest, HugeStoredCountsSaturateInsteadOfOverflowing) {
  GcsOptions o = SmallOptions(4);
  o.insertion_distance = 0.0;  // every row wins an existing cell
  GrowingCellStructures gcs(o);
  std::mt19937 rng(3);
  Frame f = RandomFrame(5, 4, rng);
  ASSERT_TRUE(gcs.Train(f.inputs, f.positions, 1).ok());
  constexpr int64_t kMax = std::numeric_limits<int64_t>::max();
  GcsState state = gcs.ExportState();
  for (Node& n : state.nodes) n.win_count = kMax;
  state.signals = kMax;
  GrowingCellStructures loaded = FromStateOrDie(o, state);
  Frame more = RandomFrame(8, 4, rng);
  ASSERT_TRUE(loaded.Train(more.inputs, more.positions, 2).ok());
  const GcsState after = loaded.ExportState();
  EXPECT_EQ(after.signals, kMax);
  for (const Node& n : after.nodes) {
    EXPECT_GE(n.win_count, 1) << "cell " << n.id.value();
  }
  EXPECT_TRUE(GrowingCellStructures::FromState(o, after).ok());
}

TEST(GrowingCellStructuresTest, FirstThreeInputsEverFormTheTriangle) {
  GrowingCellStructures gcs(SmallOptions(2));
  DescriptorMatrix two(2, 2);
  two << 0, 0, 1, 0;
  auto s1 = gcs.Train(two, {{5, 5}, {6, 5}}, 10);
  ASSERT_TRUE(s1.ok());
  EXPECT_THAT(s1->inserted, ElementsAre(NodeId(0), NodeId(1)));
  EXPECT_EQ(gcs.size(), 2);
  DescriptorMatrix more(2, 2);
  more << 0, 1, 0.1f, 0.1f;
  auto s2 = gcs.Train(more, {{5, 6}, {7, 7}}, 11);
  ASSERT_TRUE(s2.ok());
  EXPECT_THAT(s2->inserted, ElementsAre(NodeId(2)));
  EXPECT_THAT(s2->winners, ElementsAre(NodeId(2), NodeId(0)));
  EXPECT_EQ(gcs.size(), 3);
  EXPECT_THAT(gcs.node(NodeId(2))->neighbours,
              ElementsAre(NodeId(0), NodeId(1)));
  EXPECT_EQ(gcs.node(NodeId(1))->position, Eigen::Vector2d(6, 5));
  // The fourth input was adapted against the triangle: quantization error
  // counts only it.
  EXPECT_FLOAT_EQ(s2->quantization_error, 0.02f);
  EXPECT_TRUE(ValidateGraph(gcs).ok());
}

// ----------------------------------------------------- adaptation, counters

TEST(GrowingCellStructuresTest, AdaptsWinnerAndNeighboursPerEquationFour) {
  GcsOptions o = SmallOptions(2);
  o.eps_b = 0.5;
  o.eps_n = 0.25;
  o.lambda = 0;
  GcsState st = MakeState(
      2, {MakeNode(0, {0, 0}, {1, 2}), MakeNode(1, {4, 0}, {0, 2, 3}),
          MakeNode(2, {0, 4}, {0, 1, 3}), MakeNode(3, {8, 8}, {1, 2})});
  auto gcs = FromStateOrDie(o, st);
  Eigen::VectorXf x(2);
  x << 2, 0;
  Frame f = OneRow(x);
  auto s = gcs.Train(f.inputs, f.positions, 3);
  ASSERT_TRUE(s.ok());
  EXPECT_THAT(s->winners, ElementsAre(NodeId(0)));
  EXPECT_EQ(gcs.node(NodeId(0))->prototype, Eigen::Vector2f(1, 0));
  EXPECT_EQ(gcs.node(NodeId(1))->prototype, Eigen::Vector2f(3.5f, 0));
  EXPECT_EQ(gcs.node(NodeId(2))->prototype, Eigen::Vector2f(0.5f, 3));
  EXPECT_EQ(gcs.node(NodeId(3))->prototype, Eigen::Vector2f(8, 8));
  EXPECT_EQ(gcs.node(NodeId(0))->error, 4.0);
  EXPECT_EQ(gcs.node(NodeId(0))->win_count, 2);
  EXPECT_EQ(gcs.node(NodeId(1))->last_update, 3);
  EXPECT_EQ(gcs.node(NodeId(3))->last_update, 0);

  // Gaussian: cell 3 is two hops away, h = exp(-4 / 2).
  o.neighbourhood = Neighbourhood::kGaussian;
  o.gaussian_sigma_hops = 1.0;
  auto g = FromStateOrDie(o, st);
  ASSERT_TRUE(g.Train(f.inputs, f.positions, 3).ok());
  const float h2 = static_cast<float>(0.5 * std::exp(-2.0));
  EXPECT_FLOAT_EQ(g.node(NodeId(3))->prototype[0], 8 + h2 * (2 - 8));
  const float h1 = static_cast<float>(0.5 * std::exp(-0.5));
  EXPECT_FLOAT_EQ(g.node(NodeId(1))->prototype[0], 4 + h1 * (2 - 4));
  EXPECT_EQ(g.node(NodeId(0))->prototype, Eigen::Vector2f(1, 0));
}

TEST(GrowingCellStructuresTest, SignalCountersDecayLazilyButExactly) {
  GcsOptions o = SmallOptions(2);
  o.lambda = 0;
  o.beta = 0.01;
  auto gcs = FromStateOrDie(
      o, MakeState(2, {MakeNode(0, {0, 0}, {1, 2}, {0, 0}, 2.0),
                       MakeNode(1, {4, 0}, {0, 2}, {0, 0}, 8.0),
                       MakeNode(2, {0, 4}, {0, 1}, {0, 0}, 4.0)}));
  DescriptorMatrix x = DescriptorMatrix::Zero(50, 2);
  ASSERT_TRUE(gcs.Train(x, std::vector<Eigen::Vector2d>(50, {0, 0}), 1).ok());
  const double k = std::pow(0.99, 50);
  EXPECT_NEAR(gcs.SignalCounter(NodeId(1)), 8.0 * k, 1e-12);
  EXPECT_NEAR(gcs.SignalCounter(NodeId(2)), 4.0 * k, 1e-12);
  // Cell 0 also won 50 signals: 2 k + sum_{i=1..50} 0.99^i.
  const double wins = 0.99 * (1 - k) / 0.01;
  EXPECT_NEAR(gcs.SignalCounter(NodeId(0)), 2.0 * k + wins, 1e-9);
  // The scale is kept, not folded at the end of Train: the raw counter of a
  // cell that won nothing is untouched.
  const GcsState state = gcs.ExportState();
  EXPECT_NEAR(state.counter_scale, k, 1e-15);
  EXPECT_EQ(gcs.node(NodeId(1))->signal_counter, 8.0);
}

TEST(GrowingCellStructuresTest, PositionsFollowTheWonObservations) {
  GcsOptions o = SmallOptions(2);
  o.lambda = 0;
  GcsState st =
      MakeState(2, {MakeNode(0, {0, 0}, {1, 2}, {3, 0}),
                    MakeNode(1, {4, 0}, {0, 2}), MakeNode(2, {0, 4}, {0, 1})});
  Frame f;
  f.inputs = DescriptorMatrix::Zero(2, 2);  // exactly cell 0's prototype
  f.positions = {{6, 3}, {0, 6}};
  auto mean = FromStateOrDie(o, st);
  ASSERT_TRUE(mean.Train(f.inputs, f.positions, 1).ok());
  EXPECT_EQ(mean.node(NodeId(0))->win_count, 3);
  EXPECT_TRUE(mean.node(NodeId(0))->position.isApprox(Eigen::Vector2d(3, 3)));
  EXPECT_EQ(mean.node(NodeId(1))->position, Eigen::Vector2d(0, 0));

  o.position_update = PositionUpdate::kAdaptive;
  o.position_rate = 0.5;
  auto adaptive = FromStateOrDie(o, st);
  ASSERT_TRUE(adaptive.Train(f.inputs, f.positions, 1).ok());
  // (3,0) -> (4.5,1.5) -> (2.25,3.75)
  EXPECT_TRUE(
      adaptive.node(NodeId(0))->position.isApprox(Eigen::Vector2d(2.25, 3.75)));

  ASSERT_TRUE(adaptive.MoveNodePosition(NodeId(2), {1.5, -2}).ok());
  EXPECT_EQ(adaptive.node(NodeId(2))->position, Eigen::Vector2d(1.5, -2));
}

// An uncertain frame moves the cells laid down before the bound by its
// weight, and the later ones (laid down with the same uncertain pose) whole.
TEST(GrowingCellStructuresTest, PositionWeightAppliesBelowItsBound) {
  GcsOptions o = SmallOptions(2);
  o.lambda = 0;
  const GcsState st =
      MakeState(2, {MakeNode(0, {0, 0}, {1, 2}, {2, 0}),
                    MakeNode(1, {4, 0}, {0, 2}), MakeNode(2, {0, 4}, {0, 1})});
  const DescriptorMatrix at_cell0 = DescriptorMatrix::Zero(1, 2);
  const std::vector<Eigen::Vector2d> where = {{4, 2}};
  // Running mean of 2 wins: whole weight moves (2,0) halfway to (4,2).
  auto weighted = FromStateOrDie(o, st);
  ASSERT_TRUE(
      weighted.Train(at_cell0, where, 1, TrainMode::kGrow, 0.5, NodeId(1))
          .ok());
  EXPECT_TRUE(
      weighted.node(NodeId(0))->position.isApprox(Eigen::Vector2d(2.5, 0.5)));
  auto whole = FromStateOrDie(o, st);
  ASSERT_TRUE(
      whole.Train(at_cell0, where, 1, TrainMode::kGrow, 0.5, NodeId(0)).ok());
  EXPECT_TRUE(whole.node(NodeId(0))->position.isApprox(Eigen::Vector2d(3, 1)));
}

TEST(GrowingCellStructuresTest, AdaptOnlyMovesPrototypesAndNothingElse) {
  GcsOptions o = SmallOptions(6);
  o.lambda = 1;
  o.deletion_interval = 1;
  o.insertion_distance = 0.01;
  std::mt19937 rng(4);
  GrowingCellStructures gcs(o);
  Frame seed = RandomFrame(30, 6, rng);
  ASSERT_TRUE(gcs.Train(seed.inputs, seed.positions, 1).ok());
  const GcsState before = gcs.ExportState();
  Frame f = RandomFrame(40, 6, rng);
  auto s = gcs.Train(f.inputs, f.positions, 2, TrainMode::kAdaptOnly);
  ASSERT_TRUE(s.ok());
  EXPECT_TRUE(s->inserted.empty());
  EXPECT_TRUE(s->removed.empty());
  const GcsState after = gcs.ExportState();
  ASSERT_EQ(after.nodes.size(), before.nodes.size());
  EXPECT_EQ(after.signals, before.signals);
  int moved = 0;
  for (size_t i = 0; i < after.nodes.size(); ++i) {
    const Node& a = after.nodes[i];
    const Node& b = before.nodes[i];
    EXPECT_EQ(a.win_count, b.win_count);
    EXPECT_EQ(a.signal_counter, b.signal_counter);
    EXPECT_EQ(a.position, b.position);
    EXPECT_EQ(a.neighbours, b.neighbours);
    moved += a.prototype != b.prototype;
  }
  EXPECT_GT(moved, 0);
}

// --------------------------------------------------------------- insertion

// Two triangles 0-1-2 and 1-2-3 sharing edge 1-2; cell 1 has the highest
// counter; its nearest neighbour is 2 and its farthest is 3.
GcsState InsertionState() {
  return MakeState(2, {MakeNode(0, {0, 0}, {1, 2}, {0, 0}, 1.0),
                       MakeNode(1, {10, 0}, {0, 2, 3}, {2, 0}, 10.0),
                       MakeNode(2, {11, 3}, {0, 1, 3}, {4, 6}, 6.0),
                       MakeNode(3, {20, 20}, {1, 2}, {0, 0}, 1.0)});
}

TEST(GrowingCellStructuresTest, LambdaInsertionFollowsEquationFive) {
  GcsOptions o = SmallOptions(2);
  o.lambda = 1;
  o.beta = 0.0;
  o.eps_n = 0.0;
  o.alpha = 0.25;
  auto gcs = FromStateOrDie(o, InsertionState());
  // The input sits on cell 3, so adaptation changes no prototype.
  Eigen::VectorXf x(2);
  x << 20, 20;
  Frame f = OneRow(x);
  auto s = gcs.Train(f.inputs, f.positions, 5);
  ASSERT_TRUE(s.ok());
  ASSERT_THAT(s->inserted, ElementsAre(NodeId(4)));
  const Node* r = gcs.node(NodeId(4));
  EXPECT_EQ(r->prototype, Eigen::Vector2f(10.5f, 1.5f));  // (w1 + w2) / 2
  EXPECT_EQ(r->position, Eigen::Vector2d(3, 3));
  // Edge 1-2 replaced by the new cell, joined to 1, 2 and their common
  // neighbours 0 and 3.
  EXPECT_THAT(r->neighbours,
              ElementsAre(NodeId(0), NodeId(1), NodeId(2), NodeId(3)));
  EXPECT_THAT(gcs.node(NodeId(1))->neighbours,
              ElementsAre(NodeId(0), NodeId(3), NodeId(4)));
  EXPECT_DOUBLE_EQ(gcs.node(NodeId(1))->signal_counter, 7.5);
  EXPECT_DOUBLE_EQ(gcs.node(NodeId(2))->signal_counter, 4.5);
  EXPECT_DOUBLE_EQ(r->signal_counter, 4.0);
  EXPECT_EQ(r->win_count, 0);
  EXPECT_TRUE(ValidateGraph(gcs).ok());

  o.partner = InsertionPartner::kFarthest;
  auto far = FromStateOrDie(o, InsertionState());
  ASSERT_TRUE(far.Train(f.inputs, f.positions, 5).ok());
  const Node* r2 = far.node(NodeId(4));
  ASSERT_NE(r2, nullptr);
  EXPECT_EQ(r2->prototype, Eigen::Vector2f(15, 10));  // between 1 and 3
  // Edge 1-3 replaced; their only common neighbour is 2.
  EXPECT_THAT(r2->neighbours, ElementsAre(NodeId(1), NodeId(2), NodeId(3)));
  EXPECT_THAT(far.node(NodeId(1))->neighbours,
              ElementsAre(NodeId(0), NodeId(2), NodeId(4)));
  EXPECT_TRUE(ValidateGraph(far).ok());
}

TEST(GrowingCellStructuresTest, LambdaInsertionKeepsTrianglesWhileGrowing) {
  GcsOptions o = SmallOptions(12);
  o.lambda = 10;
  std::mt19937 rng(9);
  GrowingCellStructures gcs(o);
  int inserted = 0;
  for (int frame = 0; frame < 50; ++frame) {
    Frame f = RandomFrame(20, 12, rng);
    auto s = gcs.Train(f.inputs, f.positions, frame);
    ASSERT_TRUE(s.ok());
    inserted += s->inserted.size();
    ASSERT_TRUE(ValidateGraph(gcs).ok()) << ValidateGraph(gcs);
  }
  // 3 initial cells, then one per 10 of the remaining 997 signals.
  EXPECT_EQ(inserted, 3 + 99);
  EXPECT_EQ(gcs.size(), 102);
}

TEST(GrowingCellStructuresTest, DistanceRuleInsertsWhenFarNotWhenNear) {
  GcsOptions o = SmallOptions(2);
  o.lambda = 0;
  o.insertion_distance = 2.0;
  auto gcs = FromStateOrDie(o, InsertionState());
  Eigen::VectorXf near(2);
  near << 11.5f, 1.5f;  // 1.58 from cell 2
  Frame fn = OneRow(near, {9, 9});
  auto s = gcs.Train(fn.inputs, fn.positions, 1);
  ASSERT_TRUE(s.ok());
  EXPECT_TRUE(s->inserted.empty());
  EXPECT_THAT(s->winners, ElementsAre(NodeId(2)));
  EXPECT_EQ(gcs.size(), 4);

  Eigen::VectorXf far(2);
  far << 10, -5;  // 5 from cell 1, its winner
  Frame ff = OneRow(far, {-7, 8});
  s = gcs.Train(ff.inputs, ff.positions, 2);
  ASSERT_TRUE(s.ok());
  ASSERT_THAT(s->inserted, ElementsAre(NodeId(4)));
  EXPECT_THAT(s->winners, ElementsAre(NodeId(4)));
  const Node* n = gcs.node(NodeId(4));
  EXPECT_EQ(n->prototype, far);
  EXPECT_EQ(n->position, Eigen::Vector2d(-7, 8));
  EXPECT_EQ(n->win_count, 1);
  // Joined to the winner (1) and the winner's closest neighbour (2).
  EXPECT_THAT(n->neighbours, ElementsAre(NodeId(1), NodeId(2)));
  EXPECT_TRUE(ValidateGraph(gcs).ok());

  // A later input of the same frame already sees the new cell.
  Frame two;
  two.inputs.resize(2, 2);
  two.inputs << 30, 30, 30.5f, 30;
  two.positions = {{0, 0}, {1, 1}};
  s = gcs.Train(two.inputs, two.positions, 3);
  ASSERT_TRUE(s.ok());
  ASSERT_EQ(s->inserted.size(), 1u);
  EXPECT_EQ(s->winners[1], s->inserted[0]);
}

// ---------------------------------------------------------------- deletion

// First paper, Figure 5. A strip of triangles P0..P5 (0-1-2, 1-2-3, 2-3-4,
// 3-4-5); cell A (6) with five connections B, C, P0, P1, P2; B (7) hangs on
// A and P0, C (8) on A and P2. A is far from everything, so it has the
// highest mean distance to its neighbours.
GcsState Figure5State() {
  return MakeState(
      2, {MakeNode(0, {0, 0}, {1, 2, 6, 7}), MakeNode(1, {1, 1}, {0, 2, 3, 6}),
          MakeNode(2, {2, 0}, {0, 1, 3, 4, 6, 8}),
          MakeNode(3, {3, 1}, {1, 2, 4, 5}), MakeNode(4, {4, 0}, {2, 3, 5}),
          MakeNode(5, {5, 1}, {3, 4}), MakeNode(6, {50, 50}, {0, 1, 2, 7, 8}),
          MakeNode(7, {0, 2}, {0, 6}), MakeNode(8, {2, 2}, {2, 6})});
}

TEST(GrowingCellStructuresTest, DeletionReproducesFigureFive) {
  GcsOptions o = SmallOptions(2);
  auto gcs = FromStateOrDie(o, Figure5State());
  ASSERT_TRUE(ValidateGraph(gcs).ok());
  EXPECT_THAT(gcs.DeleteWorstCell(),
              ElementsAre(NodeId(6), NodeId(7), NodeId(8)));
  EXPECT_THAT(gcs.node_ids(), ElementsAre(NodeId(0), NodeId(1), NodeId(2),
                                          NodeId(3), NodeId(4), NodeId(5)));
  // The rest is intact: its edges among themselves are unchanged.
  const GcsState before = Figure5State();
  for (int i = 0; i < 6; ++i) {
    std::vector<NodeId> kept;
    for (NodeId nb : before.nodes[i].neighbours) {
      if (nb.value() < 6) kept.push_back(nb);
    }
    EXPECT_EQ(gcs.node(NodeId(i))->neighbours, kept) << "cell " << i;
    EXPECT_EQ(gcs.node(NodeId(i))->prototype, before.nodes[i].prototype);
  }
  EXPECT_TRUE(ValidateGraph(gcs).ok());

  // Same through training: deletion every signal, the input on cell 5.
  o.deletion_interval = 1;
  o.lambda = 0;
  o.eps_n = 0;
  auto trained = FromStateOrDie(o, Figure5State());
  Eigen::VectorXf x(2);
  x << 5, 1;
  Frame f = OneRow(x);
  auto s = trained.Train(f.inputs, f.positions, 1);
  ASSERT_TRUE(s.ok());
  EXPECT_THAT(s->removed, ElementsAre(NodeId(6), NodeId(7), NodeId(8)));
  EXPECT_TRUE(ValidateGraph(trained).ok());
}

TEST(GrowingCellStructuresTest, DeletionCascadeRemovesCellsLeftOutOfTriangles) {
  // Figure 5 plus D (9) in triangle A-P0-D and joined to P5: after A goes, D
  // keeps two connections (P0, P5) but no triangle, so Fritzke's rule
  // removes it too.
  GcsState st = Figure5State();
  st.nodes[0].neighbours = {NodeId(1), NodeId(2), NodeId(6), NodeId(7),
                            NodeId(9)};
  st.nodes[5].neighbours = {NodeId(3), NodeId(4), NodeId(9)};
  st.nodes[6].neighbours = {NodeId(0), NodeId(1), NodeId(2),
                            NodeId(7), NodeId(8), NodeId(9)};
  st.nodes.push_back(MakeNode(9, {3, 3}, {0, 5, 6}));
  st.next_id = 10;
  auto gcs = FromStateOrDie(SmallOptions(2), st);
  EXPECT_THAT(gcs.DeleteWorstCell(),
              ElementsAre(NodeId(6), NodeId(7), NodeId(8), NodeId(9)));
  EXPECT_EQ(gcs.size(), 6);
  EXPECT_TRUE(ValidateGraph(gcs).ok());
}

TEST(GrowingCellStructuresTest, DeletionNeverLeavesFewerThanThreeCells) {
  auto triangle = FromStateOrDie(
      SmallOptions(2),
      MakeState(2, {MakeNode(0, {0, 0}, {1, 2}), MakeNode(1, {4, 0}, {0, 2}),
                    MakeNode(2, {0, 40}, {0, 1})}));
  EXPECT_TRUE(triangle.DeleteWorstCell().empty());
  EXPECT_EQ(triangle.size(), 3);
  // Removing 3 from the diamond leaves the triangle 0-1-2.
  auto diamond = FromStateOrDie(SmallOptions(2), InsertionState());
  EXPECT_THAT(diamond.DeleteWorstCell(), ElementsAre(NodeId(3)));
  EXPECT_TRUE(diamond.DeleteWorstCell().empty());
  EXPECT_TRUE(ValidateGraph(diamond).ok());
}

TEST(GrowingCellStructuresTest, MaxNodesDeletesBeforeInserting) {
  GcsOptions o = SmallOptions(8);
  o.lambda = 2;
  o.max_nodes = 15;
  std::mt19937 rng(12);
  GrowingCellStructures gcs(o);
  int removed = 0;
  for (int frame = 0; frame < 40; ++frame) {
    Frame f = RandomFrame(10, 8, rng);
    auto s = gcs.Train(f.inputs, f.positions, frame);
    ASSERT_TRUE(s.ok());
    removed += s->removed.size();
    ASSERT_LE(gcs.size(), 15);
    ASSERT_TRUE(ValidateGraph(gcs).ok());
  }
  EXPECT_GT(removed, 0);
  EXPECT_GE(gcs.size(), 10);
}

// ------------------------------------------------------------- determinism

GcsOptions BusyOptions(int dim) {
  GcsOptions o = SmallOptions(dim);
  o.lambda = 7;
  o.deletion_interval = 23;
  o.max_nodes = 60;
  o.insertion_distance = 1.9;
  o.eps_b = 0.1;
  o.eps_n = 0.01;
  return o;
}

// A network of BusyOptions(dim) trained on `frames` frames of `inputs`
// random inputs each, the i-th at signal time i.
GrowingCellStructures TrainedBusy(int dim, int frames, int inputs,
                                  std::mt19937& rng) {
  GrowingCellStructures net(BusyOptions(dim));
  for (int i = 0; i < frames; ++i) {
    Frame f = RandomFrame(inputs, dim, rng);
    EXPECT_TRUE(net.Train(f.inputs, f.positions, i).ok());
  }
  return net;
}

// x -> R(angle) x + t - x: a rigid correction, as PlaceCorrections gives.
std::function<Eigen::Vector2d(const Eigen::Vector2d&)> RigidDelta(
    double angle, const Eigen::Vector2d& t) {
  const Eigen::Matrix2d r = Eigen::Rotation2Dd(angle).toRotationMatrix();
  return [r, t](const Eigen::Vector2d& x) -> Eigen::Vector2d {
    return Eigen::Vector2d(r * x + t) - x;
  };
}

// The moves two change records hold, the same cell by cell.
void ExpectSameMoves(const GcsChanges& a, const GcsChanges& b) {
  ASSERT_EQ(a.moved.size(), b.moved.size());
  for (size_t k = 0; k < a.moved.size(); ++k) {
    EXPECT_EQ(a.moved[k].first, b.moved[k].first);
    EXPECT_EQ(a.moved[k].second, b.moved[k].second);
  }
}

TEST(GrowingCellStructuresTest, SameFramesGiveBitIdenticalNetworks) {
  for (Neighbourhood nh : {Neighbourhood::kDirect, Neighbourhood::kGaussian}) {
    GcsOptions o = BusyOptions(16);
    o.neighbourhood = nh;
    GrowingCellStructures a(o), b(o);
    std::mt19937 rng(77);
    int inserted = 0, removed = 0;
    for (int frame = 0; frame < 60; ++frame) {
      Frame f = RandomFrame(25, 16, rng);
      auto sa = a.Train(f.inputs, f.positions, frame);
      auto sb = b.Train(f.inputs, f.positions, frame);
      ASSERT_TRUE(sa.ok() && sb.ok());
      EXPECT_EQ(sa->winners, sb->winners);
      inserted += sa->inserted.size();
      removed += sa->removed.size();
    }
    EXPECT_GT(inserted, 20);
    EXPECT_GT(removed, 10);
    ExpectStatesIdentical(a.ExportState(), b.ExportState());
  }
}

TEST(GrowingCellStructuresTest, RestoredStateContinuesBitForBit) {
  for (bool gaussian : {false, true}) {
    GcsOptions o = BusyOptions(16);
    if (gaussian) o.neighbourhood = Neighbourhood::kGaussian;
    o.partner =
        gaussian ? InsertionPartner::kFarthest : InsertionPartner::kNearest;
    std::mt19937 rng(5);
    std::vector<Frame> frames;
    for (int i = 0; i < 80; ++i) frames.push_back(RandomFrame(25, 16, rng));
    GrowingCellStructures straight(o);
    for (int i = 0; i < 40; ++i) {
      ASSERT_TRUE(
          straight.Train(frames[i].inputs, frames[i].positions, i).ok());
    }
    // Restored into a fresh, compact slot layout (the original has holes).
    auto restored = FromStateOrDie(o, straight.ExportState());
    ExpectStatesIdentical(straight.ExportState(), restored.ExportState());
    for (int i = 40; i < 80; ++i) {
      auto sa = straight.Train(frames[i].inputs, frames[i].positions, i);
      auto sb = restored.Train(frames[i].inputs, frames[i].positions, i);
      ASSERT_TRUE(sa.ok() && sb.ok());
      EXPECT_EQ(sa->winners, sb->winners) << "frame " << i;
    }
    ExpectStatesIdentical(straight.ExportState(), restored.ExportState());
  }
}

// A loop closure's moves, worked out off the lock on an export taken
// frames earlier (MovePositions), leave the network exactly as moving every
// cell by the same rule under the lock (MoveNodePosition): the cells
// trained, created or deleted since the export, and the ones not prepared,
// go to the fallback; the others take their prepared move without a lookup.
TEST(GrowingCellStructuresTest, PreparedMovesEqualMovesWorkedOutAtTheEnd) {
  std::mt19937 rng(31);
  GrowingCellStructures live = TrainedBusy(16, 40, 25, rng);
  const auto delta = RigidDelta(0.013, {0.31, -0.07});
  std::vector<GrowingCellStructures::PositionMove> moves =
      live.ExportPositions();
  ASSERT_EQ(static_cast<int>(moves.size()), live.size());
  int unprepared = 0;
  for (size_t k = 0; k < moves.size(); ++k) {
    EXPECT_EQ(live.node(moves[k].id)->position, moves[k].from);
    if (k > 0) EXPECT_GT(moves[k].slot, moves[k - 1].slot);
    if (k % 7 == 3) {  // as a cell without an anchor
      ++unprepared;
      continue;
    }
    moves[k].delta = delta(moves[k].from);
    moves[k].prepared = true;
  }
  // Frames go on meanwhile: cells move, are created and deleted (max_nodes,
  // deletion_interval), and freed slots are reused.
  for (int i = 40; i < 43; ++i) {
    Frame f = RandomFrame(3, 16, rng);
    ASSERT_TRUE(live.Train(f.inputs, f.positions, i).ok());
  }
  live.TakeChanges();
  GrowingCellStructures reference = live;

  int asked = 0;
  const int fell_back = live.MovePositions(
      moves, [&](const Node& n) -> std::optional<Eigen::Vector2d> {
        ++asked;
        return delta(n.position);
      });
  for (NodeId id : reference.node_ids()) {
    ASSERT_TRUE(
        reference.MoveNodePosition(id, delta(reference.node(id)->position))
            .ok());
  }
  EXPECT_EQ(fell_back, asked);
  // Both paths were taken: some cells changed since the export.
  EXPECT_GT(fell_back, unprepared);
  EXPECT_LT(fell_back, live.size());
  ExpectStatesIdentical(live.ExportState(), reference.ExportState());
  // The spatial index and the change tracking followed.
  const WorldBox box{{-50.0, -50.0}, {0.0, 0.0}};
  EXPECT_EQ(live.CellsIn(box), reference.CellsIn(box));
  EXPECT_FALSE(live.CellsIn(box).empty());
  const GcsChanges a = live.TakeChanges();
  EXPECT_EQ(static_cast<int>(a.moved.size()), live.size());
  ExpectSameMoves(a, reference.TakeChanges());
}

// The spatial grid of the moved cells, built off the lock from the export
// (GridAfter), swapped in by MovePositions and corrected there for every
// cell that changed since: moved by the fallback, created in a slot the
// export did not have, gone, or a new cell in a reused slot. It answers
// every query as the grid updated cell by cell does, and holds no cell
// that is gone.
TEST(GrowingCellStructuresTest, PreparedGridSwappedInHoldsEveryCellWhereItIs) {
  std::mt19937 rng(41);
  GrowingCellStructures live = TrainedBusy(16, 40, 25, rng);
  const auto delta = RigidDelta(0.4, {3.1, -2.7});
  std::vector<GrowingCellStructures::PositionMove> moves =
      live.ExportPositions();
  for (size_t k = 0; k < moves.size(); ++k) {
    if (k % 7 == 3) continue;  // as a cell without an anchor
    moves[k].delta = delta(moves[k].from);
    moves[k].prepared = true;
  }
  SpatialGrid grid =
      GrowingCellStructures::GridAfter(moves, live.index_bucket());
  EXPECT_EQ(grid.size(), static_cast<int>(moves.size()));
  // Frames go on meanwhile, and cells are deleted with their slots left
  // empty; then the slots are compared with the export.
  for (int i = 40; i < 46; ++i) {
    Frame f = RandomFrame(4, 16, rng);
    ASSERT_TRUE(live.Train(f.inputs, f.positions, i).ok());
  }
  ASSERT_FALSE(live.DeleteWorstCell().empty());
  std::set<int> exported_slots;
  std::map<int, NodeId> exported_id;
  for (const auto& m : moves) {
    exported_slots.insert(m.slot);
    exported_id[m.slot] = m.id;
  }
  // The slots now: ExportPositions lists the live ones.
  int reused = 0, fresh_slot = 0;
  std::set<int> live_slots;
  for (const auto& m : live.ExportPositions()) {
    live_slots.insert(m.slot);
    if (!exported_slots.count(m.slot)) {
      ++fresh_slot;
    } else if (exported_id[m.slot] != m.id) {
      ++reused;
    }
  }
  int emptied = 0;
  for (int slot : exported_slots) emptied += live_slots.count(slot) ? 0 : 1;
  ASSERT_GT(emptied, 0);
  ASSERT_GT(fresh_slot + reused, 0);
  GrowingCellStructures reference = live;

  const auto fallback = [&](const Node& n) -> std::optional<Eigen::Vector2d> {
    return delta(n.position);
  };
  const int fell_back = live.MovePositions(moves, fallback, &grid);
  EXPECT_EQ(reference.MovePositions(moves, fallback), fell_back);
  EXPECT_GT(fell_back, 0);
  ExpectStatesIdentical(live.ExportState(), reference.ExportState());
  // The old grid is handed back: the cells as they were before the move.
  EXPECT_EQ(grid.size(), live.size());
  // Every cell where it is, and nothing else, at any box size.
  const WorldBox everything{{-1e6, -1e6}, {1e6, 1e6}};
  EXPECT_EQ(live.CellsIn(everything), live.node_ids());
  for (NodeId id : live.node_ids()) {
    const Eigen::Vector2d p = live.node(id)->position;
    const std::vector<NodeId> near = live.CellsIn(WorldBox::Around(p, 1e-9));
    EXPECT_TRUE(std::find(near.begin(), near.end(), id) != near.end())
        << "cell " << id.value();
    for (double radius : {0.3, 2.0, 9.0}) {
      EXPECT_EQ(live.CellsIn(WorldBox::Around(p, radius)),
                reference.CellsIn(WorldBox::Around(p, radius)))
          << "cell " << id.value() << " radius " << radius;
    }
  }
  ExpectSameMoves(live.TakeChanges(), reference.TakeChanges());
  // Later moves keep the swapped-in grid up to date as any other.
  const NodeId first = live.node_ids().front();
  ASSERT_TRUE(live.MoveNodePosition(first, {0.5, 0.5}).ok());
  ASSERT_TRUE(reference.MoveNodePosition(first, {0.5, 0.5}).ok());
  EXPECT_EQ(live.CellsIn(WorldBox::Around(live.node(first)->position, 1.0)),
            reference.CellsIn(
                WorldBox::Around(reference.node(first)->position, 1.0)));
}

// A grid in other buckets than the network's is not swapped in: the cells
// are re-filed one by one, as without one.
TEST(GrowingCellStructuresTest, PreparedGridOfOtherBucketsIsNotUsed) {
  std::mt19937 rng(43);
  GrowingCellStructures live = TrainedBusy(8, 10, 20, rng);
  std::vector<GrowingCellStructures::PositionMove> moves =
      live.ExportPositions();
  for (auto& m : moves) {
    m.delta = {1.25, -0.5};
    m.prepared = true;
  }
  SpatialGrid grid =
      GrowingCellStructures::GridAfter(moves, 3.0 * live.index_bucket());
  const int before = grid.size();
  live.MovePositions(
      moves, [](const Node&) { return std::optional<Eigen::Vector2d>(); },
      &grid);
  EXPECT_EQ(grid.size(), before);
  EXPECT_EQ(grid.bucket_m(), 3.0 * live.index_bucket());  // not swapped
  for (NodeId id : live.node_ids()) {
    const std::vector<NodeId> near =
        live.CellsIn(WorldBox::Around(live.node(id)->position, 1e-9));
    EXPECT_TRUE(std::find(near.begin(), near.end(), id) != near.end());
  }
}

// Eq. 5's q and the deletion victim come from ordered sets kept up to date
// across calls; a network restored before every frame builds them afresh
// from every cell (which picks what a scan of every cell picks), so the two
// agree only if the upkeep is right. Insertion and deletion run several
// times per frame, and max_nodes deletes before insertions.
TEST(GrowingCellStructuresTest, KeptIndexesPickWhatAFreshScanPicks) {
  for (Neighbourhood nh : {Neighbourhood::kDirect, Neighbourhood::kGaussian}) {
    GcsOptions o = BusyOptions(8);
    o.neighbourhood = nh;
    o.lambda = 3;
    o.deletion_interval = 5;
    o.max_nodes = 40;
    std::mt19937 rng(12);
    GrowingCellStructures kept(o);
    GcsState fresh_state = kept.ExportState();
    int inserted = 0, removed = 0;
    for (int i = 0; i < 60; ++i) {
      Frame f = RandomFrame(15, 8, rng);
      auto fresh = FromStateOrDie(o, fresh_state);
      auto sa = kept.Train(f.inputs, f.positions, i);
      auto sb = fresh.Train(f.inputs, f.positions, i);
      ASSERT_TRUE(sa.ok() && sb.ok());
      ASSERT_EQ(sa->winners, sb->winners) << "frame " << i;
      ASSERT_EQ(sa->inserted, sb->inserted) << "frame " << i;
      ASSERT_EQ(sa->removed, sb->removed) << "frame " << i;
      inserted += static_cast<int>(sa->inserted.size());
      removed += static_cast<int>(sa->removed.size());
      fresh_state = fresh.ExportState();
    }
    ExpectStatesIdentical(kept.ExportState(), fresh_state);
    EXPECT_GT(inserted, 100);
    EXPECT_GT(removed, 100);
  }
}

// The decay scale is kept across Train calls and folded only when it
// underflows; a network restored with a scale below 1, and one that folds
// after the restore, go on bit for bit (with beta = 0.5 the scale falls
// below 1e-100 every 333 signals, so it folds three times here).
TEST(GrowingCellStructuresTest, KeptCounterScaleFoldsOnUnderflowOnly) {
  GcsOptions o = BusyOptions(8);
  o.beta = 0.5;
  std::mt19937 rng(6);
  std::vector<Frame> frames;
  for (int i = 0; i < 60; ++i) frames.push_back(RandomFrame(20, 8, rng));
  GrowingCellStructures straight(o);
  for (int i = 0; i < 10; ++i) {
    ASSERT_TRUE(straight.Train(frames[i].inputs, frames[i].positions, i).ok());
  }
  const GcsState mid = straight.ExportState();
  EXPECT_LT(mid.counter_scale, 1e-10);  // 200 signals, not folded yet
  EXPECT_GE(mid.counter_scale, 1e-100);
  auto restored = FromStateOrDie(o, mid);
  for (int i = 10; i < 60; ++i) {
    ASSERT_TRUE(straight.Train(frames[i].inputs, frames[i].positions, i).ok());
    ASSERT_TRUE(restored.Train(frames[i].inputs, frames[i].positions, i).ok());
  }
  const GcsState end = straight.ExportState();
  EXPECT_GE(end.counter_scale, 1e-100);
  ExpectStatesIdentical(end, restored.ExportState());
  for (const Node& n : end.nodes) {
    EXPECT_EQ(straight.SignalCounter(n.id),
              n.signal_counter * end.counter_scale);
  }
}

// Training defers the norms of moved prototypes, their Node copies and the
// staleness of mean neighbour distances; a network restored from its state
// has none of that history, so every query and the deletion rule must agree
// with it.
TEST(GrowingCellStructuresTest, DeferredRefreshesMatchARestoredNetwork) {
  for (Neighbourhood nh : {Neighbourhood::kDirect, Neighbourhood::kGaussian}) {
    GcsOptions o = SmallOptions(16);
    o.neighbourhood = nh;
    o.lambda = 0;
    o.insertion_distance = 1.9;
    o.eps_b = 0.5;
    o.eps_n = 0.05;  // neighbours move too
    GrowingCellStructures trained(o);
    std::mt19937 rng(21);
    // Grows by the distance rule: inputs this spread out become cells.
    for (int frame = 0; frame < 10; ++frame) {
      Frame f = RandomFrame(25, 16, rng, 4.0f);
      ASSERT_TRUE(trained.Train(f.inputs, f.positions, frame).ok());
    }
    ASSERT_GT(trained.size(), 100);
    // Fills the mean-distance cache; the frames after it must mark what
    // they move as stale.
    ASSERT_FALSE(trained.DeleteWorstCell().empty());
    // Inputs 1.2 from a cell, within the insertion distance: cells mostly
    // just move (by 0.6 for a winner), with no edge change to mark them.
    std::normal_distribution<float> normal;
    for (int frame = 10; frame < 20; ++frame) {
      const std::vector<NodeId> ids = trained.node_ids();
      Frame f = RandomFrame(25, 16, rng);
      for (int i = 0; i < 25; ++i) {
        Eigen::VectorXf dir(16);
        for (int j = 0; j < 16; ++j) dir[j] = normal(rng);
        f.inputs.row(i) = (trained.node(ids[rng() % ids.size()])->prototype +
                           1.2f * dir.normalized())
                              .transpose();
      }
      ASSERT_TRUE(trained.Train(f.inputs, f.positions, frame).ok());
    }
    auto restored = FromStateOrDie(o, trained.ExportState());
    trained.ForEachNode([&](const Node& n) {
      const Node* r = restored.node(n.id);
      ASSERT_NE(r, nullptr);
      EXPECT_EQ(n.prototype, r->prototype);
    });
    const Frame probe = RandomFrame(40, 16, rng, 4.0f);
    const auto a = trained.FindBestMatches(probe.inputs);
    const auto b = restored.FindBestMatches(probe.inputs);
    for (size_t i = 0; i < a.size(); ++i) {
      EXPECT_EQ(a[i].best, b[i].best) << "query " << i;
      EXPECT_EQ(a[i].best_distance2, b[i].best_distance2) << "query " << i;
      EXPECT_EQ(a[i].second, b[i].second) << "query " << i;
    }
    // The restored network computes every mean distance afresh.
    for (int k = 0; k < 20; ++k) {
      EXPECT_EQ(trained.DeleteWorstCell(), restored.DeleteWorstCell())
          << "deletion " << k;
    }
    ExpectStatesIdentical(trained.ExportState(), restored.ExportState());
  }
}

TEST(GrowingCellStructuresTest, FromStateRejectsBadStates) {
  GcsOptions o = SmallOptions(2);
  GcsState st = InsertionState();
  st.dimension = 3;
  EXPECT_EQ(GrowingCellStructures::FromState(o, st).status().code(),
            absl::StatusCode::kInvalidArgument);
  st = InsertionState();
  st.next_id = 3;
  EXPECT_EQ(GrowingCellStructures::FromState(o, st).status().code(),
            absl::StatusCode::kInvalidArgument);
  st = InsertionState();
  std::swap(st.nodes[0], st.nodes[1]);
  EXPECT_EQ(GrowingCellStructures::FromState(o, st).status().code(),
            absl::StatusCode::kInvalidArgument);
  st = InsertionState();
  st.nodes[2].prototype[1] = std::numeric_limits<float>::infinity();
  EXPECT_EQ(GrowingCellStructures::FromState(o, st).status().code(),
            absl::StatusCode::kInvalidArgument);
  // A damaged checkpoint's next_id (stored_map_fuzzer: INT64_MAX, which
  // the next inserted cell's next_id_++ overflowed) or a negative cell id.
  st = InsertionState();
  st.next_id = std::numeric_limits<int64_t>::max();
  EXPECT_EQ(GrowingCellStructures::FromState(o, st).status().code(),
            absl::StatusCode::kInvalidArgument);
  st.next_id = (int64_t{1} << 62) + 1;  // FromState's bound, plus one
  EXPECT_EQ(GrowingCellStructures::FromState(o, st).status().code(),
            absl::StatusCode::kInvalidArgument);
  st.next_id = -1;
  EXPECT_EQ(GrowingCellStructures::FromState(o, st).status().code(),
            absl::StatusCode::kInvalidArgument);
  st = InsertionState();
  st.nodes[0].id = NodeId(-1);
  EXPECT_EQ(GrowingCellStructures::FromState(o, st).status().code(),
            absl::StatusCode::kInvalidArgument);
  st = InsertionState();
  st.next_id = int64_t{1} << 62;
  EXPECT_TRUE(GrowingCellStructures::FromState(o, st).ok());
  st = InsertionState();
  st.nodes[3].neighbours = {NodeId(2)};
  EXPECT_EQ(GrowingCellStructures::FromState(o, st).status().code(),
            absl::StatusCode::kFailedPrecondition);
  // Restored cells keep their ids; new ones continue from next_id.
  st = InsertionState();
  st.next_id = 40;
  GcsOptions grow = o;
  grow.lambda = 1;
  auto g = FromStateOrDie(grow, st);
  Frame f = OneRow(Eigen::Vector2f(20, 20));
  auto s = g.Train(f.inputs, f.positions, 1);
  ASSERT_TRUE(s.ok());
  EXPECT_THAT(s->inserted, ElementsAre(NodeId(40)));
}

}  // namespace
}  // namespace topomap::gcs

// ------------------------------------------------------- change tracking

namespace topomap::gcs {
namespace {

// `base` with `changes` applied as storage applies a checkpoint delta:
// every fold on the cells kept, then the removed cells out and the changed
// ones in.
GcsState Apply(GcsState base, const GcsChanges& changes) {
  for (double fold : changes.counter_folds) {
    for (Node& n : base.nodes) n.signal_counter *= fold;
  }
  std::map<int64_t, Node> by_id;
  for (Node& n : base.nodes) by_id[n.id.value()] = std::move(n);
  for (NodeId id : changes.removed) by_id.erase(id.value());
  for (const auto& [id, position] : changes.moved) {
    EXPECT_TRUE(by_id.count(id.value())) << id;
    by_id[id.value()].position = position;
  }
  for (const Node& n : changes.changed) by_id[n.id.value()] = n;
  GcsState out;
  out.dimension = changes.dimension;
  out.next_id = changes.next_id;
  out.signals = changes.signals;
  out.counter_scale = changes.counter_scale;
  for (auto& [id, n] : by_id) out.nodes.push_back(std::move(n));
  // Edges as storage keeps them: (a, b) rows owned by a, so a cell kept
  // unchanged gets its edges from the rows of its neighbours.
  std::map<int64_t, std::set<int64_t>> adjacency;
  for (const Node& n : out.nodes) {
    for (NodeId nb : n.neighbours) {
      if (nb.value() > n.id.value()) {
        adjacency[n.id.value()].insert(nb.value());
        adjacency[nb.value()].insert(n.id.value());
      }
    }
  }
  for (Node& n : out.nodes) {
    n.neighbours.clear();
    for (int64_t nb : adjacency[n.id.value()])
      n.neighbours.push_back(NodeId(nb));
  }
  return out;
}

// Many rounds of training, deletions (max_nodes, deletion_interval),
// position moves and counter folds (beta = 0.5 underflows the lazy scale
// every ~330 signals): each round's changes applied to the previous
// round's state give the new state bit for bit, while the changes stay a
// part of the network.
TEST(GrowingCellStructuresTest, ChangesAppliedToTheLastStateGiveTheNewOne) {
  for (double beta : {0.0005, 0.5}) {
    SCOPED_TRACE(beta);
    GcsOptions o = BusyOptions(8);
    o.beta = beta;
    std::mt19937 rng(31);
    GrowingCellStructures gcs(o);
    GcsState last = gcs.ExportState();
    int folds = 0, removed = 0, rounds_smaller = 0, moves = 0, moved_rounds = 0;
    for (int round = 0; round < 30; ++round) {
      for (int i = 0; i < 3; ++i) {
        // Every third round is one input: a change smaller than the map.
        Frame f = RandomFrame(round % 3 == 2 ? 1 : 12, 8, rng);
        auto s = gcs.Train(f.inputs, f.positions, round * 3 + i);
        ASSERT_TRUE(s.ok());
        removed += static_cast<int>(s->removed.size());
      }
      if (round % 4 == 1 && gcs.size() > 0) {
        // As a loop closure does: every cell, some by nothing.
        for (NodeId id : gcs.node_ids()) {
          const double d = id.value() % 3 == 0 ? 0.0 : 0.125 * round;
          ASSERT_TRUE(gcs.MoveNodePosition(id, {d, -d}).ok());
        }
        moved_rounds += 1;
      }
      if (round % 7 == 3) gcs.DeleteWorstCell();
      const int pending = gcs.changes_pending();
      GcsChanges changes = gcs.TakeChanges();
      EXPECT_EQ(gcs.changes_pending(), 0);
      EXPECT_LE(changes.changed.size() + changes.removed.size(),
                static_cast<size_t>(pending));
      EXPECT_TRUE(std::is_sorted(
          changes.changed.begin(), changes.changed.end(),
          [](const Node& a, const Node& b) { return a.id < b.id; }));
      folds += static_cast<int>(changes.counter_folds.size());
      moves += static_cast<int>(changes.moved.size());
      rounds_smaller += static_cast<int>(changes.changed.size()) < gcs.size();
      const GcsState now = gcs.ExportState();
      ExpectStatesIdentical(now, Apply(last, changes));
      last = now;
    }
    EXPECT_GT(removed, 0);
    EXPECT_GT(rounds_smaller, 0);  // a change is not always the whole map
    EXPECT_GT(moved_rounds, 0);
    EXPECT_GT(moves, 0);  // cells only moved are sent as positions
    if (beta == 0.5) {
      EXPECT_GT(folds, 0);
    }
  }
}

// A restored network starts with nothing changed.
TEST(GrowingCellStructuresTest, FromStateStartsWithNoChanges) {
  GcsOptions o = BusyOptions(8);
  std::mt19937 rng(5);
  GrowingCellStructures gcs(o);
  Frame f = RandomFrame(30, 8, rng);
  ASSERT_TRUE(gcs.Train(f.inputs, f.positions, 0).ok());
  EXPECT_GT(gcs.changes_pending(), 0);
  auto restored = FromStateOrDie(o, gcs.ExportState());
  EXPECT_EQ(restored.changes_pending(), 0);
  GcsChanges none = restored.TakeChanges();
  EXPECT_TRUE(none.changed.empty());
  EXPECT_TRUE(none.removed.empty());
  EXPECT_EQ(none.next_id, gcs.next_id().value());
}

}  // namespace
}  // namespace topomap::gcs
