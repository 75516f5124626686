#include "storage/blob_codec.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <limits>

namespace topomap::storage {
namespace {

TEST(BlobCodecTest, FloatsKeepEveryBit) {
  const std::vector<float> v = {-0.0f,
                                std::numeric_limits<float>::denorm_min(),
                                std::numeric_limits<float>::max(),
                                -std::numeric_limits<float>::infinity(),
                                std::numeric_limits<float>::quiet_NaN(),
                                1.0f / 3.0f};
  const Blob blob = EncodeFloats(v);
  ASSERT_EQ(blob.size(), v.size() * 4);
  // Little endian: the low byte of 1/3 (0x3eaaaaab) comes first.
  EXPECT_EQ(blob[20], 0xab);
  EXPECT_EQ(blob[23], 0x3e);
  absl::StatusOr<std::vector<float>> back = DecodeFloats(blob);
  ASSERT_TRUE(back.ok());
  ASSERT_EQ(back->size(), v.size());
  EXPECT_EQ(std::memcmp(back->data(), v.data(), v.size() * 4), 0);
  EXPECT_TRUE(absl::IsDataLoss(DecodeFloats(Blob(7)).status()));
}

TEST(BlobCodecTest, FitsUint8OnlyForLosslessValues) {
  DescriptorMatrix d(1, 3);
  d << 0.0f, 17.0f, 255.0f;
  EXPECT_TRUE(FitsUint8(d));
  d(0, 1) = 17.5f;
  EXPECT_FALSE(FitsUint8(d));
  d(0, 1) = 256.0f;
  EXPECT_FALSE(FitsUint8(d));
  d(0, 1) = -0.0f;  // would come back as +0.0
  EXPECT_FALSE(FitsUint8(d));
  d(0, 1) = std::numeric_limits<float>::quiet_NaN();
  EXPECT_FALSE(FitsUint8(d));
}

TEST(BlobCodecTest, FrameFeaturesRoundTrip) {
  features::FrameFeatures f;
  f.image_width = 320;
  f.image_height = 240;
  f.keypoints.resize(3, 2);
  f.keypoints << 1.5f, 2.25f, -0.0f, 1e-40f, 319.9f, 239.1f;
  f.descriptors.resize(3, 4);
  f.descriptors << 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12.5f;  // float path
  f.scales = {1.0f, 2.5f, 3.75f};
  absl::StatusOr<features::FrameFeatures> back =
      DecodeFrameFeatures(EncodeFrameFeatures(f));
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->image_width, 320);
  EXPECT_EQ(back->image_height, 240);
  ASSERT_EQ(back->keypoints.rows(), 3);
  EXPECT_EQ(std::memcmp(back->keypoints.data(), f.keypoints.data(), 24), 0);
  EXPECT_EQ(back->descriptors, f.descriptors);
  EXPECT_EQ(back->scales, f.scales);
}

TEST(BlobCodecTest, PayloadUsesUint8WhenLosslessAndRoundTrips) {
  engine::SensorObservation obs_a, obs_b;
  obs_a.altitude_m = 2.0;
  engine::Perception a, b;
  a.sensor = SensorId("cam");
  a.has_keypoints = true;
  a.features.descriptors = DescriptorMatrix::Constant(10, 128, 200.0f);
  a.features.keypoints = KeypointMatrix::Constant(10, 2, 0.5f);
  b.sensor = SensorId("sonar");
  b.features.descriptors = DescriptorMatrix::Constant(10, 8, 0.25f);
  absl::StatusOr<Blob> blob =
      EncodeFramePayload(std::vector<engine::SensorObservation>{obs_a, obs_b},
                         std::vector<engine::Perception>{a, b});
  ASSERT_TRUE(blob.ok());
  // uint8 for the camera (1280 bytes), float32 for the sonar (320 bytes).
  EXPECT_LT(blob->size(), 1280u + 80u + 320u + 100u);
  EXPECT_GT(blob->size(), 1280u + 80u + 320u);
  absl::StatusOr<std::vector<engine::SensorObservation>> back =
      DecodeFramePayload(*blob);
  ASSERT_TRUE(back.ok()) << back.status();
  ASSERT_EQ(back->size(), 2u);
  EXPECT_EQ((*back)[0].sensor, SensorId("cam"));
  EXPECT_EQ((*back)[0].altitude_m, 2.0);
  EXPECT_EQ((*back)[0].descriptors, a.features.descriptors);
  EXPECT_EQ((*back)[0].keypoints, a.features.keypoints);
  EXPECT_EQ((*back)[1].sensor, SensorId("sonar"));
  EXPECT_FALSE((*back)[1].altitude_m.has_value());
  EXPECT_EQ((*back)[1].descriptors, b.features.descriptors);
  EXPECT_EQ((*back)[1].keypoints.rows(), 0);

  // Every truncation is DataLoss, never a crash.
  for (size_t n = 0; n < blob->size(); n += 7) {
    EXPECT_TRUE(absl::IsDataLoss(
        DecodeFramePayload(absl::MakeConstSpan(blob->data(), n)).status()));
  }
  EXPECT_TRUE(absl::IsInvalidArgument(
      EncodeFramePayload(std::vector<engine::SensorObservation>{obs_a},
                         std::vector<engine::Perception>{a, b})
          .status()));
}

}  // namespace
}  // namespace topomap::storage
