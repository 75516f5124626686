#include "core/features/image_gate.h"

#include <zlib.h>

#include <fstream>
#include <iterator>
#include <opencv2/imgcodecs.hpp>
#include <random>
#include <string>
#include <vector>

#include "core/features/image_data_check.h"
#include "core/testing/image_encoding.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace topomap::features {
namespace {

using ::testing::HasSubstr;
using ::testing::StartsWith;

std::vector<uint8_t> ReadFile(const std::string& name) {
  std::ifstream in(std::string(TOPOMAP_OPENCV_DATA_DIR) + "/" + name,
                   std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

cv::Mat Photo(const std::string& name, int flags = cv::IMREAD_COLOR) {
  return cv::imread(std::string(TOPOMAP_OPENCV_DATA_DIR) + "/" + name, flags);
}

void PutBe32(std::vector<uint8_t>& b, size_t at, uint32_t v) {
  b[at] = v >> 24;
  b[at + 1] = v >> 16;
  b[at + 2] = v >> 8;
  b[at + 3] = v;
}

void AppendChunk(std::vector<uint8_t>& png, const char* type,
                 const std::vector<uint8_t>& data) {
  const size_t at = png.size();
  png.resize(at + 4);
  PutBe32(png, at, data.size());
  png.insert(png.end(), type, type + 4);
  png.insert(png.end(), data.begin(), data.end());
  const uint32_t crc = crc32(crc32(0, nullptr, 0), png.data() + at + 4,
                             static_cast<uInt>(4 + data.size()));
  png.resize(png.size() + 4);
  PutBe32(png, png.size() - 4, crc);
}

std::vector<uint8_t> Ihdr(uint32_t w, uint32_t h, uint8_t depth,
                          uint8_t colour) {
  std::vector<uint8_t> d(13, 0);
  PutBe32(d, 0, w);
  PutBe32(d, 4, h);
  d[8] = depth;
  d[9] = colour;
  return d;
}

// A real decompression bomb: a 20000 x 20000 1-bit grey PNG of zeros, a
// valid zlib stream of 50 MB that compresses to a few tens of KB.
std::vector<uint8_t> PngBomb() {
  const uint32_t side = 20000;
  const size_t row = 1 + side / 8;  // filter byte + packed bits
  std::vector<uint8_t> raw(row * side, 0);
  // Z_RLE: zeros compress ~1000:1 without level 9's search time.
  z_stream zs{};
  EXPECT_EQ(deflateInit2(&zs, 9, Z_DEFLATED, 15, 9, Z_RLE), Z_OK);
  std::vector<uint8_t> z(deflateBound(&zs, raw.size()));
  zs.next_in = raw.data();
  zs.avail_in = static_cast<uInt>(raw.size());
  zs.next_out = z.data();
  zs.avail_out = static_cast<uInt>(z.size());
  EXPECT_EQ(deflate(&zs, Z_FINISH), Z_STREAM_END);
  z.resize(zs.total_out);
  deflateEnd(&zs);
  std::vector<uint8_t> png = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1A, '\n'};
  AppendChunk(png, "IHDR", Ihdr(side, side, 1, 0));
  AppendChunk(png, "IDAT", z);
  AppendChunk(png, "IEND", {});
  return png;
}

// Offset of the first SOF0/SOF2 marker of an encoder's JPEG.
size_t FindSof(const std::vector<uint8_t>& jpg) {
  for (size_t i = 2; i + 1 < jpg.size(); ++i) {
    if (jpg[i] == 0xFF && (jpg[i + 1] == 0xC0 || jpg[i + 1] == 0xC2)) return i;
  }
  return 0;
}

absl::Status Inspect(const std::vector<uint8_t>& b) {
  return InspectImage(b, ImageGateOptions{}).status();
}

void ExpectGateError(const std::vector<uint8_t>& b, const std::string& what) {
  const absl::Status s = Inspect(b);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument) << s;
  EXPECT_THAT(std::string(s.message()), StartsWith("image gate: "));
  EXPECT_THAT(std::string(s.message()), HasSubstr(what));
  // DecodeGrayscale must stop at the gate with the very same error.
  EXPECT_EQ(DecodeGrayscale(b, ImageGateOptions{}).status(), s);
}

TEST(ImageGateTest, OptionsValidate) {
  EXPECT_TRUE(ImageGateOptions{}.Validate().ok());
  ImageGateOptions o;
  o.max_width = 16;
  EXPECT_FALSE(o.Validate().ok());
  o = {};
  o.max_bytes = 0;
  EXPECT_FALSE(o.Validate().ok());
  EXPECT_EQ(InspectImage(ReadFile("aero1.jpg"), o).status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST(ImageGateTest, AcceptsRealJpegAndPng) {
  for (const char* name : {"aero1.jpg", "leuvenA.jpg", "baboon.jpg"}) {
    const cv::Mat photo = Photo(name);
    const std::vector<uint8_t> file = ReadFile(name);  // JFIF, EXIF, ...
    auto info = InspectImage(file, ImageGateOptions{});
    ASSERT_TRUE(info.ok()) << name << ": " << info.status();
    EXPECT_EQ(info->format, ImageFormat::kJpeg);
    EXPECT_EQ(info->width, photo.cols) << name;
    EXPECT_EQ(info->height, photo.rows) << name;
  }
  const cv::Mat graf = Photo("graf1.png");
  auto png = InspectImage(ReadFile("graf1.png"), ImageGateOptions{});
  ASSERT_TRUE(png.ok()) << png.status();
  EXPECT_EQ(png->format, ImageFormat::kPng);
  EXPECT_EQ(png->width, 800);
  EXPECT_EQ(png->height, 640);

  // Frames as a vehicle would encode them, decoded to grey of the same size.
  const cv::Mat grey = Photo("fruits.jpg", cv::IMREAD_GRAYSCALE);
  for (const auto& bytes :
       {testing::EncodeJpeg(grey, 85), testing::EncodePng(grey),
        testing::EncodeJpeg(graf, 90)}) {
    auto decoded = DecodeGrayscale(bytes, ImageGateOptions{});
    ASSERT_TRUE(decoded.ok()) << decoded.status();
    EXPECT_EQ(decoded->type(), CV_8UC1);
    auto info = InspectImage(bytes, ImageGateOptions{});
    EXPECT_EQ(decoded->cols, info->width);
    EXPECT_EQ(decoded->rows, info->height);
  }
  auto lossless = DecodeGrayscale(testing::EncodePng(grey), ImageGateOptions{});
  EXPECT_EQ(cv::norm(*lossless, grey, cv::NORM_INF), 0.0);
}

TEST(ImageGateTest, JpegMarkerWalkHandlesFillBytesAndPadding) {
  std::vector<uint8_t> jpg = ReadFile("aero1.jpg");
  // Fill bytes before the second marker, an RST-less standalone TEM marker,
  // and zero padding after EOI are all legal.
  jpg.insert(jpg.begin() + 2, {0xFF, 0xFF, 0xFF, 0x01});
  jpg.insert(jpg.end(), 16, 0x00);
  auto info = InspectImage(jpg, ImageGateOptions{});
  ASSERT_TRUE(info.ok()) << info.status();
  EXPECT_EQ(info->width, 640);
  EXPECT_EQ(info->height, 480);
}

TEST(ImageGateTest, RejectsEmptyAndOversizedInput) {
  ExpectGateError({}, "empty");
  ImageGateOptions small;
  small.max_bytes = 1000;
  const absl::Status s = InspectImage(ReadFile("aero1.jpg"), small).status();
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(s.message()), HasSubstr("exceeds the limit of 1000"));
}

TEST(ImageGateTest, RejectsTooSmallPng) {
  ExpectGateError(testing::EncodePng(cv::Mat(1, 1, CV_8UC1, cv::Scalar(7))),
                  "PNG of 1 x 1 is outside");
}

TEST(ImageGateTest, RejectsHugeJpegHeaderWithoutDecoding) {
  // A complete, small JPEG whose frame header claims 30000 x 30000.
  std::vector<uint8_t> jpg =
      testing::EncodeJpeg(cv::Mat(16, 16, CV_8UC1, cv::Scalar(90)), 50);
  ASSERT_LT(jpg.size(), 1000u);
  const size_t sof = FindSof(jpg);
  ASSERT_GT(sof, 0u);
  for (size_t at : {sof + 5, sof + 7}) {
    jpg[at] = 30000 >> 8;
    jpg[at + 1] = 30000 & 0xFF;
  }
  ExpectGateError(jpg, "JPEG of 30000 x 30000 is outside");
}

TEST(ImageGateTest, RejectsPngBombWithoutDecoding) {
  const std::vector<uint8_t> bomb = PngBomb();
  EXPECT_LT(bomb.size(), 100u * 1024);  // tens of KB for 400 Mpx
  ExpectGateError(bomb, "PNG of 20000 x 20000 is outside");
}

TEST(ImageGateTest, RejectsTruncatedJpeg) {
  std::vector<uint8_t> jpg = ReadFile("baboon.jpg");
  jpg.resize(jpg.size() / 2);
  ExpectGateError(jpg, "no end-of-image marker");
}

TEST(ImageGateTest, RejectsJpegSegmentRunningPastTheEnd) {
  // SOI, an APP0 whose length claims 0x4000 bytes, EOI.
  std::vector<uint8_t> jpg = {0xFF, 0xD8, 0xFF, 0xE0, 0x40, 0x00, 'J',
                              'F',  'I',  'F',  0x00, 0xFF, 0xD9};
  ExpectGateError(jpg, "has length 16384");
  // A scan before any frame header.
  ExpectGateError({0xFF, 0xD8, 0xFF, 0xDA, 0x00, 0x02, 0xFF, 0xD9},
                  "before the frame header");
}

TEST(ImageGateTest, RejectsOtherFormatsByName) {
  std::vector<uint8_t> tiff = {'I', 'I', '*', 0};
  tiff.resize(200, 0);
  ExpectGateError(tiff, "TIFF");
  std::vector<uint8_t> tiff_be = {'M', 'M', 0, '*'};
  tiff_be.resize(200, 0);
  ExpectGateError(tiff_be, "TIFF");
  std::vector<uint8_t> dicom(300, 0);
  std::copy_n("DICM", 4, dicom.begin() + 128);
  ExpectGateError(dicom, "DICOM");
  std::vector<uint8_t> webp = {'R', 'I', 'F', 'F', 100, 0,   0,   0,
                               'W', 'E', 'B', 'P', 'V', 'P', '8', ' '};
  webp.resize(200, 0);
  ExpectGateError(webp, "WebP");
  std::vector<uint8_t> gif = {'G', 'I', 'F', '8', '9', 'a', 16, 0, 16, 0};
  gif.resize(200, 0);
  ExpectGateError(gif, "GIF");
  std::vector<uint8_t> bmp;
  ASSERT_TRUE(
      cv::imencode(".bmp", cv::Mat(40, 40, CV_8UC1, cv::Scalar(3)), bmp));
  ExpectGateError(bmp, "BMP");
}

TEST(ImageGateTest, RejectsRandomBytes) {
  std::mt19937 rng(42);
  std::vector<uint8_t> noise(4096);
  for (uint8_t& b : noise) b = rng() & 0xFF;
  noise[0] = 0x12;  // not 0xFF / 0x89 by construction
  ExpectGateError(noise, "unrecognised data (first bytes 0x12");
}

TEST(ImageGateTest, RejectsCorruptIhdr) {
  const std::vector<uint8_t> good =
      testing::EncodePng(cv::Mat(64, 64, CV_8UC1, cv::Scalar(50)));
  std::vector<uint8_t> bad = good;
  bad[18] ^= 0x01;  // a width byte: the CRC no longer matches
  ExpectGateError(bad, "IHDR CRC mismatch");
  bad = good;
  PutBe32(bad, 8, 12);  // IHDR length must be 13
  ExpectGateError(bad, "13-byte IHDR");
  // A correct CRC over an impossible bit depth (3) for grey.
  std::vector<uint8_t> png = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1A, '\n'};
  AppendChunk(png, "IHDR", Ihdr(64, 64, 3, 0));
  AppendChunk(png, "IEND", {});
  ExpectGateError(png, "bit depth 3");
  ExpectGateError(std::vector<uint8_t>(good.begin(), good.begin() + 20),
                  "PNG truncated");
}

TEST(ImageGateTest, DecoderFailureIsReportedAfterTheGate) {
  // A valid header and well-formed chunks whose IDAT is not zlib data: the
  // gate and the chunk walk pass it, the decoder cannot produce pixels.
  std::vector<uint8_t> png = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1A, '\n'};
  AppendChunk(png, "IHDR", Ihdr(64, 64, 8, 0));
  AppendChunk(png, "IDAT", std::vector<uint8_t>(40, 0xAB));
  AppendChunk(png, "IEND", {});
  ASSERT_TRUE(InspectImage(png, ImageGateOptions{}).ok());
  const absl::Status s = DecodeGrayscale(png, ImageGateOptions{}).status();
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(s.message()), StartsWith("image decode: "));
}

