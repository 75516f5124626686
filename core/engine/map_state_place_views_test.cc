// Place views (core/engine/place_views.h): over murky sand the cells match
// nothing on a later lap, and the frames localise against the places' views
// instead.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <opencv2/core.hpp>

#include "core/engine/map_state.h"
#include "core/testing/image_encoding.h"
#include "core/testing/murky_water.h"
#include "core/testing/synthetic_seabed.h"
#include "core/testing/trajectories.h"

namespace topomap::engine {
namespace {

constexpr double kMpp = 0.005;
constexpr int kLap = 40;  // frames a lap: 24 cm steps, 15% of the footprint

CameraModel Camera() { return CameraModel::FromMetresPerPixel(320, 240, kMpp); }

class MapStatePlaceViewsTest : public ::testing::Test {
 protected:
  // Two laps of a 1.5 m circle over a floor of sand, seen through murky
  // water; the vehicle rises by 8% over the two laps (an altitude swell
  // the server is not told of), so each view is seen again 4% higher.
  static void SetUpTestSuite() {
    cv::setNumThreads(1);
    testing::SeabedOptions o;
    o.width_px = 2048;
    o.height_px = 2048;
    o.metres_per_pixel = kMpp;
    o.seed = 21;
    o.sand_pebbles_per_m2 = 0.5;
    o.data_dir = TOPOMAP_OPENCV_DATA_DIR;
    o.regions.push_back(
        {testing::SeabedRegion::Kind::kSand, {5.12, 5.12}, 5.0});
    auto seabed = testing::SyntheticSeabed::Create(o);
    ASSERT_TRUE(seabed.ok()) << seabed.status();
    truth_ = new std::vector<Pose2d>(
        testing::LoopTrajectory({5.0, 5.0}, 1.5, kLap, 2));
    images_ = new std::vector<std::vector<uint8_t>>();
    for (int k = 0; k < 2 * kLap; ++k) {
      const double rise = 1.0 + 0.08 * k / (2.0 * kLap);
      const CameraModel at =
          CameraModel::FromMetresPerPixel(320, 240, kMpp * rise);
      images_->push_back(testing::EncodePng(
          testing::Murky(seabed->Render((*truth_)[k], at), 3.0, k + 1)));
    }
  }
  static void TearDownTestSuite() {
    delete truth_;
    delete images_;
  }

  static std::unique_ptr<MapState> NewMap() {
    auto state = MapState::Create(MapId("sand"), MapOptions());
    EXPECT_TRUE(state.ok()) << state.status();
    EXPECT_TRUE((*state)
                    ->AddSensor(SensorConfig::Camera(SensorId("cam"), Camera()))
                    .ok());
    return *std::move(state);
  }

  // Frame k of the two laps, sent by `vehicle` as its sequence `sequence`;
  // its first frame is placed by a pose prior at the truth.
  // `prior_offset` moves that prior (in the world frame).
  static IngestResult Apply(MapState& state, int k,
                            const std::string& vehicle = "auv",
                            int sequence = -1,
                            const Pose2d& prior_offset = {}) {
    if (sequence < 0) sequence = k;
    FrameInput f;
    f.map = MapId("sand");
    f.vehicle = VehicleId(vehicle);
    f.sequence = sequence;
    f.timestamp_us = (sequence + 1) * 100'000;
    if (sequence == 0) {
      const Pose2d& t = (*truth_)[k];
      f.pose_prior = Pose2d{t.x + prior_offset.x, t.y + prior_offset.y,
                            t.heading + prior_offset.heading};
    }
    SensorObservation obs;
    obs.sensor = SensorId("cam");
    obs.image = (*images_)[k];
    auto p = state.sensor(SensorId("cam"))->pipeline->Perceive(obs);
    EXPECT_TRUE(p.ok()) << p.status();
    auto r = state.Apply(f, {*std::move(p)}, nullptr);
    EXPECT_TRUE(r.ok()) << r.status();
    return r.ok() ? *r : IngestResult();
  }

