#include "server/ingest_summary.h"

#include <gtest/gtest.h>

#include <sstream>

#include "spdlog/sinks/ostream_sink.h"
#include "spdlog/sinks/ringbuffer_sink.h"

namespace topomap::server {
namespace {

TEST(IngestSummaryTest, OneLinePerMapWithItsCounts) {
  std::ostringstream out;
  auto logger = std::make_shared<spdlog::logger>(
      "t", std::make_shared<spdlog::sinks::ostream_sink_mt>(out));
  logger->set_pattern("%l %v");
  {
    IngestSummary summary(logger, std::chrono::hours(1));
    engine::IngestResult r;
    r.localized = true;
    summary.Record(MapId("reef"), VehicleId("a"), r);
    r.place = PlaceId(7);
    r.revisit = true;
    summary.Record(MapId("reef"), VehicleId("b"), r);
    r = {};
    r.tracking = engine::TrackingState::kLost;
    summary.Record(MapId("reef"), VehicleId("b"), r);
    r.duplicate = true;  // not counted
    summary.Record(MapId("reef"), VehicleId("c"), r);
    summary.Record(MapId("wreck"), VehicleId("a"), engine::IngestResult{});
    summary.Flush();
    const std::string text = out.str();
    EXPECT_NE(text.find("info map reef: 3 frames in "), std::string::npos)
        << text;
    EXPECT_NE(text.find("from 2 vehicle(s), 2 localised, 1 new place(s), 1 "
                        "revisit(s), 1 frame(s) lost"),
              std::string::npos)
        << text;
    EXPECT_NE(text.find("info map wreck: 1 frames"), std::string::npos) << text;
    out.str("");
    summary.Flush();  // nothing new: no line
    EXPECT_EQ(out.str(), "");
  }
}

TEST(IngestSummaryTest, ThePeriodWritesTheLine) {
  // The ring buffer reads under the sink's lock: the summary's thread
  // writes meanwhile.
  auto sink = std::make_shared<spdlog::sinks::ringbuffer_sink_mt>(8);
  auto logger = std::make_shared<spdlog::logger>("t", sink);
  IngestSummary summary(logger, std::chrono::milliseconds(50));
  summary.Record(MapId("reef"), VehicleId("a"), engine::IngestResult{});
  std::vector<std::string> lines;
  for (int i = 0; i < 100 && lines.empty(); ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    lines = sink->last_formatted();
  }
  ASSERT_EQ(lines.size(), 1u);
  EXPECT_NE(lines[0].find("map reef: 1 frames"), std::string::npos) << lines[0];
}

}  // namespace
}  // namespace topomap::server