absl::Status Decode(const std::vector<uint8_t>& b) {
  return DecodeGrayscale(b, ImageGateOptions{}).status();
}

// Issue 14 item 11: half a photo with its end-of-image marker put back has
// a whole header and an EOI, so InspectImage passes it, and OpenCV decoded
// it with a grey lower half. The scan of the entropy-coded data stops it.
TEST(ImageGateTest, RejectsHalfAJpegWithItsEoiPutBack) {
  for (const char* name : {"baboon.jpg", "aero1.jpg", "fruits.jpg"}) {
    SCOPED_TRACE(name);
    std::vector<uint8_t> jpg = ReadFile(name);
    ASSERT_TRUE(Decode(jpg).ok()) << Decode(jpg);
    jpg.resize(jpg.size() / 2);
    jpg.push_back(0xFF);
    jpg.push_back(0xD9);
    absl::StatusOr<ImageInfo> info = InspectImage(jpg, ImageGateOptions{});
    ASSERT_TRUE(info.ok()) << info.status();  // the header alone is fine
    // What OpenCV made of it before: an image, no error.
    const cv::Mat buffer(1, static_cast<int>(jpg.size()), CV_8UC1, jpg.data());
    EXPECT_FALSE(cv::imdecode(buffer, cv::IMREAD_GRAYSCALE).empty());
    const absl::Status s = Decode(jpg);
    EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument) << s;
    EXPECT_THAT(std::string(s.message()),
                StartsWith("image data: JPEG incomplete or corrupt: "));
    EXPECT_EQ(CheckImageData(jpg, *info), s);
  }
  // Progressive files are read whole too.
  const cv::Mat grey = Photo("baboon.jpg", cv::IMREAD_GRAYSCALE);
  std::vector<uint8_t> progressive;
  ASSERT_TRUE(cv::imencode(".jpg", grey, progressive,
                           {cv::IMWRITE_JPEG_PROGRESSIVE, 1}));
  ASSERT_TRUE(Decode(progressive).ok()) << Decode(progressive);
  progressive.resize(progressive.size() / 3);
  progressive.push_back(0xFF);
  progressive.push_back(0xD9);
  EXPECT_EQ(Decode(progressive).code(), absl::StatusCode::kInvalidArgument)
      << Decode(progressive);
}

