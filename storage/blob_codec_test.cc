#include "storage/blob_codec.h"

#include <gtest/gtest.h>
#include <sys/resource.h>
#include <unistd.h>

#include <cmath>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <limits>
#include <opencv2/core.hpp>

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
  EXPECT_TRUE(back->texture.empty());
}

// Little-endian bytes of `v`, appended to `b`.
template <typename T>
void Append(Blob& b, T v) {
  const auto* p = reinterpret_cast<const uint8_t*>(&v);
  b.insert(b.end(), p, p + sizeof(T));
}

// A 7 x 5 texture of distinct values, -127..127.
features::DenseTexture SmallTexture() {
  features::DenseTexture t;
  t.factor = 2;
  t.image = cv::Mat(5, 7, CV_8SC1);
  for (int i = 0; i < 35; ++i) t.image.at<int8_t>(i / 7, i % 7) = 7 * i - 120;
  return t;
}

bool SameTexture(const features::DenseTexture& a,
                 const features::DenseTexture& b) {
  return a.factor == b.factor && a.image.size() == b.image.size() &&
         a.image.type() == b.image.type() &&
         cv::countNonZero(a.image != b.image) == 0;
}

TEST(BlobCodecTest, TexturesRoundTripAndVersionOneBlobsStillDecode) {
  features::FrameFeatures f;
  f.image_width = 14;
  f.image_height = 10;
  f.texture = SmallTexture();
  auto back = DecodeFrameFeatures(EncodeFrameFeatures(f));
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_TRUE(SameTexture(back->texture, f.texture));

  engine::SensorObservation obs;
  engine::Perception p;
  p.sensor = SensorId("cam");
  p.has_keypoints = true;
  p.features.descriptors = DescriptorMatrix::Constant(2, 128, 9.0f);
  p.features.keypoints = KeypointMatrix::Constant(2, 2, 3.0f);
  p.features.texture = SmallTexture();
  auto payload = EncodeFramePayload(std::vector<engine::SensorObservation>{obs},
                                    std::vector<engine::Perception>{p});
  ASSERT_TRUE(payload.ok());
  auto replayed = DecodeFramePayload(*payload);
  ASSERT_TRUE(replayed.ok()) << replayed.status();
  ASSERT_EQ(replayed->size(), 1u);
  EXPECT_TRUE(SameTexture((*replayed)[0].texture, p.features.texture));

  // What a version-1 server wrote: no texture byte at the end.
  Blob v1 = {1};
  Append<uint32_t>(v1, 1);  // one observation
  Append<uint32_t>(v1, 3);  // sensor id length
  v1.insert(v1.end(), {'c', 'a', 'm'});
  Append<uint8_t>(v1, 0);  // no altitude
  Append<double>(v1, 0.0);
  Append<uint8_t>(v1, 0);   // uint8 descriptors
  Append<uint32_t>(v1, 1);  // rows
  Append<uint32_t>(v1, 2);  // cols
  v1.insert(v1.end(), {4, 5});
  Append<uint32_t>(v1, 0);  // no keypoints
  auto old = DecodeFramePayload(v1);
  ASSERT_TRUE(old.ok()) << old.status();
  EXPECT_TRUE((*old)[0].texture.empty());
  EXPECT_EQ((*old)[0].descriptors(0, 1), 5.0f);
  v1[0] = 3;  // no such version
  EXPECT_TRUE(absl::IsDataLoss(DecodeFramePayload(v1).status()));
}

TEST(BlobCodecTest, PlaceViewTexturesRoundTripAndBadOnesAreDataLoss) {
  const features::DenseTexture t = SmallTexture();
  auto back = DecodeTexture(EncodeTexture(t));
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_TRUE(SameTexture(*back, t));
  auto none = DecodeTexture(EncodeTexture(features::DenseTexture()));
  ASSERT_TRUE(none.ok()) << none.status();
  EXPECT_TRUE(none->empty());

  Blob blob = EncodeTexture(t);
  blob.pop_back();  // a pixel short
  EXPECT_TRUE(absl::IsDataLoss(DecodeTexture(blob).status()));
  blob = EncodeTexture(t);
  blob.push_back(0);  // a byte too many
  EXPECT_TRUE(absl::IsDataLoss(DecodeTexture(blob).status()));
  blob = EncodeTexture(t);
  blob[0] = 1;  // a frame blob's version, not a texture's
  EXPECT_TRUE(absl::IsDataLoss(DecodeTexture(blob).status()));
  EXPECT_TRUE(absl::IsDataLoss(DecodeTexture(Blob{}).status()));
}

// Decodes with an address space that may grow by at most 256 MiB more
// than it has, then exits: 0 when the decoder returned DataLoss. Run in a
// death-test child: a decoder that allocates what a header declares before
// checking the blob holds it dies of std::bad_alloc there instead.
template <typename Decode>
[[noreturn]] void DecodeWithin256MiB(const Blob& blob, Decode decode) {
  long pages = 0;
  std::ifstream("/proc/self/statm") >> pages;
  const rlim_t limit =
      static_cast<rlim_t>(pages) * sysconf(_SC_PAGESIZE) + (256 << 20);
  rlimit rl;
  rl.rlim_cur = rl.rlim_max = limit;
  setrlimit(RLIMIT_AS, &rl);
  const absl::Status s = decode(blob);
  std::_Exit(s.code() == absl::StatusCode::kDataLoss ? 0 : 1);
}

