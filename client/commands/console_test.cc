#include "client/commands/console.h"

#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "absl/strings/str_format.h"

namespace topomap::client {
namespace {

// What a name may hold that pasted strings got wrong: quotes, backslashes,
// newlines and other control characters (a NUL included), non-ASCII UTF-8.
std::vector<std::string> AwkwardNames() {
  return {"we\"ird",
          "back\\slash\\",
          "new\nline",
          "tab\tand\rreturn",
          "r\xc3\xa9"
          "cif \xe6\xb5\xb7 \xf0\x9f\x90\x99",
          "\"\\\"\\",
          "{\"deleted\":1}",
          std::string("nul\0byte", 8)};
}

TEST(JsonLineTest, EveryStringComesBackAsItWasAfterParsing) {
  for (const std::string& name : AwkwardNames()) {
    const std::string line =
        JsonLine({{"deleted", name}, {"path", "/tmp/" + name}, {"bytes", 7}});
    ASSERT_FALSE(line.empty());
    EXPECT_EQ(line.back(), '\n');
    // One line: a newline inside a name is escaped.
    EXPECT_EQ(line.find('\n'), line.size() - 1) << line;
    const nlohmann::json j = nlohmann::json::parse(line);
    EXPECT_EQ(j.at("deleted").get<std::string>(), name) << line;
    EXPECT_EQ(j.at("path").get<std::string>(), "/tmp/" + name) << line;
    EXPECT_EQ(j.at("bytes").get<int>(), 7);
  }
}

TEST(JsonLineTest, KeysKeepTheirOrderAndNonAsciiStaysReadable) {
  EXPECT_EQ(JsonLine({{"map_id",
                       "r\xc3\xa9"
                       "cif"},
                      {"bytes", 1},
                      {"a", true}}),
            "{\"map_id\":\"r\xc3\xa9"
            "cif\",\"bytes\":1,\"a\":true}\n");
  EXPECT_EQ(JsonLine({{"deleted", "we\"ird"}}),
            "{\"deleted\":\"we\\\"ird\"}\n");
}

// A file name may hold bytes that are not UTF-8; the line is still valid
// JSON, with U+FFFD in their place.
TEST(JsonLineTest, BytesThatAreNotUtf8BecomeReplacementCharacters) {
  const std::string line = JsonLine({{"path", "/tmp/a\xff\xfe.db"}});
  const nlohmann::json j = nlohmann::json::parse(line);
  EXPECT_EQ(j.at("path").get<std::string>(),
            "/tmp/a\xef\xbf\xbd\xef\xbf\xbd.db");
}

// A value a hair below zero prints as 0.000, not -0.000; a value that
// rounds to -0.001 or beyond keeps its sign, and the rest are unchanged.
TEST(ShownTest, NoNegativeZeroAtThreeDecimals) {
  EXPECT_EQ(absl::StrFormat("%.3f", Shown(-0.0001)), "0.000");
  EXPECT_EQ(absl::StrFormat("%.3f", Shown(-0.0)), "0.000");
  EXPECT_EQ(absl::StrFormat("%.3f", -0.0001), "-0.000");  // what it mends
  EXPECT_EQ(absl::StrFormat("%.3f", Shown(-0.0006)), "-0.001");
  EXPECT_EQ(Shown(0.27), 0.27);
  EXPECT_EQ(Shown(-12.5), -12.5);
}

TEST(ParseEndpointTest, EachForm) {
  auto p = ParseEndpoint("place:7", "cam");
  ASSERT_TRUE(p.ok());
  EXPECT_EQ(p->place_id(), 7);
  auto xy = ParseEndpoint("1.5,-2", "cam");
  ASSERT_TRUE(xy.ok());
  EXPECT_DOUBLE_EQ(xy->position().x(), 1.5);
  EXPECT_DOUBLE_EQ(xy->position().y(), -2);
  auto v = ParseEndpoint("vehicle:auv1", "cam");
  ASSERT_TRUE(v.ok());
  EXPECT_EQ(v->vehicle_id(), "auv1");
}

TEST(ParseEndpointTest, Errors) {
  EXPECT_EQ(ParseEndpoint("place:x", "cam").status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(ParseEndpoint("place:0", "cam").status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(ParseEndpoint("nowhere", "cam").status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(ParseEndpoint("image:/nonexistent.jpg", "cam").status().code(),
            absl::StatusCode::kNotFound);
}

}  // namespace
}  // namespace topomap::client