TEST(ImageGateTest, RejectsCorruptJpegEntropyData) {
  std::vector<uint8_t> jpg = ReadFile("baboon.jpg");
  // A marker (RST7 out of place) in the middle of the first scan.
  const size_t mid = jpg.size() / 2;
  jpg[mid] = 0xFF;
  jpg[mid + 1] = 0xD7;
  const absl::Status s = Decode(jpg);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument) << s;
  EXPECT_THAT(std::string(s.message()), StartsWith("image data: "));
}

TEST(ImageGateTest, RejectsAPngCutInsideAChunkWithIendAppended) {
  const std::vector<uint8_t> whole = ReadFile("graf1.png");
  ASSERT_TRUE(Decode(whole).ok()) << Decode(whole);
  std::vector<uint8_t> png(whole.begin(), whole.begin() + whole.size() / 2);
  AppendChunk(png, "IEND", {});
  ASSERT_TRUE(InspectImage(png, ImageGateOptions{}).ok());
  const absl::Status s = Decode(png);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument) << s;
  EXPECT_THAT(std::string(s.message()), StartsWith("image data: PNG "));

  // A flipped bit in the image data fails its chunk's CRC.
  std::vector<uint8_t> flipped = whole;
  flipped[whole.size() / 2] ^= 0x10;
  EXPECT_THAT(std::string(Decode(flipped).message()), HasSubstr("CRC"));

  // Header and IEND but no image data at all.
  std::vector<uint8_t> empty = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1A, '\n'};
  AppendChunk(empty, "IHDR", Ihdr(64, 64, 8, 0));
  AppendChunk(empty, "IEND", {});
  EXPECT_THAT(std::string(Decode(empty).message()), HasSubstr("no image data"));
}

}  // namespace
}  // namespace topomap::features
