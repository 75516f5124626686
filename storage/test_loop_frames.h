#ifndef TOPOMAP_STORAGE_TEST_LOOP_FRAMES_H_
#define TOPOMAP_STORAGE_TEST_LOOP_FRAMES_H_

// Rendered camera frames for the storage tests that drive a real MapEngine
// (engine_persistence_test, incremental_checkpoint_test). Deterministic:
// the same arguments give the same bytes.

#include <gtest/gtest.h>

#include <cstdint>
#include <cstring>
#include <opencv2/core.hpp>
#include <vector>

#include "core/common/pose2d.h"
#include "core/engine/engine_types.h"
#include "core/testing/image_encoding.h"
#include "core/testing/synthetic_seabed.h"
#include "core/testing/trajectories.h"

namespace topomap::storage::testing {

// `count` frames of vehicle "auv" (camera "cam", 320 x 240 at `mpp` metres
// a pixel) on laps of 30 frames round a 1.5 m circle centred at (5, 5):
// over the photographs, or over sand when `sand` (where a later lap
// localises against the first lap's place views, not its cells), with
// Gaussian sensor noise (sigma 8 grey levels), as JPEG.
inline std::vector<engine::FrameInput> LoopFrames(const MapId& map, int count,
                                                  double mpp, bool sand) {
  topomap::testing::SeabedOptions options;
  options.width_px = 2048;
  options.height_px = 2048;
  options.metres_per_pixel = mpp;
  options.data_dir = TOPOMAP_OPENCV_DATA_DIR;
  if (sand) {
    options.regions.push_back(
        {topomap::testing::SeabedRegion::Kind::kSand, {5.12, 5.12}, 5.0});
  }
  auto seabed = topomap::testing::SyntheticSeabed::Create(options);
  EXPECT_TRUE(seabed.ok()) << seabed.status();
  std::vector<engine::FrameInput> frames;
  if (!seabed.ok()) return frames;
  const CameraModel camera = CameraModel::FromMetresPerPixel(320, 240, mpp);
  const std::vector<Pose2d> truth =
      topomap::testing::LoopTrajectory({5.0, 5.0}, 1.5, 30, 3);
  for (int i = 0; i < count; ++i) {
    engine::FrameInput f;
    f.map = map;
    f.vehicle = VehicleId("auv");
    f.sequence = i;
    f.timestamp_us = i * 33'366;
    engine::SensorObservation obs;
    obs.sensor = SensorId("cam");
    cv::Mat image = seabed->Render(truth[i], camera);
    cv::Mat noise(image.size(), CV_16S);
    cv::RNG rng(static_cast<uint64_t>(i) * 7919 + 3);
    rng.fill(noise, cv::RNG::NORMAL, 0, 8.0);
    cv::Mat noisy;
    image.convertTo(noisy, CV_16S);
    noisy += noise;
    noisy.convertTo(image, CV_8U);
    obs.image = topomap::testing::EncodeJpeg(image, 92);
    f.observations.push_back(std::move(obs));
    frames.push_back(std::move(f));
  }
  return frames;
}

// Two results of the same frame are the same, floating point bit for bit
// (replay after a restart, or through another store path, must not differ).
inline void ExpectSameIngestResult(const engine::IngestResult& a,
                                   const engine::IngestResult& b, int frame) {
  SCOPED_TRACE(frame);
  auto same_bits = [](double x, double y) {
    return std::memcmp(&x, &y, sizeof(double)) == 0;
  };
  for (const auto& [p, q] : {std::pair{a.odometry_pose, b.odometry_pose},
                             std::pair{a.corrected_pose, b.corrected_pose}}) {
    EXPECT_TRUE(same_bits(p.x, q.x)) << p.x << " vs " << q.x;
    EXPECT_TRUE(same_bits(p.y, q.y)) << p.y << " vs " << q.y;
    EXPECT_TRUE(same_bits(p.heading, q.heading))
        << p.heading << " vs " << q.heading;
  }
  EXPECT_EQ(a.placed, b.placed);
  EXPECT_EQ(a.odometry_inliers, b.odometry_inliers);
  EXPECT_EQ(a.localized, b.localized);
  EXPECT_EQ(a.localization_support, b.localization_support);
  EXPECT_EQ(a.nodes_added, b.nodes_added);
  EXPECT_EQ(a.nodes_removed, b.nodes_removed);
  EXPECT_EQ(a.node_count, b.node_count);
  EXPECT_EQ(a.place, b.place);
  EXPECT_EQ(a.revisit, b.revisit);
  EXPECT_EQ(a.map_optimized, b.map_optimized);
}

}  // namespace topomap::storage::testing

#endif  // TOPOMAP_STORAGE_TEST_LOOP_FRAMES_H_
