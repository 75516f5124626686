#include "core/gcs/gcs_validator.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <random>
#include <set>

#include "core/gcs/gcs_test_util.h"
#include "core/gcs/growing_cell_structures.h"

namespace topomap::gcs {
namespace {

using ::testing::HasSubstr;
using testing_util::MakeNode;

// Two triangles sharing the edge 1-2: 0-1-2 and 1-2-3.
std::vector<Node> Diamond() {
  return {MakeNode(0, {0, 0}, {1, 2}), MakeNode(1, {1, 0}, {0, 2, 3}),
          MakeNode(2, {0, 1}, {0, 1, 3}), MakeNode(3, {1, 1}, {1, 2})};
}

TEST(ValidateCellGraphTest, AcceptsTrianglesAndSmallGraphs) {
  EXPECT_TRUE(ValidateCellGraph(2, Diamond()).ok());
  EXPECT_TRUE(ValidateCellGraph(2, std::vector<Node>{}).ok());
  // Fewer than three cells need no triangle.
  EXPECT_TRUE(
      ValidateCellGraph(2, {MakeNode(0, {0, 0}, {1}), MakeNode(1, {1, 0}, {0})})
          .ok());
}

TEST(ValidateCellGraphTest, ReportsEachKindOfViolation) {
  struct Case {
    const char* what;
    std::vector<Node> nodes;
  };
  std::vector<Case> cases;
  {
    auto n = Diamond();
    n[3].neighbours = {NodeId(1)};  // 2 still lists 3
    cases.push_back({"not symmetric", n});
  }
  {
    auto n = Diamond();
    n[0].neighbours = {NodeId(0), NodeId(1), NodeId(2)};
    cases.push_back({"self-loop", n});
  }
  {
    auto n = Diamond();
    n[0].neighbours = {NodeId(1), NodeId(1), NodeId(2)};
    cases.push_back({"duplicate edge", n});
  }
  {
    auto n = Diamond();
    n[0].neighbours = {NodeId(2), NodeId(1)};
    cases.push_back({"not ascending", n});
  }
  {
    auto n = Diamond();
    n[3].neighbours = {NodeId(1), NodeId(2), NodeId(9)};
    cases.push_back({"missing cell 9", n});
  }
  {
    auto n = Diamond();
    n[2].prototype.resize(3);
    cases.push_back({"prototype has 3", n});
  }
  {
    auto n = Diamond();
    n.push_back(n[0]);
    cases.push_back({"duplicate cell id", n});
  }
  {
    // A path 0-1-2-3 has no triangle.
    cases.push_back({"not part of any triangle",
                     {MakeNode(0, {0, 0}, {1}), MakeNode(1, {1, 0}, {0, 2}),
                      MakeNode(2, {0, 1}, {1, 3}), MakeNode(3, {1, 1}, {2})}});
  }
  for (const Case& c : cases) {
    const absl::Status s = ValidateCellGraph(2, c.nodes);
    EXPECT_EQ(s.code(), absl::StatusCode::kFailedPrecondition) << c.what;
    EXPECT_THAT(std::string(s.message()), HasSubstr(c.what));
  }
}

TEST(ValidateCellGraphTest, FromStateRejectsBrokenGraphs) {
  GcsOptions options;
  options.dimension = 2;
  auto nodes = Diamond();
  nodes[3].neighbours = {NodeId(1)};
  EXPECT_EQ(GrowingCellStructures::FromState(options,
                                             testing_util::MakeState(2, nodes))
                .status()
                .code(),
            absl::StatusCode::kFailedPrecondition);
  auto ok = GrowingCellStructures::FromState(
      options, testing_util::MakeState(2, Diamond()));
  ASSERT_TRUE(ok.ok()) << ok.status();
  EXPECT_TRUE(ValidateGraph(*ok).ok());
}

// Clustered data so that the second paper's distance rule fires sometimes
// and the lambda rule the rest of the time.
testing_util::Frame ClusteredFrame(int rows, int dim, std::mt19937& rng) {
  std::uniform_int_distribution<int> pick(0, 9);
  std::normal_distribution<float> noise(0.0f, 0.3f);
  std::uniform_real_distribution<double> pos(-20.0, 20.0);
  testing_util::Frame f;
  f.inputs.resize(rows, dim);
  for (int i = 0; i < rows; ++i) {
    const int c = pick(rng);
    for (int j = 0; j < dim; ++j) {
      f.inputs(i, j) = static_cast<float>((c * 7 + j * 3) % 10) + noise(rng);
    }
    f.positions.emplace_back(pos(rng), pos(rng));
  }
  return f;
}

TEST(ValidatorStressTest, HoldsThroughTenThousandRandomOperations) {
  std::mt19937 rng(2024);
  int operations = 0;
  for (int config = 0; config < 4; ++config) {
    GcsOptions o;
    o.dimension = 8;
    o.lambda = 3 + config;
    o.max_nodes = 12 + 6 * config;
    o.deletion_interval = 11 + config;
    o.partner =
        config % 2 ? InsertionPartner::kFarthest : InsertionPartner::kNearest;
    o.neighbourhood =
        config / 2 ? Neighbourhood::kGaussian : Neighbourhood::kDirect;
    o.insertion_distance = config % 3 == 0 ? 0.0 : 2.5;
    o.position_update =
        config % 2 ? PositionUpdate::kAdaptive : PositionUpdate::kRunningMean;
    o.eps_b = 0.2;
    o.eps_n = 0.02;
    GrowingCellStructures gcs(o);
    std::set<NodeId> ever;
    int64_t highest = -1;
    int inserted = 0, removed = 0;
    for (int step = 0; step < 1200; ++step) {
      SCOPED_TRACE(::testing::Message()
                   << "config " << config << " step " << step);
      const int kind = static_cast<int>(rng() % 10);
      if (kind < 7 || gcs.size() < 3) {
        std::uniform_int_distribution<int> rows(1, 12);
        const auto f = ClusteredFrame(rows(rng), o.dimension, rng);
        auto s = gcs.Train(f.inputs, f.positions, step);
        ASSERT_TRUE(s.ok()) << s.status();
        for (NodeId id : s->inserted) {
          EXPECT_GT(id.value(), highest) << "ids increase, never reused";
          highest = id.value();
          ever.insert(id);
        }
        inserted += s->inserted.size();
        removed += s->removed.size();
        operations += s->signals + s->inserted.size() + s->removed.size();
      } else if (kind == 7) {
        const auto f = ClusteredFrame(5, o.dimension, rng);
        const int before = gcs.size();
        ASSERT_TRUE(
            gcs.Train(f.inputs, f.positions, step, TrainMode::kAdaptOnly).ok());
        EXPECT_EQ(gcs.size(), before);
        operations += 5;
      } else if (kind == 8) {
        const auto gone = gcs.DeleteWorstCell();
        removed += gone.size();
        operations += gone.size();
      } else {
        // Round trip through the persisted state.
        auto restored = GrowingCellStructures::FromState(o, gcs.ExportState());
        ASSERT_TRUE(restored.ok()) << restored.status();
        gcs = *std::move(restored);
      }
      ASSERT_TRUE(ValidateGraph(gcs).ok()) << ValidateGraph(gcs);
      ASSERT_LE(gcs.size(), o.max_nodes);
      ASSERT_GE(gcs.size(), std::min<int>(3, ever.size()));
    }
    // Every rule really ran.
    EXPECT_GT(inserted, 100) << "config " << config;
    EXPECT_GT(removed, 50) << "config " << config;
  }
  EXPECT_GE(operations, 10000);
}

}  // namespace
}  // namespace topomap::gcs
