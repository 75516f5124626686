#include "client/timestamps_file.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

namespace topomap::client {
namespace {

namespace fs = std::filesystem;

TEST(TimestampsFileTest, SecondsToMicrosIsExact) {
  EXPECT_EQ(*SecondsToMicros("1305031102.175304"), 1305031102175304);
  EXPECT_EQ(*SecondsToMicros("0"), 0);
  EXPECT_EQ(*SecondsToMicros("12.5"), 12500000);
  EXPECT_EQ(*SecondsToMicros("1.0000005"), 1000001);  // half up
  EXPECT_EQ(*SecondsToMicros("1.0000004"), 1000000);
  for (const char* bad : {"", "-1", "1.", ".5", "1e3", "1.2.3", "nan",
                          "1.0123456789", "1234567890123"}) {
    EXPECT_EQ(SecondsToMicros(bad).status().code(),
              absl::StatusCode::kInvalidArgument)
        << bad;
  }
  EXPECT_EQ(MicrosToSeconds(1305031102175304), "1305031102.175304");
  EXPECT_EQ(MicrosToSeconds(5), "0.000005");
}

class TimestampsParseTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ =
        (fs::temp_directory_path() /
         ("timestamps_file_test_" +
          std::string(
              ::testing::UnitTest::GetInstance()->current_test_info()->name())))
            .string();
    fs::create_directories(dir_ + "/rgb");
    for (const char* f : {"rgb/a.png", "rgb/b.JPG", "c.jpeg", "notes.txt"}) {
      std::ofstream(dir_ + "/" + f) << "x";
    }
  }
  void TearDown() override { fs::remove_all(dir_); }

  absl::StatusOr<std::vector<TimestampedImage>> Parse(const std::string& text) {
    return ParseTimestamps(text, "list.txt", dir_ + "/rgb", dir_);
  }
  std::string dir_;
};

TEST_F(TimestampsParseTest, ListedFilesInOrder) {
  auto r = Parse(
      "# timestamp filename\n"
      "\n"
      "1305031102.175304 rgb/a.png\r\n"
      "1305031102.211214\tb.JPG\n"
      "  1305031103 c.jpeg  \n");
  ASSERT_TRUE(r.ok()) << r.status();
  ASSERT_EQ(r->size(), 3u);
  EXPECT_EQ((*r)[0].timestamp_us, 1305031102175304);
  EXPECT_EQ((*r)[0].path, dir_ + "/rgb/a.png");  // the list's folder
  EXPECT_EQ((*r)[0].line, 3);
  EXPECT_EQ((*r)[1].path, dir_ + "/rgb/b.JPG");  // the image folder
  EXPECT_EQ((*r)[2].path, dir_ + "/c.jpeg");
  EXPECT_EQ((*r)[2].timestamp_us, 1305031103000000);
}

TEST_F(TimestampsParseTest, ErrorsNameTheLineAndTheRule) {
  struct Case {
    const char* text;
    absl::StatusCode code;
    const char* message;
  };
  for (const Case& c : std::vector<Case>{
           {"1.0 rgb/a.png extra\n", absl::StatusCode::kInvalidArgument,
            "list.txt:1: want `TIMESTAMP FILENAME` (2 fields), got 3"},
           {"# x\n-1 rgb/a.png\n", absl::StatusCode::kInvalidArgument,
            "list.txt:2: timestamp '-1'"},
           {"2.0 rgb/a.png\n1.5 c.jpeg\n", absl::StatusCode::kInvalidArgument,
            "list.txt:2: timestamps must increase: 1.5 is not after 2.0"},
           {"1 notes.txt\n", absl::StatusCode::kInvalidArgument,
            "list.txt:1: 'notes.txt' is not a .jpg, .jpeg or .png"},
           {"1 rgb/a.png\n2 rgb/missing.png\n", absl::StatusCode::kNotFound,
            "list.txt:2: no image 'rgb/missing.png'"},
           {"# only comments\n\n", absl::StatusCode::kInvalidArgument,
            "list.txt: lists no images"},
       }) {
    auto r = Parse(c.text);
    EXPECT_EQ(r.status().code(), c.code) << c.text << r.status();
    EXPECT_NE(r.status().message().find(c.message), std::string::npos)
        << r.status();
  }
  EXPECT_EQ(ReadTimestampsFile(dir_ + "/none.txt", dir_).status().code(),
            absl::StatusCode::kNotFound);
}

}  // namespace
}  // namespace topomap::client
