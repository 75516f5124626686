#include "server/web/http_front.h"

#include <gtest/gtest.h>

#include <condition_variable>
#include <mutex>
#include <nlohmann/json.hpp>
#include <random>
#include <thread>

#include "core/engine/map_engine.h"
#include "server/proto_conversion.h"
#include "spdlog/logger.h"

// Last: its macros clash with Eigen's templates (seen with 0.11.4).
#include <httplib.h>  // NOLINT(build/include_order)

namespace topomap::server::web {
namespace {

using nlohmann::json;

// Reads an event stream on a thread of its own until destroyed.
class EventReader {
 public:
  EventReader(int port, const std::string& path,
              const httplib::Headers& headers = {})
      : client_("127.0.0.1", port) {
    client_.set_read_timeout(60);
    thread_ = std::thread([this, path, headers] {
      client_.Get(
          path, headers,
          [this](const httplib::Response& r) {
            std::lock_guard lock(mu_);
            status_ = r.status;
            content_type_ = r.get_header_value("Content-Type");
            return true;
          },
          [this](const char* data, size_t n) {
            std::lock_guard lock(mu_);
            text_.append(data, n);
            cv_.notify_all();
            return !stop_;
          });
      std::lock_guard lock(mu_);
      ended_ = true;
      cv_.notify_all();
    });
  }
  ~EventReader() {
    {
      std::lock_guard lock(mu_);
      stop_ = true;
    }
    client_.stop();
    thread_.join();
  }
  // True once the stream's text holds `needle` (false if it ended first or
  // nothing came within a minute: a bound, not a measurement).
  bool WaitFor(const std::string& needle) {
    std::unique_lock lock(mu_);
    return cv_.wait_for(lock, std::chrono::seconds(60), [&] {
      return text_.find(needle) != std::string::npos || ended_;
    }) && text_.find(needle) != std::string::npos;
  }
  bool WaitEnded() {
    std::unique_lock lock(mu_);
    return cv_.wait_for(lock, std::chrono::seconds(60), [&] { return ended_; });
  }
  std::string text() {
    std::lock_guard lock(mu_);
    return text_;
  }
  int status() {
    std::lock_guard lock(mu_);
    return status_;
  }
  std::string content_type() {
    std::lock_guard lock(mu_);
    return content_type_;
  }

 private:
  httplib::Client client_;
  std::mutex mu_;
  std::condition_variable cv_;
  std::string text_, content_type_;
  int status_ = 0;
  bool stop_ = false, ended_ = false;
  std::thread thread_;
};

class HttpFrontTest : public ::testing::Test {
 protected:
  void SetUp() override {
    engine_.SetListener([this](const MapId& map, const VehicleId& vehicle,
                               const engine::IngestResult& r,
                               const engine::FrameChanges& changes) {
      if (!r.duplicate && hub_.HasWatchers(map)) {
        hub_.Publish(map, ChangeToProto(map, engine::ApiFrame::kImage, vehicle,
                                        r, changes));
      }
    });
    ASSERT_TRUE(engine_.CreateMap(map_, engine::MapOptions()).ok());
    ASSERT_TRUE(engine_
                    .AddSensor(map_, engine::SensorConfig::Descriptors(
                                         SensorId("sonar"), 16, 1.0))
                    .ok());
    ctx_.engine = &engine_;
    ctx_.hub = &hub_;
    ctx_.authorizer = &authorizer_;
    ctx_.logger = std::make_shared<spdlog::logger>("web-test");
    ctx_.stream_limiter = &limiter_;
  }
  void StartFront(HttpFrontOptions o = {}) {
    o.keepalive = std::chrono::milliseconds(100);
    auto f = HttpFront::Start(o, ctx_);
    ASSERT_TRUE(f.ok()) << f.status();
    front_ = *std::move(f);
    http_ = std::make_unique<httplib::Client>("127.0.0.1", front_->port());
  }
  void Ingest(int from, int to) {
    std::uniform_real_distribution<float> value(0.0f, 255.0f);
    for (int i = from; i < to; ++i) {
      engine::FrameInput f;
      f.map = map_;
      f.vehicle = VehicleId("auv1");
      f.sequence = i;
      f.pose_prior = Pose2d{1.0 + 0.1 * i, 1.0, 0.0};
      engine::SensorObservation o;
      o.sensor = SensorId("sonar");
      o.descriptors.resize(24, 16);
      for (int r = 0; r < 24; ++r) {
        for (int c = 0; c < 16; ++c) o.descriptors(r, c) = value(rng_);
      }
      f.observations.push_back(std::move(o));
      ASSERT_TRUE(engine_.Ingest(f).ok()) << i;
    }
  }
  json GetJson(const std::string& path, int want_status) {
    auto res = http_->Get(path);
    EXPECT_TRUE(res) << path;
    if (!res) return json();
    EXPECT_EQ(res->status, want_status) << path << ": " << res->body;
    EXPECT_EQ(res->get_header_value("Content-Type"), "application/json");
    return json::parse(res->body);
  }