template <typename Decode>
void ExpectDataLossWithinMemory(const Blob& blob, Decode decode) {
  EXPECT_EXIT(DecodeWithin256MiB(blob, decode), ::testing::ExitedWithCode(0),
              "");
}

// fuzz/blob_codec_fuzzer: a 23-byte frame-features blob declaring 2^28 - 1
// keypoints took 2 GB before the decoder noticed it was truncated; so did
// descriptor headers (up to 1 GB) and a payload's observation count.
TEST(BlobCodecTest, HostileHeadersAllocateNothingTheBlobCannotHold) {
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
  GTEST_SKIP() << "address-space limits do not mix with sanitizers";
#endif
  ::testing::FLAGS_gtest_death_test_style = "threadsafe";
  auto features = [](const Blob& b) { return DecodeFrameFeatures(b).status(); };
  Blob keypoints = {1};  // version
  Append<int32_t>(keypoints, 320);
  Append<int32_t>(keypoints, 240);
  Append<uint32_t>(keypoints, (1u << 28) - 1);  // keypoint rows
  keypoints.resize(keypoints.size() + 10, 0);
  ExpectDataLossWithinMemory(keypoints, features);

  for (uint8_t format : {0, 1}) {  // uint8, float32
    Blob descriptors = {1};
    Append<int32_t>(descriptors, 320);
    Append<int32_t>(descriptors, 240);
    Append<uint32_t>(descriptors, 0);  // no keypoints
    Append<uint8_t>(descriptors, format);
    Append<uint32_t>(descriptors, 1u << 15);  // rows
    Append<uint32_t>(descriptors, format == 0 ? 1u << 15 : 1u << 13);
    descriptors.resize(descriptors.size() + 64, 7);
    ExpectDataLossWithinMemory(descriptors, features);
  }

  // As many observations as the blob has bytes (4 MiB), each ~150 B.
  Blob payload = {1};
  Append<uint32_t>(payload, 4u << 20);
  payload.resize(4u << 20, 0);
  ExpectDataLossWithinMemory(
      payload, [](const Blob& b) { return DecodeFramePayload(b).status(); });
}

TEST(BlobCodecTest, GlobalCandidatesRoundTripAndBadOnesAreDataLoss) {
  engine::GlobalCandidates c;
  c.cells.push_back({NodeId(7), NodeId(-1), NodeId(3), NodeId(9)});
  c.cells.emplace_back();  // an observation searched exactly
  c.cells.push_back({NodeId(int64_t{1} << 40), NodeId(0)});
  const Blob blob = EncodeGlobalCandidates(c);
  absl::StatusOr<engine::GlobalCandidates> back = DecodeGlobalCandidates(blob);
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(*back, c);
  // Cut short, one cell too many, a negative count, not int64s.
  for (const std::vector<int64_t>& bad : std::vector<std::vector<int64_t>>{
           {}, {2, 1, 5}, {1, 1, 5, 6}, {1, -1}, {-1}}) {
    EXPECT_TRUE(
        absl::IsDataLoss(DecodeGlobalCandidates(EncodeInt64s(bad)).status()));
  }
  Blob odd = blob;
  odd.pop_back();
  EXPECT_TRUE(absl::IsDataLoss(DecodeGlobalCandidates(odd).status()));
}

TEST(BlobCodecTest, PositionChunksKeepEveryBitAndBadOnesAreDataLoss) {
  PositionChunk c;
  EXPECT_TRUE(c.empty());
  const double odd[] = {-0.0,
                        std::numeric_limits<double>::denorm_min(),
                        std::numeric_limits<double>::quiet_NaN(),
                        1e300,
                        -std::numeric_limits<double>::infinity(),
                        1.0 / 3.0};
  const int slots[] = {0, 7, 8, 1000, kPositionChunkCells - 1};
  for (int i = 0; i < 5; ++i) {
    c.present[slots[i]] = 1;
    c.xy[2 * slots[i]] = odd[i];
    c.xy[2 * slots[i] + 1] = odd[i + 1];
  }
  c.xy[2 * 3] = 42.0;  // an absent slot: not stored
  EXPECT_FALSE(c.empty());
  const Blob blob = EncodePositionChunk(c);
  // Version, slot count, bitmap, then 16 bytes a present cell.
  EXPECT_EQ(blob.size(), 1 + 4 + kPositionChunkCells / 8 + 5 * 16);
  absl::StatusOr<PositionChunk> back = DecodePositionChunk(blob);
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->present, c.present);
  for (int i = 0; i < kPositionChunkCells; ++i) {
    if (c.present[i] == 0) continue;
    EXPECT_EQ(std::memcmp(&back->xy[2 * i], &c.xy[2 * i], 16), 0) << i;
  }
  EXPECT_EQ(back->xy[2 * 3], 0.0);
  // Cut short, a byte too many, another slot count, another version.
  Blob cut = blob;
  cut.pop_back();
  Blob longer = blob;
  longer.push_back(0);
  Blob slots_changed = blob;
  slots_changed[1] ^= 1;
  Blob version = blob;
  version[0] = 9;
  for (const Blob& bad : {cut, longer, slots_changed, version, Blob{}}) {
    EXPECT_TRUE(absl::IsDataLoss(DecodePositionChunk(bad).status()));
  }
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