  static std::vector<Pose2d>* truth_;
  static std::vector<std::vector<uint8_t>>* images_;
};
std::vector<Pose2d>* MapStatePlaceViewsTest::truth_ = nullptr;
std::vector<std::vector<uint8_t>>* MapStatePlaceViewsTest::images_ = nullptr;

// The second lap localises against the first lap's views; a snapshot taken
// during it carries the views, so the restored map goes on exactly alike.
TEST_F(MapStatePlaceViewsTest, TheSecondLapLocalisesAgainstTheFirstLapsViews) {
  std::unique_ptr<MapState> state = NewMap();
  constexpr int kCut = kLap + 10;
  std::unique_ptr<MapState> restored;
  int by_cells = 0, by_views = 0, lap_two = 0;
  double error_sum = 0.0, worst = 0.0;
  for (int k = 0; k < 2 * kLap; ++k) {
    if (k == kCut) {
      const MapSnapshot snapshot = state->Export();
      ASSERT_EQ(snapshot.place_views.size(), state->place_views().size());
      auto copy = MapState::FromSnapshot(snapshot);
      ASSERT_TRUE(copy.ok()) << copy.status();
      restored = *std::move(copy);
      // A view without its place, or without a texture, is refused.
      MapSnapshot orphan = snapshot;
      orphan.place_views.emplace_back(PlaceId(snapshot.next_place_id + 5),
                                      snapshot.place_views.front().second);
      EXPECT_EQ(MapState::FromSnapshot(orphan).status().code(),
                absl::StatusCode::kFailedPrecondition);
      MapSnapshot blank = snapshot;
      blank.place_views.front().second.texture = features::DenseTexture();
      EXPECT_EQ(MapState::FromSnapshot(blank).status().code(),
                absl::StatusCode::kFailedPrecondition);
      // Counters a frame would overflow (found by stored_map_fuzzer).
      for (int64_t bad : {std::numeric_limits<int64_t>::max(), int64_t{-1}}) {
        MapSnapshot counted = snapshot;
        counted.frames = bad;
        EXPECT_EQ(MapState::FromSnapshot(counted).status().code(),
                  absl::StatusCode::kFailedPrecondition);
        counted = snapshot;
        counted.next_place_id = bad;
        EXPECT_EQ(MapState::FromSnapshot(counted).status().code(),
                  absl::StatusCode::kFailedPrecondition);
      }
    }
    const IngestResult r = Apply(*state, k);
    if (restored != nullptr && k < kCut + 10) {
      const IngestResult again = Apply(*restored, k);
      EXPECT_EQ(again.corrected_pose.x, r.corrected_pose.x) << k;
      EXPECT_EQ(again.corrected_pose.y, r.corrected_pose.y) << k;
      EXPECT_EQ(again.corrected_pose.heading, r.corrected_pose.heading) << k;
      EXPECT_EQ(again.localized, r.localized) << k;
    }
    if (k < kLap + kLap / 8) continue;  // the lap's own trail
    ++lap_two;
    if (r.localized) {
      (r.localization_support > 0 ? by_cells : by_views) += 1;
    }
    const double error = Distance(r.corrected_pose, (*truth_)[k]);
    error_sum += error;
    worst = std::max(worst, error);
  }
  // Every place has its view.
  EXPECT_EQ(state->place_views().size(),
            static_cast<size_t>(state->places().size()));
  std::printf(
      "lap 2: %d frames, %d localised by cells, %d by views; "
      "mean error %.4f m, worst %.4f m\n",
      lap_two, by_cells, by_views, error_sum / lap_two, worst);
  // The cells are sand noise: nearly every fix comes from a view.
  EXPECT_GE(by_cells + by_views, lap_two * 9 / 10);
  EXPECT_GT(by_views, by_cells);
  EXPECT_LT(error_sum / lap_two, 0.05);
  EXPECT_LT(worst, 0.15);
}

// A second vehicle over the first one's sand localises against its views
// from its first lap on (another vehicle's places are the map to it at
// once), and each such fix is a loop constraint between the two
// vehicles' places.
TEST_F(MapStatePlaceViewsTest, AnotherVehicleLocalisesAgainstTheViews) {
  std::unique_ptr<MapState> state = NewMap();
  for (int k = 0; k < kLap; ++k) Apply(*state, k, "surveyor");
  int by_views = 0, localized = 0;
  double error_sum = 0.0;
  // The second vehicle flies the second lap's frames (4% higher).
  for (int k = kLap; k < 2 * kLap; ++k) {
    const IngestResult r = Apply(*state, k, "follower", k - kLap);
    localized += r.localized;
    by_views += r.localized && r.localization_support == 0;
    error_sum += Distance(r.corrected_pose, (*truth_)[k]);
  }
  std::printf("follower: %d of %d localised, %d by views; mean error %.4f m\n",
              localized, kLap - 1, by_views, error_sum / kLap);
  // Its first frame is placed by the prior, the rest by the map.
  EXPECT_GE(localized, (kLap - 1) * 9 / 10);
  EXPECT_GT(by_views, (kLap - 1) / 2);
  EXPECT_LT(error_sum / kLap, 0.05);
  int between = 0;
  for (const auto& c : state->loops().state().constraints) {
    if (c.kind != optimization::ConstraintKind::kLoop) continue;
    const map::Place* from = state->places().place(c.from);
    const map::Place* to = state->places().place(c.to);
    ASSERT_NE(from, nullptr);
    ASSERT_NE(to, nullptr);
    between += from->vehicle != to->vehicle;
  }
  EXPECT_GT(between, (kLap - 1) / 2);
}

// A follower placed 0.25 m off (beyond the 0.16 m correction gate) finds
// the surveyor's views 0.25 m from where it thinks it is. It does not jump
// there, but each such match joins the pose graph as a loop edge between
// the two vehicles' places; the optimisation moves the follower's chain
// (the graph holds it less firmly than the surveyor's) and the vehicle
// with it, and from then on its frames localise within the gate.
TEST_F(MapStatePlaceViewsTest, ViewsBeyondTheGateJoinTheGraphAndCorrectIt) {
  std::unique_ptr<MapState> state = NewMap();
  for (int k = 0; k < kLap; ++k) Apply(*state, k, "surveyor");
  const Pose2d offset{0.0, 0.25, 0.0};
  double first_error = 0.0, last_error = 0.0;
  int localized_late = 0;
  for (int k = kLap; k < 2 * kLap; ++k) {
    const IngestResult r = Apply(*state, k, "follower", k - kLap, offset);
    const double error = Distance(r.corrected_pose, (*truth_)[k]);
    if (k == kLap + 1) first_error = error;
    if (k >= 2 * kLap - 5) {
      last_error = std::max(last_error, error);
      localized_late += r.localized;
    }
  }
  std::printf(
      "follower: error %.3f m after its first step, %.3f m at the "
      "end; %d of the last 5 frames localised; %lld optimisations\n",
      first_error, last_error, localized_late,
      static_cast<long long>(state->loops().state().stats.optimizations));
  EXPECT_GT(first_error, 0.2);
  int between = 0;
  for (const auto& c : state->loops().state().constraints) {
    if (c.kind != optimization::ConstraintKind::kLoop) continue;
    between += state->places().place(c.from)->vehicle !=
               state->places().place(c.to)->vehicle;
  }
  EXPECT_GT(between, 3);
  EXPECT_GE(state->loops().state().stats.optimizations, 1);
  EXPECT_LT(last_error, 0.05);
  EXPECT_GE(localized_late, 4);
}

}  // namespace
}  // namespace topomap::engine
