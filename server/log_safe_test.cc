#include "server/log_safe.h"

#include <gtest/gtest.h>

#include <string>

namespace topomap::server {
namespace {

TEST(LogSafeTest, KeepsPrintableTextAndEscapesTheRest) {
  EXPECT_EQ(LogSafe("auv-1 reef"), "auv-1 reef");
  EXPECT_EQ(LogSafe("a\nb"), "a\\x0ab");
  EXPECT_EQ(LogSafe("x\\y"), "x\\\\y");
  EXPECT_EQ(LogSafe(std::string("n\0l", 3)), "n\\x00l");
  EXPECT_EQ(LogSafe("\x1b[31mred"), "\\x1b[31mred");
  EXPECT_EQ(LogSafe("\xc3\xa9"), "\\xc3\\xa9");
}

TEST(LogSafeTest, CutsLongText) {
  const std::string big(8 << 20, 'm');
  const std::string safe = LogSafe(big);
  EXPECT_LT(safe.size(), 200u);
  EXPECT_EQ(safe.substr(0, 128), std::string(128, 'm'));
  EXPECT_NE(safe.find("(+8388480 bytes)"), std::string::npos);
  EXPECT_EQ(LogSafe("abcdef", 3), "abc...(+3 bytes)");
}

}  // namespace
}  // namespace topomap::server
