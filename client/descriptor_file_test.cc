#include "client/descriptor_file.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <zlib.h>

#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>
#include <opencv2/core.hpp>

#include "absl/strings/str_cat.h"

namespace topomap::client {
namespace {

using ::testing::HasSubstr;

std::string TempPath(const std::string& name) {
  return absl::StrCat(::testing::TempDir(), "descriptor_file_test_", name);
}

std::string WriteText(const std::string& name, const std::string& text) {
  const std::string path = TempPath(name);
  std::ofstream(path) << text;
  return path;
}

std::string Bytes(const cv::Mat& m) {
  return std::string(reinterpret_cast<const char*>(m.data),
                     m.total() * m.elemSize());
}

// Two frames of two sensors, written with cv::FileStorage as a user's
// program would.
struct TwoFrames {
  cv::Mat sift = cv::Mat(3, 128, CV_8U);
  cv::Mat keypoints = (cv::Mat_<float>(3, 2) << 10.5, 20, 30, 40.25, 300, 7);
  cv::Mat sonar = cv::Mat(2, 16, CV_32F);

  TwoFrames() {
    cv::randu(sift, 0, 256);
    cv::randu(sonar, -1.0, 1.0);
  }

  std::string Write(const std::string& name) const {
    const std::string path = TempPath(name);
    cv::FileStorage fs(path, cv::FileStorage::WRITE);
    fs << "sensor"
       << "cam";
    fs << "frames"
       << "[";
    fs << "{"
       << "timestamp" << 12.25 << "keypoints" << keypoints << "descriptors"
       << sift << "}";
    fs << "{"
       << "sensor"
       << "sonar"
       << "timestamp" << 1700000000.123456 << "descriptors" << sonar
       << "altitude" << 2.5 << "pose_prior"
       << "[" << 0.5 << -1.0 << 0.25 << "]"
       << "}";
    fs << "]";
    fs.release();
    return path;
  }
};

class DescriptorFileFormatTest : public ::testing::TestWithParam<std::string> {
};

TEST_P(DescriptorFileFormatTest, ReadsWhatFileStorageWrote) {
  const TwoFrames data;
  const std::string path = data.Write("two." + GetParam());
  absl::StatusOr<DescriptorFile> file = DescriptorFile::Open(path, "unused");
  ASSERT_TRUE(file.ok()) << file.status();
  ASSERT_EQ(file->size(), 2);
  EXPECT_THAT(
      file->dimensions(),
      ::testing::ElementsAre(std::pair<const std::string, int>("cam", 128),
                             std::pair<const std::string, int>("sonar", 16)));

  absl::StatusOr<DescriptorFile::Frame> f0 = file->Read(0);
  ASSERT_TRUE(f0.ok()) << f0.status();
  EXPECT_EQ(f0->sensor_id, "cam");  // the file's default
  EXPECT_EQ(f0->observation.sensor_id(), "cam");
  EXPECT_EQ(f0->timestamp_us, 12250000);
  EXPECT_FALSE(f0->has_pose_prior);
  EXPECT_FALSE(f0->observation.has_altitude_m());
  const v1::PackedDescriptors& d0 = f0->observation.descriptors();
  EXPECT_EQ(d0.encoding(), v1::PackedDescriptors::ENCODING_UINT8);
  EXPECT_EQ(d0.dimension(), 128);
  EXPECT_EQ(d0.data(), Bytes(data.sift));
  EXPECT_EQ(d0.keypoints(), Bytes(data.keypoints));

  absl::StatusOr<DescriptorFile::Frame> f1 = file->Read(1);
  ASSERT_TRUE(f1.ok()) << f1.status();
  EXPECT_EQ(f1->sensor_id, "sonar");
  EXPECT_EQ(f1->timestamp_us, 1700000000123456);
  const v1::PackedDescriptors& d1 = f1->observation.descriptors();
  EXPECT_EQ(d1.encoding(), v1::PackedDescriptors::ENCODING_FLOAT32);
  EXPECT_EQ(d1.dimension(), 16);
  EXPECT_EQ(d1.data(), Bytes(data.sonar));
  EXPECT_TRUE(d1.keypoints().empty());
  EXPECT_DOUBLE_EQ(f1->observation.altitude_m(), 2.5);
  ASSERT_TRUE(f1->has_pose_prior);
  EXPECT_DOUBLE_EQ(f1->pose_prior.x(), 0.5);
  EXPECT_DOUBLE_EQ(f1->pose_prior.y(), -1.0);
  EXPECT_DOUBLE_EQ(f1->pose_prior.heading(), 0.25);

  EXPECT_EQ(file->Read(2).status().code(), absl::StatusCode::kOutOfRange);
  EXPECT_EQ(file->Read(-1).status().code(), absl::StatusCode::kOutOfRange);
}

INSTANTIATE_TEST_SUITE_P(EveryFormat, DescriptorFileFormatTest,
                         ::testing::Values("yml", "yaml", "json", "xml",
                                           "yml.gz", "json.gz"));

// The example of docs/CONSOLE.md, typed by hand: the documented format, not
// only what OpenCV's writer happens to produce.
TEST(DescriptorFileTest, ReadsTheDocumentedHandWrittenYaml) {
  const std::string path = WriteText("hand.yml", R"(%YAML:1.0
---
sensor: sonar
frames:
  - timestamp: 0.5
    descriptors: !!opencv-matrix
      rows: 2
      cols: 4
      dt: u
      data: [ 1, 2, 3, 4, 5, 6, 7, 255 ]
    pose_prior: [ 0.0, 0.0, 0.0 ]
  - timestamp: 1.0
    sensor: cam2
    keypoints: !!opencv-matrix
      rows: 1
      cols: 2
      dt: f
      data: [ 160.5, 120.0 ]
    descriptors: !!opencv-matrix
      rows: 1
      cols: 3
      dt: f
      data: [ 0.5, -1.0, 2.0 ]
    altitude: 3
)");
  absl::StatusOr<DescriptorFile> file = DescriptorFile::Open(path, "cam");
  ASSERT_TRUE(file.ok()) << file.status();
  ASSERT_EQ(file->size(), 2);
  auto f0 = file->Read(0);
  ASSERT_TRUE(f0.ok()) << f0.status();
  EXPECT_EQ(f0->sensor_id, "sonar");
  EXPECT_EQ(f0->timestamp_us, 500000);
  EXPECT_EQ(f0->observation.descriptors().data(),
            std::string("\x01\x02\x03\x04\x05\x06\x07\xff", 8));
  EXPECT_EQ(f0->observation.descriptors().dimension(), 4);
  EXPECT_TRUE(f0->has_pose_prior);
  auto f1 = file->Read(1);
  ASSERT_TRUE(f1.ok()) << f1.status();
  EXPECT_EQ(f1->sensor_id, "cam2");
  const float want_d[3] = {0.5f, -1.0f, 2.0f};
  EXPECT_EQ(f1->observation.descriptors().data(),
            std::string(reinterpret_cast<const char*>(want_d), 12));
  const float want_kp[2] = {160.5f, 120.0f};
  EXPECT_EQ(f1->observation.descriptors().keypoints(),
            std::string(reinterpret_cast<const char*>(want_kp), 8));
  EXPECT_DOUBLE_EQ(f1->observation.altitude_m(), 3.0);
}

TEST(DescriptorFileTest, CallersSensorFloat64AndPointVectors) {
  const std::string path = TempPath("numpy.yml");
  // float64 descriptors (numpy's default) and keypoints as
  // cv::Mat(std::vector<cv::Point2f>): N x 1 with 2 channels.
  const cv::Mat d = (cv::Mat_<double>(2, 3) << 1, 2, 3, 4, 5, 6.5);
  const std::vector<cv::Point2f> points = {{1, 2}, {3, 4}};
  {
    cv::FileStorage fs(path, cv::FileStorage::WRITE);
    fs << "frames"
       << "["
       << "{"
       << "descriptors" << d << "keypoints" << cv::Mat(points) << "}"
       << "]";
  }
  absl::StatusOr<DescriptorFile> file = DescriptorFile::Open(path, "laser");
  ASSERT_TRUE(file.ok()) << file.status();
  auto f = file->Read(0);
  ASSERT_TRUE(f.ok()) << f.status();
  EXPECT_EQ(f->sensor_id, "laser");
  EXPECT_EQ(f->timestamp_us, 0);
  const v1::PackedDescriptors& p = f->observation.descriptors();
  EXPECT_EQ(p.encoding(), v1::PackedDescriptors::ENCODING_FLOAT32);
  cv::Mat want;
  d.convertTo(want, CV_32F);
  EXPECT_EQ(p.data(), Bytes(want));
  const float want_kp[4] = {1, 2, 3, 4};
  EXPECT_EQ(p.keypoints(),
            std::string(reinterpret_cast<const char*>(want_kp), 16));
}

// What Python's cv2.FileStorage writes: numbers as reals, and the pose
// prior as a 3 x 1 float64 matrix (it cannot write a plain list).
TEST(DescriptorFileTest, ReadsWhatPythonWrites) {
  const std::string path = WriteText("python.json", R"({
    "sensor": "sonar",
    "frames": [
        {
            "timestamp": 1.2500000000000000e+01,
            "descriptors": {
                "type_id": "opencv-matrix",
                "rows": 2,
                "cols": 4,
                "dt": "u",
                "data": [ 1, 2, 3, 4, 5, 6, 7, 8 ]
            },
            "pose_prior": {
                "type_id": "opencv-matrix",
                "rows": 3,
                "cols": 1,
                "dt": "d",
                "data": [ 5.0000000000000000e-01, 0.0, -1.5 ]
            }
        }
    ]
})");
  absl::StatusOr<DescriptorFile> file = DescriptorFile::Open(path, "cam");
  ASSERT_TRUE(file.ok()) << file.status();
  auto f = file->Read(0);
  ASSERT_TRUE(f.ok()) << f.status();
  EXPECT_EQ(f->sensor_id, "sonar");
  EXPECT_EQ(f->timestamp_us, 12500000);
  ASSERT_TRUE(f->has_pose_prior);
  EXPECT_DOUBLE_EQ(f->pose_prior.x(), 0.5);
  EXPECT_DOUBLE_EQ(f->pose_prior.y(), 0.0);
  EXPECT_DOUBLE_EQ(f->pose_prior.heading(), -1.5);
  EXPECT_EQ(f->observation.descriptors().data(),
            std::string("\x01\x02\x03\x04\x05\x06\x07\x08", 8));
}

TEST(DescriptorFileTest, MissingFileIsNotFound) {
  auto f = DescriptorFile::Open(TempPath("nonexistent.yml"), "cam");
  EXPECT_EQ(f.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(std::string(f.status().message()), HasSubstr("cannot read"));
}

// Every malformed file is InvalidArgument with a message that says what is
// wrong and, for a frame, which one.
struct BadFile {
  const char* name;
  const char* text;
  const char* message;
};

void PrintTo(const BadFile& bad, std::ostream* os) { *os << bad.name; }

class DescriptorFileErrorTest : public ::testing::TestWithParam<BadFile> {};

TEST_P(DescriptorFileErrorTest, IsInvalidArgumentNamingTheProblem) {
  const BadFile& bad = GetParam();
  const std::string path = WriteText(bad.name, bad.text);
  absl::StatusOr<DescriptorFile> f = DescriptorFile::Open(path, "cam");
  ASSERT_FALSE(f.ok());
  EXPECT_EQ(f.status().code(), absl::StatusCode::kInvalidArgument)
      << f.status();
  EXPECT_THAT(std::string(f.status().message()), HasSubstr(bad.message));
}

constexpr char kMatrixU8[] =
    "!!opencv-matrix\n      rows: 2\n      cols: 4\n      dt: u\n"
    "      data: [ 1, 2, 3, 4, 5, 6, 7, 8 ]\n";

std::string Frame(const std::string& extra) {
  return absl::StrCat("%YAML:1.0\n---\nframes:\n  - descriptors: ", kMatrixU8,
                      extra);
}

const std::vector<BadFile>& BadFiles() {
  static const auto* files = new std::vector<BadFile>{
      {"syntax.yml", "%YAML:1.0\n---\nframes: [ {\n  descriptors: [ 1, 2\n",
       "not a valid OpenCV FileStorage file: line 4: `[` is not closed"},
      {"not_yaml.yml", "this is not yaml at all: [",
       "not a valid OpenCV FileStorage file"},
      {"empty.json", "", "the file is empty"},
      {"indent.yml", "%YAML:1.0\n---\nframes:\n  - sensor: cam\n   x: 1\n",
       "line 5: bad indentation (column 3; the sequence's `-` are at column "
       "2)"},
      {"top_level_list.yml", "%YAML:1.0\n---\n- 1\n",
       "line 3: the top level must be a map with `frames`"},
      {"control.json", "\x01\x02 not json",
       "line 1: a control character (byte 1) at offset 0"},
      {"tab.yml", "%YAML:1.0\nframes:\n\t- 1\n",
       "line 3: a tab in the indentation"},
      {"duplicate.yml", "%YAML:1.0\nsensor: a\nframes: []\nsensor: b\n",
       "line 4: the key 'sensor' appears twice"},
      {"unclosed.xml",
       "<?xml version=\"1.0\"?>\n<opencv_storage>\n<frames>\n<_>\n</frames>\n",
       "line 5: </frames> closes <_> of line 4"},
      {"xml_root.xml", "<?xml version=\"1.0\"?>\n<storage></storage>\n",
       "line 2: the top element is <storage>, not <opencv_storage>"},
      {"uint8_range.yml",
       "%YAML:1.0\n---\nframes:\n  - descriptors: !!opencv-matrix\n"
       "      rows: 1\n      cols: 2\n      dt: u\n      data: [ 1, 256 ]\n",
       "line 5: frame 0: descriptors value 1 is 256, not a uint8 (an integer "
       "0..255)"},
      {"bad_dt.yml",
       "%YAML:1.0\n---\nframes:\n  - descriptors: !!opencv-matrix\n"
       "      rows: 1\n      cols: 1\n      dt: x\n      data: [ 1 ]\n",
       "line 7: frame 0: descriptors dt 'x' is not an element type"},
      {"no_frames.yml", "%YAML:1.0\n---\nsensor: cam\n", "needs `frames`"},
      {"empty_frames.yml", "%YAML:1.0\n---\nframes: []\n", "needs `frames`"},
      {"frame_not_map.yml", "%YAML:1.0\n---\nframes: [ 1, 2 ]\n",
       "frame 0: is not a map"},
      {"no_descriptors.yml", "%YAML:1.0\n---\nframes:\n  - timestamp: 1\n",
       "line 4: frame 0: has no descriptors"},
      {"descriptors_list.yml",
       "%YAML:1.0\n---\nframes:\n  - descriptors: [ 1, 2, 3 ]\n",
       "frame 0: descriptors is not an opencv-matrix"},
      {"short_data.yml",
       "%YAML:1.0\n---\nframes:\n  - descriptors: !!opencv-matrix\n"
       "      rows: 2\n      cols: 4\n      dt: u\n"
       "      data: [ 1, 2, 3, 4, 5, 6, 7 ]\n",
       "frame 0: descriptors is not a valid opencv-matrix"},
      // fuzz/descriptor_file_fuzzer: OpenCV allocated the declared size
      // (here 4 GB) before reading data; now refused for not matching it.
      {"huge_rows.yml",
       "%YAML:1.0\n---\nframes:\n  - descriptors: !!opencv-matrix\n"
       "      rows: 33554432\n      cols: 128\n      dt: u\n"
       "      data: [ 1, 2, 3, 4 ]\n",
       "frame 0: descriptors is not a valid opencv-matrix (33554432 rows x "
       "128 cols x 1 channel(s) declared, data has 4 values"},
      {"huge_rows.json",
       "{ \"frames\": [ { \"descriptors\": { \"type_id\": "
       "\"opencv-matrix\", \"rows\": 2000000000, \"cols\": 2000000000, "
       "\"dt\": \"u\", \"data\": [ 1 ] } } ] }",
       "frame 0: descriptors is not a valid opencv-matrix"},
      {"int32.yml",
       "%YAML:1.0\n---\nframes:\n  - descriptors: !!opencv-matrix\n"
       "      rows: 1\n      cols: 2\n      dt: i\n      data: [ 1, 2 ]\n",
       "are int32 (dt i); want uint8"},
      {"two_channels.yml",
       "%YAML:1.0\n---\nframes:\n  - descriptors: !!opencv-matrix\n"
       "      rows: 1\n      cols: 1\n      dt: \"2f\"\n      data: [ 1, 2 ]\n",
       "must have 1 channel"},
      {"nan.yml",
       "%YAML:1.0\n---\nframes:\n  - descriptors: !!opencv-matrix\n"
       "      rows: 1\n      cols: 2\n      dt: f\n      data: [ 1, .Nan ]\n",
       "contains NaN or Inf"},
      {"no_rows.yml",
       "%YAML:1.0\n---\nframes:\n  - descriptors: !!opencv-matrix\n"
       "      rows: 0\n      cols: 5000\n      dt: u\n      data: []\n",
       "frame 0: descriptors has no rows"},
      {"keypoints_3_cols.yml",
       "%YAML:1.0\n---\nframes:\n  - keypoints: !!opencv-matrix\n"
       "      rows: 2\n      cols: 3\n      dt: f\n"
       "      data: [ 1, 2, 3, 4, 5, 6 ]\n    descriptors: "
       "!!opencv-matrix\n      rows: 2\n      cols: 4\n      dt: u\n"
       "      data: [ 1, 2, 3, 4, 5, 6, 7, 8 ]\n",
       "frame 0: keypoints must be N x 2"},
      {"keypoints_rows.yml",
       "%YAML:1.0\n---\nframes:\n  - keypoints: !!opencv-matrix\n"
       "      rows: 1\n      cols: 2\n      dt: f\n      data: [ 1, 2 ]\n"
       "    descriptors: !!opencv-matrix\n      rows: 2\n      cols: 4\n"
       "      dt: u\n      data: [ 1, 2, 3, 4, 5, 6, 7, 8 ]\n",
       "keypoints have 1 rows for 2 descriptors"},
      {"unknown_key.yml", "%YAML:1.0\n---\nframes:\n  - timestamp_us: 5\n",
       "frame 0: unknown key 'timestamp_us'"},
      {"unknown_top_key.yml", "%YAML:1.0\n---\nframe: []\n",
       "unknown key 'frame'"},
      {"bad_timestamp.yml",
       "%YAML:1.0\n---\nframes:\n  - timestamp: soon\n    descriptors: "
       "!!opencv-matrix\n      rows: 1\n      cols: 1\n      dt: u\n"
       "      data: [ 1 ]\n",
       "frame 0: timestamp must be a number of seconds"},
      {"bad_pose.yml",
       "%YAML:1.0\n---\nframes:\n  - pose_prior: [ 1, 2 ]\n    descriptors: "
       "!!opencv-matrix\n      rows: 1\n      cols: 1\n      dt: u\n"
       "      data: [ 1 ]\n",
       "pose_prior must be [x, y, heading]"},
      {"pose_matrix_of_2.yml",
       "%YAML:1.0\n---\nframes:\n  - pose_prior: !!opencv-matrix\n"
       "      rows: 2\n      cols: 1\n      dt: d\n      data: [ 1., 2. ]\n"
       "    descriptors: !!opencv-matrix\n      rows: 1\n      cols: 1\n"
       "      dt: u\n      data: [ 1 ]\n",
       "pose_prior must be [x, y, heading]"},
      {"bad_altitude.yml",
       "%YAML:1.0\n---\nframes:\n  - altitude: 0\n    descriptors: "
       "!!opencv-matrix\n      rows: 1\n      cols: 1\n      dt: u\n"
       "      data: [ 1 ]\n",
       "altitude must be a number of metres > 0"},
      {"two_dims.yml",
       "%YAML:1.0\n---\nframes:\n"
       "  - descriptors: !!opencv-matrix\n      rows: 1\n      cols: 1\n"
       "      dt: u\n      data: [ 1 ]\n"
       "  - descriptors: !!opencv-matrix\n      rows: 1\n      cols: 2\n"
       "      dt: u\n      data: [ 1, 2 ]\n",
       "frame 1: sensor 'cam' has 2-D descriptors, earlier frames 1-D"},
  };
  return *files;
}

INSTANTIATE_TEST_SUITE_P(Malformed, DescriptorFileErrorTest,
                         ::testing::ValuesIn(BadFiles()),
                         [](const ::testing::TestParamInfo<BadFile>& info) {
                           std::string name = info.param.name;
                           for (char& c : name) {
                             if (!std::isalnum(static_cast<unsigned char>(c)))
                               c = '_';
                           }
                           return name;
                         });

// fuzz/descriptor_file_fuzzer: a NUL byte made OpenCV 4.6's XML parser
// dereference a null pointer (the console crashed, when OpenCV parsed these
// files); no text format holds one, compressed or not.
TEST(DescriptorFileTest, RefusesNulBytesBeforeParsing) {
  const std::string xml =
      std::string("<?xml version=") + std::string(35, '\0') +
      "\"1.0\"?>\n<opencv_storage>\n<frames></frames>\n</opencv_storage>\n";
  const std::string path = TempPath("nul.xml");
  std::ofstream(path, std::ios::binary) << xml;
  absl::StatusOr<DescriptorFile> f = DescriptorFile::Open(path, "cam");
  ASSERT_FALSE(f.ok());
  EXPECT_EQ(f.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(f.status().message()),
              HasSubstr("not a valid OpenCV FileStorage file: line 1: a NUL "
                        "byte at offset 14"));

  const std::string gz = TempPath("nul.yml.gz");
  gzFile out = gzopen(gz.c_str(), "wb");
  ASSERT_NE(out, nullptr);
  const std::string yml = std::string("%YAML:1.0\n---\nsensor: a") + '\0';
  gzwrite(out, yml.data(), yml.size());
  gzclose(out);
  f = DescriptorFile::Open(gz, "cam");
  ASSERT_FALSE(f.ok());
  EXPECT_THAT(std::string(f.status().message()),
              HasSubstr("line 3: a NUL byte at offset 23"));
}

// Inputs found by fuzz/descriptor_file_fuzzer on which OpenCV 4.6's parsers
// dereferenced a null pointer (an XML attribute whose `=` ends a line or
// the file) or looped for ever (YAML: a line starting with `---` that goes
// on; an indented key, then a line without `:` ending in a word with `-`;
// docs/SECURITY.md). Our parser reads them as errors naming the line.
TEST(DescriptorFileTest, WhatCrashedOrHungOpenCvIsAnErrorNamingTheLine) {
  const struct {
    std::string text;
    std::string message;
  } cases[] = {
      {"<?xml version=", "line 1: `<?` is not closed"},
      {"<?xml version=\r\r\r\r\r\",sion=<seneos-s\"?>",
       "line 1: the <opencv_storage> element belongs here"},
      {"<?xml version=\"1.0\"?>\n<opencv_storage>\n<a b= \n",
       "line 4: the attribute b's value must be quoted"},
      {"%YAML:1.0\n---- x\n---- x\n", "line 3: a second top-level value"},
      {"%YAML:1.0\n--- ] s:e\n10---\nx",
       "line 2: the document marker `---` must stand alone on its line"},
      {"%YAML:1.0\n   s:2\nncv-\n",
       "line 3: bad indentation (column 0; the top level is at column 3)"},
      {"%YAML:1.0\n s: [1, 2]\nabc--  \r\n",
       "line 3: bad indentation (column 0; the top level is at column 1)"},
      {"%YAML:1.0\n  - timespys:\xc3\xa9\xff\n  ncv-matrix\n",
       "line 3: a second top-level value"},
  };
  for (const auto& c : cases) {
    const std::string path = WriteText("opencv_hazard.yml", c.text);
    absl::StatusOr<DescriptorFile> f = DescriptorFile::Open(path, "cam");
    ASSERT_FALSE(f.ok()) << c.text;
    EXPECT_EQ(f.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(std::string(f.status().message()),
                HasSubstr("not a valid OpenCV FileStorage file: " + c.message))
        << c.text;
  }
  // `=` at the end of a line is fine in YAML; so are words ending in `-`
  // and negative exponents.
  const std::string yml =
      WriteText("equals.yml",
                "%YAML:1.0\n---\nsensor: \"a=\"\nframes:\n  - descriptors: "
                "!!opencv-matrix\n      rows: 1\n      cols: 1\n      dt: u\n"
                "      data: [ 1 ]\n");
  EXPECT_TRUE(DescriptorFile::Open(yml, "cam").ok());
  const std::string dash =
      WriteText("dash_ok.yml",
                "%YAML:1.0\n---\nsensor: cam-\nframes:\n  - descriptors: "
                "!!opencv-matrix\n      rows: 1\n      cols: 1\n      dt: f\n"
                "      data: [ -1.5e-05 ]\n");
  absl::StatusOr<DescriptorFile> f = DescriptorFile::Open(dash, "x");
  ASSERT_TRUE(f.ok()) << f.status();
  EXPECT_EQ(f->Read(0)->sensor_id, "cam-");
}

// The limits (DescriptorFile::Limits): each refuses before the memory it
// guards is taken, naming the line and the rule.
TEST(DescriptorFileTest, RefusesTextBeyondTheSizeLimitEvenCompressed) {
  std::string text = "%YAML:1.0\n---\nframes:\n  - descriptors: ";
  text += kMatrixU8;
  text += std::string(5000, '#') + "\n";
  DescriptorFile::Limits limits;
  limits.max_bytes = 4096;
  limits.max_line_bytes = 1 << 20;
  const std::string plain = WriteText("big.yml", text);
  absl::StatusOr<DescriptorFile> f = DescriptorFile::Open(plain, "cam", limits);
  ASSERT_FALSE(f.ok());
  EXPECT_EQ(f.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(f.status().message()),
              HasSubstr("the text is longer than 4096 bytes (after gunzip"));
  // A gzip bomb: 5 KB of text compresses to far less than the limit.
  const std::string gz = TempPath("big.yml.gz");
  gzFile out = gzopen(gz.c_str(), "wb");
  ASSERT_NE(out, nullptr);
  gzwrite(out, text.data(), text.size());
  gzclose(out);
  std::ifstream in(gz, std::ios::binary | std::ios::ate);
  EXPECT_LT(static_cast<int64_t>(in.tellg()), 4096);
  f = DescriptorFile::Open(gz, "cam", limits);
  ASSERT_FALSE(f.ok());
  EXPECT_THAT(std::string(f.status().message()),
              HasSubstr("the text is longer than 4096 bytes (after gunzip"));
  // Under the default limits the same file reads.
  EXPECT_TRUE(DescriptorFile::Open(gz, "cam").ok());
}

TEST(DescriptorFileTest, RefusesALineBeyondTheLineLimit) {
  const std::string path = WriteText(
      "long_line.yml",
      absl::StrCat("%YAML:1.0\n---\nframes:\n  - descriptors: ", kMatrixU8,
                   "    sensor: ", std::string(100, 'x'), "\n"));
  DescriptorFile::Limits limits;
  limits.max_line_bytes = 64;
  absl::StatusOr<DescriptorFile> f = DescriptorFile::Open(path, "cam", limits);
  ASSERT_FALSE(f.ok());
  EXPECT_EQ(f.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(f.status().message()),
              HasSubstr("line 9: the line is longer than 64 bytes"));
  EXPECT_TRUE(DescriptorFile::Open(path, "cam").ok());
}

TEST(DescriptorFileTest, RefusesNestingBeyondTheDepthLimit) {
  // 17 levels: the top map and 16 sequences.
  const std::string deep = WriteText(
      "deep.yml", absl::StrCat("%YAML:1.0\n---\nframes: ", std::string(16, '['),
                               std::string(16, ']'), "\n"));
  absl::StatusOr<DescriptorFile> f = DescriptorFile::Open(deep, "cam");
  ASSERT_FALSE(f.ok());
  EXPECT_EQ(f.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(f.status().message()),
              HasSubstr("line 3: nested deeper than 16 levels"));
  // The same in XML, and a million levels return as quickly.
  const std::string xml =
      WriteText("deep.xml", absl::StrCat(
                                "<?xml version=\"1.0\"?>\n<opencv_storage>\n",
                                [] {
                                  std::string s;
                                  for (int i = 0; i < 1000000; ++i) s += "<_>";
                                  return s;
                                }(),
                                "\n"));
  f = DescriptorFile::Open(xml, "cam");
  ASSERT_FALSE(f.ok());
  EXPECT_THAT(std::string(f.status().message()),
              HasSubstr("line 3: nested deeper than 16 levels"));
}

TEST(DescriptorFileTest, RefusesMoreValuesThanTheNodeLimit) {
  std::string text = "%YAML:1.0\n---\nframes:\n";
  for (int i = 0; i < 10; ++i) {
    absl::StrAppend(&text, "  - descriptors: ", kMatrixU8);
  }
  const std::string path = WriteText("many.yml", text);
  // Each frame is 6 nodes (the frame, `descriptors`, rows, cols, dt,
  // data), and `frames` one: 61; the data's numbers do not count.
  DescriptorFile::Limits limits;
  limits.max_nodes = 60;
  absl::StatusOr<DescriptorFile> f = DescriptorFile::Open(path, "cam", limits);
  ASSERT_FALSE(f.ok());
  EXPECT_EQ(f.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(f.status().message()),
              HasSubstr("more than 60 values"));
  limits.max_nodes = 61;
  f = DescriptorFile::Open(path, "cam", limits);
  ASSERT_TRUE(f.ok()) << f.status();
  EXPECT_EQ(f->size(), 10);
}

// XML writes a one-value sequence as a scalar: still a 1 x 1 matrix.
TEST(DescriptorFileTest, ReadsAOneValueXmlMatrix) {
  const std::string path = WriteText(
      "one.xml",
      "<?xml version=\"1.0\"?>\n<opencv_storage>\n<frames>\n  <_>\n"
      "    <descriptors type_id=\"opencv-matrix\">\n      <rows>1</rows>\n"
      "      <cols>1</cols>\n      <dt>u</dt>\n      <data>\n        7</data>"
      "</descriptors>\n    <sensor>&quot;a&lt;b&quot;</sensor></_></frames>\n"
      "</opencv_storage>\n");
  absl::StatusOr<DescriptorFile> f = DescriptorFile::Open(path, "cam");
  ASSERT_TRUE(f.ok()) << f.status();
  auto frame = f->Read(0);
  ASSERT_TRUE(frame.ok());
  EXPECT_EQ(frame->observation.descriptors().data(), std::string("\x07", 1));
  EXPECT_EQ(frame->sensor_id, "\"a<b\"");
}

TEST(DescriptorFileTest, RejectsDescriptorsLongerThanTheServerTakes) {
  const std::string path = TempPath("wide.yml");
  {
    cv::FileStorage fs(path, cv::FileStorage::WRITE);
    fs << "frames"
       << "["
       << "{"
       << "descriptors" << cv::Mat(1, 4097, CV_8U, cv::Scalar(1)) << "}"
       << "]";
  }
  auto f = DescriptorFile::Open(path, "cam");
  ASSERT_FALSE(f.ok());
  EXPECT_EQ(f.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(f.status().message()),
              HasSubstr("4097 columns, at most 4096"));
}

TEST(DescriptorFileTest, ErrorsNameTheFrame) {
  // A good frame, then a bad one: the message says which.
  const std::string path =
      WriteText("second_bad.yml", Frame("  - descriptors: [ 1 ]\n"));
  auto f = DescriptorFile::Open(path, "cam");
  ASSERT_FALSE(f.ok());
  EXPECT_THAT(std::string(f.status().message()),
              HasSubstr("line 9: frame 1: descriptors"));
  EXPECT_THAT(std::string(f.status().message()), HasSubstr(path));
}

TEST(DescriptorFileTest, HasDescriptorFileName) {
  for (const char* yes : {"a.yml", "a.yaml", "A.JSON", "dir/a.xml", "a.yml.gz",
                          "a.xml.GZ", "a.json.gz"}) {
    EXPECT_TRUE(DescriptorFile::HasDescriptorFileName(yes)) << yes;
  }
  for (const char* no :
       {"a.mp4", "a.avi", "frames", "a.gz", "a.yml.bak", "a.jpg", "yml"}) {
    EXPECT_FALSE(DescriptorFile::HasDescriptorFileName(no)) << no;
  }
}

}  // namespace
}  // namespace topomap::client
