// Global search through the approximate index (docs/ARCHITECTURE.md,
// "Global search"): Localize with no pose goes through each sensor map's
// HNSW index; Apply, which changes the map, never reads an index: it scores
// the cells SearchGlobally found for the frame before it, or scans exactly.
#include <gtest/gtest.h>

#include <cstring>
#include <opencv2/core.hpp>
#include <random>
#include <string>

#include "core/engine/map_state.h"
#include "core/engine/snapshot_test_util.h"
#include "core/testing/image_encoding.h"
#include "core/testing/synthetic_seabed.h"
#include "core/testing/trajectories.h"

namespace topomap::engine {
namespace {

constexpr double kMpp = 0.005;
constexpr int kSurvey = 6;
constexpr int kLooks = 8;

CameraModel Camera() { return CameraModel::FromMetresPerPixel(320, 240, kMpp); }

FrameInput Frame(const std::string& vehicle, int64_t seq) {
  FrameInput f;
  f.map = MapId("global");
  f.vehicle = VehicleId(vehicle);
  f.sequence = seq;
  f.timestamp_us = (seq + 1) * 33'366;
  return f;
}

class MapStateGlobalSearchTest : public ::testing::Test {
 protected:
  void SetUp() override {
    cv::setNumThreads(1);
    testing::SeabedOptions options;
    options.width_px = 2048;
    options.height_px = 2048;
    options.metres_per_pixel = kMpp;
    options.data_dir = TOPOMAP_OPENCV_DATA_DIR;
    auto seabed = testing::SyntheticSeabed::Create(options);
    ASSERT_TRUE(seabed.ok()) << seabed.status();
    auto state = MapState::Create(MapId("global"), MapOptions());
    ASSERT_TRUE(state.ok()) << state.status();
    state_ = *std::move(state);
    ASSERT_TRUE(
        state_->AddSensor(SensorConfig::Camera(SensorId("cam"), Camera()))
            .ok());
    const std::vector<Pose2d> truth =
        testing::LoopTrajectory({5.0, 5.0}, 1.5, 100, 1);
    for (int k = 0; k < kSurvey; ++k) {
      FrameInput f = Frame("surveyor", k);
      if (k == 0) f.pose_prior = truth[0];
      ASSERT_TRUE(
          state_->Apply(f, {Perceive(*seabed, truth[k])}, nullptr).ok());
    }
    // Looks at the surveyed stretch from other headings: no frame the map
    // was built from.
    std::mt19937 rng(7);
    std::uniform_real_distribution<double> along(0.0, kSurvey - 1);
    std::uniform_real_distribution<double> turn(-1.0, 1.0);
    for (int k = 0; k < kLooks; ++k) {
      const double u = along(rng);
      const Pose2d& a = truth[static_cast<int>(u)];
      const Pose2d& b = truth[static_cast<int>(u) + 1];
      const double t = u - static_cast<int>(u);
      looks_.push_back({a.x + t * (b.x - a.x), a.y + t * (b.y - a.y),
                        WrapAngle(a.heading + turn(rng))});
      seen_.push_back(Perceive(*seabed, looks_.back()));
    }
  }

  Perception Perceive(const testing::SyntheticSeabed& seabed,
                      const Pose2d& at) {
    SensorObservation obs;
    obs.sensor = SensorId("cam");
    obs.image = testing::EncodePng(seabed.Render(at, Camera()));
    auto p = state_->sensor(SensorId("cam"))->pipeline->Perceive(obs);
    EXPECT_TRUE(p.ok()) << p.status();
    return *std::move(p);
  }

  const gcs::GrowingCellStructures& network() const {
    return state_->sensor(SensorId("cam"))->gcs;
  }

