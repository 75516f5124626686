// Local search while tracking (docs/ARCHITECTURE.md, "Local search"): a
// tracked vehicle's frames are matched against the cells near it only.
#include <gtest/gtest.h>

#include <map>
#include <opencv2/core.hpp>

#include "core/engine/map_state.h"
#include "core/gcs/gcs_validator.h"
#include "core/testing/image_encoding.h"
#include "core/testing/synthetic_seabed.h"
#include "core/testing/trajectories.h"

namespace topomap::engine {
namespace {

constexpr double kMpp = 0.005;

CameraModel Camera() { return CameraModel::FromMetresPerPixel(320, 240, kMpp); }

FrameInput Frame(const std::string& vehicle, int64_t seq) {
  FrameInput f;
  f.map = MapId("local");
  f.vehicle = VehicleId(vehicle);
  f.sequence = seq;
  f.timestamp_us = (seq + 1) * 33'366;
  return f;
}

// Every cell of `state` again, `shift` away, under new ids: a stretch of
// seabed that looks exactly like the mapped one (a repeating seabed).
void AddLookAlike(gcs::GcsState& state, const Eigen::Vector2d& shift) {
  const int64_t offset = state.next_id;
  const std::vector<gcs::Node> originals = state.nodes;
  for (gcs::Node n : originals) {
    n.id = NodeId(n.id.value() + offset);
    n.position += shift;
    for (NodeId& nb : n.neighbours) nb = NodeId(nb.value() + offset);
    state.nodes.push_back(std::move(n));
  }
  state.next_id = 2 * offset;
}

constexpr int kFrames = 6;

// A surveyor's first kFrames frames of a loop over a synthetic seabed,
// laid into a new map with `options`: `seen` holds the frames' perceptions,
// placed by a pose prior on the first frame (or on every frame, `priors`).
void Survey(const MapOptions& options, bool priors,
            std::unique_ptr<MapState>* state, std::vector<Perception>* seen,
            std::vector<Pose2d>* truth) {
  cv::setNumThreads(1);
  testing::SeabedOptions seabed_options;
  seabed_options.width_px = 2048;
  seabed_options.height_px = 2048;
  seabed_options.metres_per_pixel = kMpp;
  seabed_options.data_dir = TOPOMAP_OPENCV_DATA_DIR;
  auto seabed = testing::SyntheticSeabed::Create(seabed_options);
  ASSERT_TRUE(seabed.ok()) << seabed.status();
  auto created = MapState::Create(MapId("local"), options);
  ASSERT_TRUE(created.ok()) << created.status();
  *state = *std::move(created);
  ASSERT_TRUE((*state)
                  ->AddSensor(SensorConfig::Camera(SensorId("cam"), Camera()))
                  .ok());
  *truth = testing::LoopTrajectory({5.0, 5.0}, 1.5, 100, 1);
  for (int k = 0; k < kFrames; ++k) {
    SensorObservation obs;
    obs.sensor = SensorId("cam");
    obs.image = testing::EncodePng(seabed->Render((*truth)[k], Camera()));
    auto p = (*state)->sensor(SensorId("cam"))->pipeline->Perceive(obs);
    ASSERT_TRUE(p.ok()) << p.status();
    seen->push_back(*std::move(p));
  }
  for (int k = 0; k < kFrames; ++k) {
    FrameInput f = Frame("surveyor", k);
    if (k == 0 || priors) f.pose_prior = (*truth)[k];
    ASSERT_TRUE((*state)->Apply(f, {(*seen)[k]}, nullptr).ok());
  }
}

// With an exact copy of the map 60 m away, a global search finds every
// descriptor's cell twice, and the old search took the copy: the tracked
// vehicle was relocalised 60 m away (kRelocalized) and trained the copy.
// The local search only sees the cells around the vehicle, which keep it
// where it is.
TEST(MapStateLocalSearchTest, ALookAlikeFarAwayDoesNotHideTheCellsNearby) {
  std::unique_ptr<MapState> state;
  std::vector<Perception> seen;
  std::vector<Pose2d> truth;
  Survey(MapOptions(), /*priors=*/false, &state, &seen, &truth);
  ASSERT_FALSE(HasFatalFailure());
  MapSnapshot snapshot = state->Export();
  AddLookAlike(snapshot.sensors[0].gcs, {60.0, 0.0});
  auto copied = MapState::FromSnapshot(snapshot);
  ASSERT_TRUE(copied.ok()) << copied.status();
  const gcs::GrowingCellStructures& network =
      (*copied)->sensor(SensorId("cam"))->gcs;
  ASSERT_TRUE(gcs::ValidateGraph(network).ok());

  std::map<int64_t, int64_t> copy_wins;  // the look-alike's win counts
  network.ForEachNode([&](const gcs::Node& n) {
    if (n.position.x() > 30.0) copy_wins[n.id.value()] = n.win_count;
  });
  ASSERT_FALSE(copy_wins.empty());

  // A second vehicle over the same stretch, placed by a prior, tracked.
  int localized = 0;
  for (int k = 0; k < kFrames; ++k) {
    FrameInput f = Frame("tracker", k);
    if (k == 0) f.pose_prior = truth[0];
    auto r = (*copied)->Apply(f, {seen[k]}, nullptr);
    ASSERT_TRUE(r.ok()) << r.status();
    EXPECT_EQ(r->tracking, TrackingState::kTracking) << k;
    if (!r->localized) continue;
    ++localized;
    EXPECT_LT(Distance(r->corrected_pose, truth[k]), 0.02) << k;
  }
  EXPECT_GE(localized, kFrames / 2);
  // And no cell of the look-alike won an observation made 60 m away.
  network.ForEachNode([&](const gcs::Node& n) {
    if (n.position.x() > 30.0) {
      EXPECT_EQ(n.win_count, copy_wins[n.id.value()]) << n.id;
    }
  });
}

// A vehicle over seabed that looks like a mapped stretch 2.5 m away (a
// repeating seabed: the generator pastes crops of the same photographs),
// tracked with a sigma of 0.5 m, so the mapped stretch is inside its local
// search box and beyond its gate (3 sigma). The frames place it on the
// mapped stretch on hundreds of agreeing matches, frame after frame; the
// old judge took the jump once a second frame confirmed it. A tracked
// vehicle is now moved at most half a footprint beyond its gate: it keeps
// its own track, and the refusals are counted toward being lost.
TEST(MapStateLocalSearchTest,
     ATrackedVehicleIsNotMovedOntoALookAlikeBeyondItsGate) {
  MapOptions map_options;
  map_options.pose_prior_sigma_m = 0.5;
  std::unique_ptr<MapState> state;
  std::vector<Perception> seen;
  std::vector<Pose2d> truth;
  Survey(map_options, /*priors=*/true, &state, &seen, &truth);
  ASSERT_FALSE(HasFatalFailure());
  // The second vehicle sees the same images 2.5 m away (1.6 footprints).
  const Pose2d shift{2.5, 0.0, 0.0};
  auto shifted = [&](int k) {
    return Pose2d{truth[k].x + shift.x, truth[k].y, truth[k].heading};
  };
  int refused = 0;
  for (int k = 0; k < 4; ++k) {
    FrameInput f = Frame("twin", k);
    if (k == 0) f.pose_prior = shifted(0);
    auto r = state->Apply(f, {seen[k]}, nullptr);
    ASSERT_TRUE(r.ok()) << r.status();
    EXPECT_NE(r->tracking, TrackingState::kRelocalized) << k;
    EXPECT_FALSE(r->localized) << k;
    EXPECT_LT(Distance(r->corrected_pose, shifted(k)), 0.1) << k;
    // The look-alike was seen, and refused.
    if (k > 0 && r->localization_matches >= 50) ++refused;
  }
  EXPECT_GE(refused, 2);
}

}  // namespace
}  // namespace topomap::engine