  std::mt19937 rng_{3};
  engine::MapEngine engine_;
  WatchHub hub_{1000};
  TokenAuthorizer authorizer_;
  StreamLimiter limiter_{StreamLimits{}};
  ServiceContext ctx_;
  const MapId map_{"reef"};
  std::unique_ptr<HttpFront> front_;
  std::unique_ptr<httplib::Client> http_;
};

TEST_F(HttpFrontTest, ServesTheEmbeddedPage) {
  StartFront();
  auto page = http_->Get("/");
  ASSERT_TRUE(page);
  EXPECT_EQ(page->status, 200);
  EXPECT_EQ(page->get_header_value("Content-Type"), "text/html; charset=utf-8");
  EXPECT_NE(page->body.find("<script src=\"app.js\""), std::string::npos);
  EXPECT_NE(page->body.find("style.css"), std::string::npos);
  EXPECT_EQ(page->get_header_value("Content-Security-Policy")
                .rfind("default-src 'self'", 0),
            0u);
  auto js = http_->Get("/app.js");
  ASSERT_TRUE(js);
  EXPECT_EQ(js->status, 200);
  EXPECT_EQ(js->get_header_value("Content-Type"),
            "text/javascript; charset=utf-8");
  EXPECT_NE(js->body.find("EventSource"), std::string::npos);
  auto css = http_->Get("/style.css");
  ASSERT_TRUE(css);
  EXPECT_EQ(css->status, 200);
  EXPECT_EQ(css->get_header_value("Content-Type"), "text/css; charset=utf-8");
  auto missing = http_->Get("/nothing.js");
  ASSERT_TRUE(missing);
  EXPECT_EQ(missing->status, 404);
}

TEST_F(HttpFrontTest, MapsAndGraphAreTheEngines) {
  Ingest(0, 8);
  StartFront();
  const json maps = GetJson("/api/maps", 200);
  ASSERT_EQ(maps["maps"].size(), 1u);
  EXPECT_EQ(maps["maps"][0]["id"], "reef");
  EXPECT_EQ(maps["maps"][0]["frames"], 8);
  const json g = GetJson("/api/maps/reef/graph", 200);
  auto info = engine_.Describe(map_);
  ASSERT_TRUE(info.ok());
  EXPECT_EQ(g["places"].size(), static_cast<size_t>(info->places));
  EXPECT_FALSE(g.contains("cells"));
  ASSERT_EQ(g["vehicles"].size(), 1u);
  EXPECT_EQ(g["vehicles"][0]["id"], "auv1");
  EXPECT_EQ(GetJson("/api/maps/reef/graph?cells=1", 200)["cells"].size(),
            static_cast<size_t>(info->nodes));
  const json missing = GetJson("/api/maps/atlantis/graph", 404);
  EXPECT_EQ(missing["code"], "NOT_FOUND");
  EXPECT_EQ(GetJson("/api/maps/%01bad/graph", 400)["code"], "INVALID_ARGUMENT");
}

TEST_F(HttpFrontTest, PathIsThePlannersBetweenTwoPlaces) {
  Ingest(0, 12);
  StartFront();
  const json g = GetJson("/api/maps/reef/graph", 200);
  ASSERT_GE(g["places"].size(), 3u);
  const int64_t first = g["places"].front()["id"];
  const int64_t last = g["places"].back()["id"];
  const json p =
      GetJson("/api/maps/reef/path?from=" + std::to_string(first) +
                  "&to=" + std::to_string(last) + "&algorithm=dijkstra",
              200);
  ASSERT_GE(p["places"].size(), 2u);
  EXPECT_EQ(p["places"].front(), first);
  EXPECT_EQ(p["places"].back(), last);
  EXPECT_EQ(p["positions"].size(), p["places"].size());
  EXPECT_GT(p["cost"].get<double>(), 0.0);
  EXPECT_EQ(p["algorithm"], "Dijkstra");
  EXPECT_EQ(GetJson("/api/maps/reef/path?from=1", 400)["code"],
            "INVALID_ARGUMENT");
  EXPECT_EQ(
      GetJson("/api/maps/reef/path?from=1&to=2&algorithm=bfs", 400)["code"],
      "INVALID_ARGUMENT");
  EXPECT_EQ(GetJson("/api/maps/reef/path?from=1&to=99999", 404)["code"],
            "NOT_FOUND");
}

TEST_F(HttpFrontTest, EventStreamSendsReadyThenEachCommittedFrame) {
  Ingest(0, 2);
  StartFront();
  EventReader events(front_->port(), "/api/maps/reef/events");
  ASSERT_TRUE(events.WaitFor("event: ready\n")) << events.text();
  EXPECT_EQ(events.status(), 200);
  EXPECT_EQ(events.content_type(), "text/event-stream");
  Ingest(2, 5);
  ASSERT_TRUE(events.WaitFor("\"sequence\":4")) << events.text();
  // Each change is one "event: change" with its JSON on one data line.
  std::vector<json> changes;
  const std::string text = events.text();
  for (size_t at = text.find("event: change\ndata: "); at != std::string::npos;
       at = text.find("event: change\ndata: ", at + 1)) {
    const size_t begin = at + std::string("event: change\ndata: ").size();
    changes.push_back(
        json::parse(text.substr(begin, text.find('\n', begin) - begin)));
  }
  ASSERT_EQ(changes.size(), 3u) << text;
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(changes[i]["vehicle"], "auv1");
    EXPECT_EQ(changes[i]["sequence"], 2 + i);
    EXPECT_NEAR(changes[i]["pose"]["x"].get<double>(), 1.2 + 0.1 * i, 1e-9);
  }
  EXPECT_EQ(hub_.WatcherCount(), 1);
  // Deleting the map ends the stream with a "deleted" event.
  ASSERT_TRUE(engine_.DeleteMap(map_).ok());
  hub_.CloseMap(map_);
  ASSERT_TRUE(events.WaitFor("event: deleted\n")) << events.text();
  ASSERT_TRUE(events.WaitEnded());
}

TEST_F(HttpFrontTest, EventStreamOfAMissingMapIs404AndLeavesNoWatcher) {
  StartFront();
  const json j = GetJson("/api/maps/atlantis/events", 404);
  EXPECT_EQ(j["code"], "NOT_FOUND");
  EXPECT_EQ(hub_.WatcherCount(), 0);
  EXPECT_EQ(limiter_.open(), 0);
}

TEST_F(HttpFrontTest, EventStreamsAreCappedAndCountAgainstTheStreamLimiter) {
  HttpFrontOptions o;
  o.max_event_streams = 1;
  StartFront(o);
  {
    EventReader first(front_->port(), "/api/maps/reef/events");
    ASSERT_TRUE(first.WaitFor("event: ready\n"));
    EXPECT_EQ(limiter_.open(), 1);
    EXPECT_EQ(GetJson("/api/maps/reef/events", 429)["code"],
              "RESOURCE_EXHAUSTED");
    EXPECT_EQ(limiter_.open(), 1);
  }
  // The first one's slot comes back once its connection is gone.
  for (int i = 0; i < 600 && limiter_.open() > 0; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  EXPECT_EQ(limiter_.open(), 0);
  EXPECT_EQ(hub_.WatcherCount(), 0);
}

TEST_F(HttpFrontTest, EventStreamsCountPerPeerLikeWatchMap) {
  StreamLimiter one_per_peer(
      StreamLimits{.max_streams = 10, .max_streams_per_peer = 1});
  ctx_.stream_limiter = &one_per_peer;
  StartFront();
  // A WatchMap from this host already holds its one slot.
  auto held = one_per_peer.Acquire("ipv4:127.0.0.1:4242", "");
  ASSERT_TRUE(held.ok());
  const json j = GetJson("/api/maps/reef/events", 429);
  EXPECT_NE(j["error"].get<std::string>().find("peer"), std::string::npos) << j;
}

TEST_F(HttpFrontTest, StopEndsOpenEventStreams) {
  StartFront();
  EventReader events(front_->port(), "/api/maps/reef/events");
  ASSERT_TRUE(events.WaitFor("event: ready\n"));
  front_->Stop();
  EXPECT_TRUE(events.WaitEnded());
  EXPECT_EQ(hub_.WatcherCount(), 0);
}

TEST_F(HttpFrontTest, WithTokensEveryRequestNeedsAReadToken) {
  auto a = TokenAuthorizer::FromText("r3ad read\nwr1te write\n");
  ASSERT_TRUE(a.ok());
  authorizer_ = *std::move(a);
  StartFront();
  for (const char* path : {"/", "/app.js", "/api/maps", "/api/maps/reef/graph",
                           "/api/maps/reef/events"}) {
    auto res = http_->Get(path);
    ASSERT_TRUE(res) << path;
    EXPECT_EQ(res->status, 401) << path;
    EXPECT_EQ(res->get_header_value("WWW-Authenticate"),
              "Bearer realm=\"topomap\"");
    EXPECT_EQ(json::parse(res->body)["code"], "UNAUTHENTICATED") << path;
  }
  EXPECT_EQ(http_->Get("/api/maps?token=wrong")->status, 401);
  EXPECT_EQ(
      http_->Get("/api/maps", {{"Authorization", "Bearer wrong"}})->status,
      401);
  EXPECT_EQ(http_->Get("/api/maps?token=r3ad")->status, 200);
  EXPECT_EQ(http_->Get("/?token=r3ad")->status, 200);
  EXPECT_EQ(http_->Get("/api/maps", {{"Authorization", "Bearer r3ad"}})->status,
            200);
  EXPECT_EQ(
      http_->Get("/api/maps", {{"Authorization", "Bearer wr1te"}})->status,
      200);
  EventReader events(front_->port(), "/api/maps/reef/events?token=r3ad");
  EXPECT_TRUE(events.WaitFor("event: ready\n")) << events.text();
}

TEST(HttpFrontOptionsTest, ValidateNamesTheField) {
  HttpFrontOptions o;
  EXPECT_TRUE(o.Validate().ok());
  o.listen = "nonsense";
  EXPECT_NE(o.Validate().message().find("http-listen"), std::string::npos);
  o = HttpFrontOptions();
  o.max_event_streams = o.threads;
  EXPECT_FALSE(o.Validate().ok());
}

}  // namespace
}  // namespace topomap::server::web
