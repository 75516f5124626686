// --metrics-listen and the logs (issue 17 item 1), against the real
// topomapd: frames ingested through the real client library move the
// counters and histograms scraped over HTTP, the state gauges follow the
// map and its watchers, and --log-format json writes one JSON object per
// line with frames at debug and the per-map summary at info.
#include <gtest/gtest.h>

#include <filesystem>
#include <nlohmann/json.hpp>
#include <regex>
#include <sstream>
#include <thread>

#include "absl/strings/str_cat.h"
#include "client/topomap_client.h"
#include "tests/server_process.h"
#include "tests/test_scene.h"

// Last: its macros clash with Eigen's templates (seen with 0.11.4).
#include <httplib.h>  // NOLINT(build/include_order)

namespace topomap::tests {
namespace {

constexpr int kFrames = 6;

// The value of the sample `series` (name and labels exactly as served),
// or -1 when the scrape has no such line.
double Sample(const std::string& text, const std::string& series) {
  std::istringstream in(text);
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind(series + " ", 0) == 0) {
      return std::stod(line.substr(series.size() + 1));
    }
  }
  return -1;
}

class MetricsTest : public ::testing::Test {
 protected:
  void SetUp() override {
    char tmpl[] = "/tmp/topomap-metrics-XXXXXX";
    ASSERT_NE(mkdtemp(tmpl), nullptr);
    dir_ = tmpl;
    ServerProcess::Options so;
    so.dir = dir_;
    so.default_args = false;  // its --log-level info would come twice
    so.args = {"--listen",
               "127.0.0.1:0",
               "--db",
               dir_ + "/topomap.db",
               "--metrics-listen",
               "127.0.0.1:0",
               "--log-format",
               "json",
               "--log-level",
               "debug",
               "--log-summary-seconds",
               "1"};
    auto s = ServerProcess::Start(so);
    ASSERT_TRUE(s.ok()) << s.status();
    server_ = *std::move(s);
    std::smatch m;
    const std::string log = server_->Log();
    ASSERT_TRUE(std::regex_search(
        log, m, std::regex(R"(metrics at http://127\.0\.0\.1:(\d+)/metrics)")))
        << log;
    metrics_port_ = std::stoi(m[1]);
    client::ClientOptions o;
    o.server = server_->address();
    auto c = client::TopomapClient::Create(o);
    ASSERT_TRUE(c.ok()) << c.status();
    client_ = *std::move(c);
  }
  std::string Scrape() {
    httplib::Client http("127.0.0.1", metrics_port_);
    auto res = http.Get("/metrics");
    EXPECT_TRUE(res) << "no answer from the metrics endpoint";
    if (!res) return "";
    EXPECT_EQ(res->status, 200);
    return res->body;
  }
  void TearDown() override {
    server_.reset();
    std::filesystem::remove_all(dir_);
  }
  std::string dir_;
  std::unique_ptr<ServerProcess> server_;
  int metrics_port_ = 0;
  std::unique_ptr<client::TopomapClient> client_;
};