  std::unique_ptr<MapState> state_;
  std::vector<Pose2d> looks_;
  std::vector<Perception> seen_;
};

// The index's recall on real SIFT: the descriptors whose exact best cell
// is a localisation candidate (within max_descriptor_distance) mostly get
// the same cell from the index, and every frame the exact search places
// is placed at the same spot through the index.
TEST_F(MapStateGlobalSearchTest, TheIndexFindsWhatTheExactSearchFinds) {
  state_->SetAnnMinCellsForTesting(0);
  const gcs::GrowingCellStructures& map = network();
  ASSERT_GT(map.size(), 300);
  const localization::LocalizerOptions& lo =
      state_->sensor(SensorId("cam"))->config.localizer;
  const float max_d2 = static_cast<float>(lo.max_descriptor_distance *
                                          lo.max_descriptor_distance);
  int candidates = 0, same = 0, placed = 0;
  for (int k = 0; k < kLooks; ++k) {
    const Perception& p = seen_[k];
    const auto exact = map.FindBestMatches(p.features.descriptors);
    const auto indexed = map.FindBestMatchesIndexed(p.features.descriptors);
    ASSERT_EQ(exact.size(), indexed.size());
    for (size_t i = 0; i < exact.size(); ++i) {
      if (exact[i].best_distance2 > max_d2) continue;
      ++candidates;
      if (indexed[i].best == exact[i].best) {
        ++same;
        EXPECT_EQ(indexed[i].best_distance2, exact[i].best_distance2);
      }
    }
    auto e = localization::Localize(map, p.features.descriptors, p.offsets,
                                    std::nullopt, lo);
    auto a = localization::Localize(map, p.features.descriptors, p.offsets,
                                    std::nullopt, lo, gcs::kAnyNode,
                                    localization::GlobalSearch::kIndexed);
    if (!e.ok()) continue;
    ++placed;
    ASSERT_TRUE(a.ok()) << k << ": " << a.status();
    EXPECT_LT(Distance(a->pose, e->pose), 0.5) << k;
    EXPECT_LT(Distance(a->pose, looks_[k]), 0.05) << k;
  }
  EXPECT_TRUE(map.ann_index_built());
  ASSERT_GT(candidates, 500);
  EXPECT_GE(same, 0.95 * candidates) << same << " of " << candidates;
  EXPECT_GE(placed, kLooks * 3 / 4);
}

// Localize (the rpc's path, no pose) goes through the index on a large
// enough map, before and after a restore (which builds its own index).
TEST_F(MapStateGlobalSearchTest, LocalizeUsesTheIndexAboveItsCellCount) {
  // This map is far below kAnnMinCells: the exact scan, no index.
  auto small = state_->Localize({seen_[0]}, std::nullopt);
  ASSERT_TRUE(small.ok()) << small.status();
  EXPECT_FALSE(network().ann_index_built());
  state_->SetAnnMinCellsForTesting(0);
  auto restored = MapState::FromSnapshot(state_->Export());
  ASSERT_TRUE(restored.ok()) << restored.status();
  (*restored)->SetAnnMinCellsForTesting(0);
  // Over the count but not built yet: Localize scans exactly, asks for the
  // index, and does not build it (that is done off the lock).
  bool wanted = false;
  auto unbuilt = state_->Localize({seen_[0]}, std::nullopt, &wanted);
  ASSERT_TRUE(unbuilt.ok()) << unbuilt.status();
  EXPECT_TRUE(wanted);
  EXPECT_FALSE(network().ann_index_built());
  EXPECT_TRUE(SameBits(unbuilt->pose.x, small->pose.x));
  EXPECT_TRUE(SameBits(unbuilt->pose.y, small->pose.y));
  EXPECT_TRUE(state_->GlobalIndexWanted());
  state_->BuildGlobalIndexes();
  (*restored)->BuildGlobalIndexes();
  EXPECT_FALSE(state_->GlobalIndexWanted());
  for (int k = 0; k < kLooks; ++k) {
    auto live = state_->Localize({seen_[k]}, std::nullopt);
    auto again = (*restored)->Localize({seen_[k]}, std::nullopt);
    ASSERT_EQ(live.ok(), again.ok()) << k;
    if (!live.ok()) continue;
    EXPECT_LT(Distance(live->pose, looks_[k]), 0.05) << k;
    EXPECT_LT(Distance(live->pose, again->pose), 0.5) << k;
  }
  EXPECT_TRUE(network().ann_index_built());
  EXPECT_TRUE((*restored)->sensor(SensorId("cam"))->gcs.ann_index_built());
}

// Apply changes the map, and a replay after a restore must reproduce it bit
// for bit: it never asks the index, whose answer depends on its history.
// A new vehicle (searched for over the whole map) is found by the exact
// scan, and no index is built.
TEST_F(MapStateGlobalSearchTest, ApplyRelocalisesANewVehicleExactly) {
  state_->SetAnnMinCellsForTesting(0);
  auto r = state_->Apply(Frame("newcomer", 0), {seen_[0]}, nullptr);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_TRUE(r->localized);
  EXPECT_LT(Distance(r->corrected_pose, looks_[0]), 0.05);
  EXPECT_FALSE(network().ann_index_built());
}

void ExpectSameState(const MapState& a, const MapState& b) {
  ExpectSameSnapshot(a.Export(), b.Export());
}

// A tracked vehicle is not searched for: SearchGlobally proposes nothing,
// and nothing on a map below the index's cell count either.
TEST_F(MapStateGlobalSearchTest, SearchGloballyLeavesTrackedVehiclesAlone) {
  FrameInput tracked = Frame("surveyor", kSurvey);
  EXPECT_FALSE(state_->SearchGlobally(tracked, {seen_[0]}).has_value());
  // A newcomer on a map below kAnnMinCells: the exact scan, no index.
  EXPECT_FALSE(
      state_->SearchGlobally(Frame("newcomer", 0), {seen_[0]}).has_value());
  EXPECT_FALSE(network().ann_index_built());
  state_->SetAnnMinCellsForTesting(0);
  EXPECT_FALSE(state_->SearchGlobally(tracked, {seen_[0]}).has_value());
  FrameInput placed = Frame("newcomer", 0);
  placed.pose_prior = looks_[0];
  EXPECT_FALSE(state_->SearchGlobally(placed, {seen_[0]}).has_value());
  EXPECT_FALSE(network().ann_index_built());
}

// A new vehicle on a map over the index's cell count: SearchGlobally finds
// its cells through the index (two per descriptor), Apply places it from
// them where the exact scan does, and the same frame applied to the state
// restored from before it (a replay) gives the same result and state bit
// for bit without building an index.
TEST_F(MapStateGlobalSearchTest, ApplyScoresTheIndexsCellsAndReplaysThem) {
  auto exact = MapState::FromSnapshot(state_->Export());
  auto replay = MapState::FromSnapshot(state_->Export());
  ASSERT_TRUE(exact.ok() && replay.ok());
  state_->SetAnnMinCellsForTesting(0);
  (*replay)->SetAnnMinCellsForTesting(0);  // it may; Apply must not
  // Until the index is built (off the lock, MapEngine) a new vehicle gets
  // no cells, and Apply scans exactly.
  bool wanted = false;
  EXPECT_FALSE(state_->SearchGlobally(Frame("newcomer", 0), {seen_[0]}, &wanted)
                   .has_value());
  EXPECT_TRUE(wanted);
  EXPECT_FALSE(network().ann_index_built());
  state_->BuildGlobalIndexes();
  int relocalised = 0;
  for (int k = 0; k < kLooks; ++k) {
    SCOPED_TRACE(k);
    FrameInput f = Frame("newcomer" + std::to_string(k), 0);
    std::optional<GlobalCandidates> found =
        state_->SearchGlobally(f, {seen_[k]});
    ASSERT_TRUE(found.has_value());
    ASSERT_EQ(found->cells.size(), 1u);
    EXPECT_EQ(found->cells[0].size(),
              2 * static_cast<size_t>(seen_[k].features.descriptors.rows()));
    f.global_candidates = found;
    auto live = state_->Apply(f, {seen_[k]}, nullptr);
    ASSERT_TRUE(live.ok()) << live.status();
    auto again = (*replay)->Apply(f, {seen_[k]}, nullptr);
    ASSERT_TRUE(again.ok()) << again.status();
    EXPECT_EQ(live->localized, again->localized);
    EXPECT_TRUE(SameBits(live->corrected_pose.x, again->corrected_pose.x));
    EXPECT_TRUE(SameBits(live->corrected_pose.y, again->corrected_pose.y));
    EXPECT_TRUE(
        SameBits(live->corrected_pose.heading, again->corrected_pose.heading));
    EXPECT_EQ(live->nodes_added, again->nodes_added);
    FrameInput plain = f;
    plain.global_candidates.reset();
    auto scanned = (*exact)->Apply(plain, {seen_[k]}, nullptr);
    ASSERT_TRUE(scanned.ok()) << scanned.status();
    if (!scanned->localized) continue;
    ++relocalised;
    ASSERT_TRUE(live->localized);
    EXPECT_LT(Distance(live->corrected_pose, scanned->corrected_pose), 0.05);
    EXPECT_LT(Distance(live->corrected_pose, looks_[k]), 0.05);
  }
  EXPECT_GE(relocalised, kLooks * 3 / 4);
  EXPECT_TRUE(network().ann_index_built());
  EXPECT_FALSE((*replay)->sensor(SensorId("cam"))->gcs.ann_index_built());
  ExpectSameState(*state_, **replay);
}

// Candidates that do not fit the frame (a corrupt log) are refused by the
// localisation, not read past: the frame is not localised, nothing fails.
TEST_F(MapStateGlobalSearchTest, CandidatesOfAnotherFrameAreNotReadPast) {
  FrameInput f = Frame("newcomer", 0);
  f.global_candidates = GlobalCandidates{{{NodeId(1), NodeId(2)}}};
  auto r = state_->Apply(f, {seen_[0]}, nullptr);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_FALSE(r->localized);
  EXPECT_FALSE(r->placed);
}

}  // namespace
}  // namespace topomap::engine
