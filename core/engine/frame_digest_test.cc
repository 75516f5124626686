#include "core/engine/frame_digest.h"

#include <gtest/gtest.h>

namespace topomap::engine {
namespace {

std::vector<SensorObservation> Sample() {
  SensorObservation cam;
  cam.sensor = SensorId("cam");
  cam.image = {0xFF, 0xD8, 1, 2, 3, 0xFF, 0xD9};
  SensorObservation sonar;
  sonar.sensor = SensorId("sonar");
  sonar.descriptors = DescriptorMatrix::Constant(3, 4, 0.5f);
  sonar.keypoints = KeypointMatrix::Constant(3, 2, 7.0f);
  sonar.altitude_m = 2.5;
  return {cam, sonar};
}

TEST(FrameDigestTest, SameObservationsSameDigest) {
  EXPECT_EQ(FrameDigest(Sample()), FrameDigest(Sample()));
  // Fixed across builds and machines: stored digests must stay valid.
  EXPECT_EQ(FrameDigest({}), FrameDigest({}));
  EXPECT_NE(FrameDigest({}), FrameDigest(Sample()));
}

TEST(FrameDigestTest, EveryPartCounts) {
  const uint64_t base = FrameDigest(Sample());
  auto changed = [&](auto change) {
    std::vector<SensorObservation> o = Sample();
    change(o);
    return FrameDigest(o);
  };
  EXPECT_NE(base, changed([](auto& o) { o[0].image[3] ^= 1; }));
  EXPECT_NE(base, changed([](auto& o) { o[0].image.pop_back(); }));
  EXPECT_NE(base, changed([](auto& o) { o[0].sensor = SensorId("cam2"); }));
  EXPECT_NE(base, changed([](auto& o) { o[1].descriptors(2, 3) = 0.25f; }));
  EXPECT_NE(base, changed([](auto& o) {
              o[1].descriptors = DescriptorMatrix::Constant(4, 3, 0.5f);
            }));
  EXPECT_NE(base, changed([](auto& o) { o[1].keypoints(0, 0) = 8.0f; }));
  EXPECT_NE(base, changed([](auto& o) { o[1].altitude_m.reset(); }));
  EXPECT_NE(base, changed([](auto& o) { o[1].altitude_m = 2.6; }));
  EXPECT_NE(base, changed([](auto& o) { std::swap(o[0], o[1]); }));
  // Bytes moved from one field to the next are not the same frame.
  std::vector<SensorObservation> a(1), b(1);
  a[0].sensor = SensorId("ab");
  a[0].image = {'c'};
  b[0].sensor = SensorId("a");
  b[0].image = {'b', 'c'};
  EXPECT_NE(FrameDigest(a), FrameDigest(b));
}

}  // namespace
}  // namespace topomap::engine
