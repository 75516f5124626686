#include "server/server_metrics.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

namespace topomap::server {
namespace {

bool Has(const std::string& text, const std::string& line) {
  return text.find(line) != std::string::npos;
}

TEST(ServerMetricsTest, RpcsByServiceMethodAndCode) {
  ServerMetrics m({});
  m.ObserveRpc("/topomap.v1.MappingService/IngestFrame", grpc::StatusCode::OK,
               0.002);
  m.ObserveRpc("/topomap.v1.MappingService/IngestFrame", grpc::StatusCode::OK,
               0.004);
  m.ObserveRpc("/topomap.v1.MapService/DescribeMap",
               grpc::StatusCode::NOT_FOUND, 0.001);
  const std::string t = m.Text();
  EXPECT_TRUE(Has(t,
                  "topomap_rpcs_total{code=\"OK\",method=\"IngestFrame\","
                  "service=\"topomap.v1.MappingService\"} 2"))
      << t;
  EXPECT_TRUE(Has(t,
                  "topomap_rpcs_total{code=\"NOT_FOUND\",method="
                  "\"DescribeMap\",service=\"topomap.v1.MapService\"} 1"))
      << t;
  EXPECT_TRUE(Has(t,
                  "topomap_rpc_duration_seconds_count{code=\"OK\",method="
                  "\"IngestFrame\",service=\"topomap.v1.MappingService\"} 2"))
      << t;
  EXPECT_TRUE(Has(t,
                  "topomap_rpc_duration_seconds_sum{code=\"OK\",method="
                  "\"IngestFrame\",service=\"topomap.v1.MappingService\"} "
                  "0.006"))
      << t;
}

TEST(ServerMetricsTest, FramesStagesAndCheckpoints) {
  ServerMetrics m({});
  engine::IngestResult r;
  r.localized = true;
  m.ObserveFrame(MapId("reef"), r);
  r.localized = false;
  m.ObserveFrame(MapId("reef"), r);
  r.duplicate = true;  // a retry: not a new frame
  m.ObserveFrame(MapId("reef"), r);
  m.ObserveStage(MapId("reef"), "perception", 0.03);
  m.ObserveStage(MapId("reef"), "store", 0.001);
  m.ObserveCheckpoint(0.5);
  const std::string t = m.Text();
  EXPECT_TRUE(Has(t, "topomap_frames_ingested_total{map=\"reef\"} 2")) << t;
  EXPECT_TRUE(Has(t, "topomap_frames_localized_total{map=\"reef\"} 1")) << t;
  EXPECT_TRUE(Has(
      t,
      "topomap_frame_stage_seconds_count{map=\"reef\",stage=\"perception\"} 1"))
      << t;
  EXPECT_TRUE(Has(t, "topomap_checkpoint_seconds_count 1")) << t;
  EXPECT_TRUE(Has(t, "topomap_checkpoint_seconds_sum 0.5")) << t;
}

TEST(ServerMetricsTest, StateGaugesAtScrape) {
  const std::string db = testing::TempDir() + "/metrics-test.db";
  std::ofstream(db) << std::string(1000, 'x');
  int streams = 3;
  MetricsSources s;
  s.open_streams = [&] { return streams; };
  s.watchers = [] { return 1; };
  s.db_path = db;
  ServerMetrics m(s);
  EXPECT_TRUE(Has(m.Text(), "topomap_open_streams 3"));
  streams = 5;  // read again at each scrape
  const std::string t = m.Text();
  EXPECT_TRUE(Has(t, "topomap_open_streams 5")) << t;
  EXPECT_TRUE(Has(t, "topomap_map_watchers 1")) << t;
  EXPECT_TRUE(Has(t, "topomap_database_bytes 1000")) << t;
  std::filesystem::remove(db);
}

TEST(ServerMetricsTest, ListenReportsABusyPort) {
  ServerMetrics a({});
  ASSERT_TRUE(a.Listen("127.0.0.1:0").ok());
  ASSERT_GT(a.port(), 0);
  ServerMetrics b({});
  const absl::Status s = b.Listen("127.0.0.1:" + std::to_string(a.port()));
  EXPECT_EQ(s.code(), absl::StatusCode::kUnavailable) << s;
  EXPECT_NE(s.message().find("--metrics-listen"), std::string::npos) << s;
}

}  // namespace
}  // namespace topomap::server