TEST_F(MetricsTest, IngestMovesTheCountersAndGauges) {
  const std::string before = Scrape();
  const std::string ingest_ok =
      "topomap_rpcs_total{code=\"OK\",method=\"IngestFrame\","
      "service=\"topomap.v1.MappingService\"}";
  EXPECT_LE(Sample(before, ingest_ok), 0) << before;
  EXPECT_EQ(Sample(before, "topomap_maps"), 0) << before;

  ASSERT_TRUE(client_->CreateMap(TestScene::NewMap("reef")).ok());
  const TestScene& scene = TestScene::Get();
  for (int i = 0; i < kFrames; ++i) {
    const std::vector<uint8_t> jpeg =
        scene.Jpeg(Pose2d{1.5 + 0.06 * i, 1.5, 0.0});
    auto r = client_->IngestImage("reef", "auv1", i, "cam",
                                  std::string(jpeg.begin(), jpeg.end()),
                                  1000000 + 200000 * i);
    ASSERT_TRUE(r.ok()) << r.status();
  }
  EXPECT_EQ(client_->DescribeMap("no-such-map").status().code(),
            absl::StatusCode::kNotFound);

  const std::string t = Scrape();
  EXPECT_EQ(Sample(t, ingest_ok), kFrames) << t;
  EXPECT_EQ(Sample(t,
                   "topomap_rpc_duration_seconds_count{code=\"OK\",method="
                   "\"IngestFrame\",service=\"topomap.v1.MappingService\"}"),
            kFrames)
      << t;
  EXPECT_GT(Sample(t,
                   "topomap_rpc_duration_seconds_sum{code=\"OK\",method="
                   "\"IngestFrame\",service=\"topomap.v1.MappingService\"}"),
            0)
      << t;
  EXPECT_EQ(Sample(t,
                   "topomap_rpcs_total{code=\"NOT_FOUND\",method="
                   "\"DescribeMap\",service=\"topomap.v1.MapService\"}"),
            1)
      << t;
  EXPECT_EQ(Sample(t, "topomap_frames_ingested_total{map=\"reef\"}"), kFrames)
      << t;
  for (const char* stage : {"perception", "apply", "store"}) {
    EXPECT_EQ(Sample(t, absl::StrCat("topomap_frame_stage_seconds_count{map="
                                     "\"reef\",stage=\"",
                                     stage, "\"}")),
              kFrames)
        << stage << "\n"
        << t;
  }
  EXPECT_EQ(Sample(t, "topomap_maps"), 1) << t;
  EXPECT_GT(Sample(t, "topomap_cells{map=\"reef\",sensor=\"cam\"}"), 0) << t;
  EXPECT_GE(Sample(t, "topomap_places{map=\"reef\"}"), 1) << t;
  double vehicles = 0;
  for (const char* state : {"tracking", "coasting", "lost", "relocalised"}) {
    const double n = Sample(
        t,
        absl::StrCat("topomap_vehicles{map=\"reef\",state=\"", state, "\"}"));
    ASSERT_GE(n, 0) << state << "\n" << t;
    vehicles += n;
  }
  EXPECT_EQ(vehicles, 1) << t;
  EXPECT_GT(Sample(t, "topomap_database_bytes"), 0) << t;
  EXPECT_EQ(Sample(t, "topomap_map_watchers"), 0) << t;

  // A watcher shows in the gauges while it is open.
  auto stub = v1::InspectionService::NewStub(server_->channel());
  grpc::ClientContext ctx;
  v1::WatchMapRequest req;
  req.set_map_id("reef");
  auto reader = stub->WatchMap(&ctx, req);
  double watchers = 0;
  std::string during;
  for (int i = 0; i < 100 && watchers < 1; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    during = Scrape();
    watchers = Sample(during, "topomap_map_watchers");
  }
  EXPECT_EQ(watchers, 1) << during;
  EXPECT_GE(Sample(during, "topomap_open_streams"), 1) << during;
  ctx.TryCancel();
  reader->Finish();
}

TEST_F(MetricsTest, JsonLinesFramesAtDebugAndASummaryAtInfo) {
  ASSERT_TRUE(client_->CreateMap(TestScene::NewMap("reef")).ok());
  const TestScene& scene = TestScene::Get();
  for (int i = 0; i < 3; ++i) {
    const std::vector<uint8_t> jpeg =
        scene.Jpeg(Pose2d{1.5 + 0.06 * i, 1.5, 0.0});
    ASSERT_TRUE(client_
                    ->IngestImage("reef", "auv1", i, "cam",
                                  std::string(jpeg.begin(), jpeg.end()))
                    .ok());
  }
  ASSERT_EQ(server_->Stop(), 0);
  std::istringstream lines(server_->Log());
  std::string line;
  int frames_at_debug = 0, frames_at_info = 0, summaries = 0, parsed = 0;
  int summarised = 0;  // the frames the summaries count, 1 s apart
  while (std::getline(lines, line)) {
    if (line.empty() || line[0] != '{') continue;    // the re-exec's stderr
    nlohmann::json j = nlohmann::json::parse(line);  // throws if not JSON
    ++parsed;
    const std::string msg = j["msg"];
    if (msg.rfind("IngestFrame map=reef", 0) == 0) {
      (j["level"] == "debug" ? frames_at_debug : frames_at_info)++;
    }
    std::smatch m;
    if (std::regex_search(msg, m,
                          std::regex(R"(^map reef: (\d+) frames in )"))) {
      EXPECT_EQ(j["level"], "info") << line;
      ++summaries;
      summarised += std::stoi(m[1]);
    }
  }
  EXPECT_GT(parsed, 5);
  EXPECT_EQ(frames_at_debug, 3);
  EXPECT_EQ(frames_at_info, 0);
  EXPECT_GE(summaries, 1) << server_->Log();
  EXPECT_EQ(summarised, 3) << server_->Log();
}

}  // namespace
}  // namespace topomap::tests
