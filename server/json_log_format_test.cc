#include "server/json_log_format.h"

#include <gtest/gtest.h>

#include <nlohmann/json.hpp>
#include <sstream>

#include "spdlog/sinks/ostream_sink.h"

namespace topomap::server {
namespace {

TEST(JsonLogFormatTest, EveryLineParsesWithTheMessageIntact) {
  std::ostringstream out;
  auto sink = std::make_shared<spdlog::sinks::ostream_sink_mt>(out);
  spdlog::logger logger("topomapd", sink);
  UseJsonLogFormat(logger);
  const std::string tricky = "map \"we\\ird\"\tname\nsecond line \x01 end";
  logger.info("{}", tricky);
  logger.warn("plain");
  std::istringstream lines(out.str());
  std::string line;
  std::vector<nlohmann::json> parsed;
  while (std::getline(lines, line))
    parsed.push_back(nlohmann::json::parse(line));
  ASSERT_EQ(parsed.size(), 2u) << out.str();
  EXPECT_EQ(parsed[0]["msg"], tricky);
  EXPECT_EQ(parsed[0]["level"], "info");
  EXPECT_EQ(parsed[0]["logger"], "topomapd");
  EXPECT_TRUE(parsed[0]["thread"].is_number());
  const std::string time = parsed[0]["time"];
  EXPECT_EQ(time.size(), 24u) << time;  // 2026-12-17T10:00:00.123Z
  EXPECT_EQ(time.back(), 'Z');
  EXPECT_EQ(parsed[1]["level"], "warning");
  EXPECT_EQ(parsed[1]["msg"], "plain");
}

}  // namespace
}  // namespace topomap::server
