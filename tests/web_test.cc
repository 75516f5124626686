// The operator page (topomapd --http-listen; issue 17 item 2) against the
// real topomapd: a real headless Chromium (Debian's chromium, over the
// DevTools protocol) loads the page while the real client library ingests
// frames, and must show the map's vehicles and follow the new frames over
// the page's Server-Sent Events; with --tokens every HTTP request needs a
// read token; a non-loopback --http-listen without tokens is refused.
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <regex>
#include <thread>

#include "absl/strings/str_cat.h"
#include "client/topomap_client.h"
#include "core/testing/trajectories.h"
#include "tests/headless_chromium.h"
#include "tests/server_process.h"
#include "tests/test_scene.h"

// Last: its macros clash with Eigen's templates (seen with 0.11.4).
#include <httplib.h>  // NOLINT(build/include_order)

namespace topomap::tests {
namespace {

using nlohmann::json;

// The page's port, from the server's log line.
int PagePort(const std::string& log) {
  std::smatch m;
  if (!std::regex_search(
          log, m,
          std::regex(R"(operator page at http://127\.0\.0\.1:(\d+)/)"))) {
    return 0;
  }
  return std::stoi(m[1]);
}

class WebTest : public ::testing::Test {
 protected:
  // A clean stop, as in the other integration tests: an ASan, UBSan or
  // TSan report in an instrumented topomapd (scripts/sanitize.sh) makes it
  // exit non-zero, which the destructor's SIGKILL would hide. The client
  // goes first, so the server's streams close.
  void TearDown() override {
    client_.reset();
    if (server_ != nullptr) EXPECT_EQ(server_->Stop(), 0) << server_->Log();
  }
  void StartServer(std::vector<std::string> extra = {},
                   std::string token = "") {
    std::vector<std::string> args = {"--http-listen", "127.0.0.1:0"};
    args.insert(args.end(), extra.begin(), extra.end());
    auto s = ServerProcess::Start("", args);
    ASSERT_TRUE(s.ok()) << s.status();
    server_ = *std::move(s);
    port_ = PagePort(server_->Log());
    ASSERT_GT(port_, 0) << server_->Log();
    client::ClientOptions o;
    o.server = server_->address();
    o.token = std::move(token);
    auto c = client::TopomapClient::Create(o);
    ASSERT_TRUE(c.ok()) << c.status();
    client_ = *std::move(c);
  }
  // Frames [from, to) of `vehicle` flying along x at height y.
  void Ingest(const std::string& vehicle, int from, int to, double y) {
    const TestScene& scene = TestScene::Get();
    for (int i = from; i < to; ++i) {
      const std::vector<uint8_t> jpeg =
          scene.Jpeg(Pose2d{1.5 + 0.06 * i, y, 0.0});
      auto r = client_->IngestImage("reef", vehicle, i, "cam",
                                    std::string(jpeg.begin(), jpeg.end()),
                                    1000000 + 200000 * i);
      ASSERT_TRUE(r.ok()) << vehicle << " " << i << ": " << r.status();
    }
  }
  // The page's status element's data- attributes.
  json Status(HeadlessChromium& browser) {
    auto s = browser.Evaluate(
        "(() => { const e = document.getElementById('status');"
        "return e ? JSON.stringify(Object.assign({}, e.dataset)) : '{}'; })()");
    EXPECT_TRUE(s.ok()) << s.status();
    return s.ok() && s->is_string() ? json::parse(s->get<std::string>())
                                    : json::object();
  }
  // Polls the page until `done(status)` (at most a minute: a bound, not a
  // measurement); the last status seen.
  template <typename Done>
  json WaitForPage(HeadlessChromium& browser, Done done) {
    json s;
    for (int i = 0; i < 600; ++i) {
      s = Status(browser);
      if (done(s)) break;
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    return s;
  }

  std::unique_ptr<ServerProcess> server_;
  std::unique_ptr<client::TopomapClient> client_;
  int port_ = 0;
};

TEST_F(WebTest, PageShowsTheVehiclesOfAMapBeingIngestedAndFollowsIt) {
  if (HeadlessChromium::Find().empty()) {
    GTEST_SKIP() << "chromium is not installed (scripts/install-deps.sh)";
  }
  StartServer();
  ASSERT_TRUE(client_->CreateMap(TestScene::NewMap("reef")).ok());
  Ingest("auv1", 0, 6, 1.5);
  Ingest("auv2", 0, 4, 1.7);

  auto b = HeadlessChromium::Start();
  ASSERT_TRUE(b.ok()) << b.status();
  HeadlessChromium& browser = **b;
  ASSERT_TRUE(
      browser.Open(absl::StrCat("http://127.0.0.1:", port_, "/?map=reef"))
          .ok());
  json s = WaitForPage(browser, [](const json& s) {
    return s.value("state", "") == "live" && s.value("frames", "") == "10";
  });
  EXPECT_EQ(s.value("state", ""), "live") << s;
  EXPECT_EQ(s.value("map", ""), "reef") << s;
  EXPECT_EQ(s.value("frames", ""), "10") << s;
  EXPECT_EQ(s.value("vehicles", ""), "auv1,auv2") << s;
  // One drawn vehicle each, with its tracking state, and every place.
  auto drawn = browser.Evaluate(
      "[...document.querySelectorAll('#world g.vehicle')].map("
      "g => g.dataset.vehicle + ':' + g.dataset.tracking).sort().join(' ')");
  ASSERT_TRUE(drawn.ok()) << drawn.status();
  EXPECT_EQ(*drawn, "auv1:tracking auv2:tracking");
  auto described = client_->DescribeMap("reef");
  ASSERT_TRUE(described.ok());
  EXPECT_EQ(s.value("places", ""), std::to_string(described->places()));
  auto circles = browser.Evaluate(
      "document.querySelectorAll('#world circle.place').length");
  ASSERT_TRUE(circles.ok());
  EXPECT_EQ(*circles, described->places());
  ASSERT_TRUE(server_->Log().find("HTTP event stream of map reef opened") !=
              std::string::npos)
      << server_->Log();

  // More frames while the page is open: it follows them over its event
  // stream, not by reloading.
  Ingest("auv1", 6, 14, 1.5);
  s = WaitForPage(browser,
                  [](const json& s) { return s.value("frames", "") == "18"; });
  EXPECT_EQ(s.value("frames", ""), "18") << s;
  EXPECT_GE(std::stoi(s.value("changes", "0")), 8) << s;
  described = client_->DescribeMap("reef");
  ASSERT_TRUE(described.ok());
  s = WaitForPage(browser, [&](const json& s) {
    return s.value("places", "") == std::to_string(described->places());
  });
  EXPECT_EQ(s.value("places", ""), std::to_string(described->places())) << s;
  // auv1's drawn track has grown with the frames.
  auto track = browser.Evaluate(
      "(document.querySelector('#world polyline.track[data-vehicle=\"auv1\"]')"
      " || {points: []}).points.length");
  ASSERT_TRUE(track.ok()) << track.status();
  EXPECT_GE(track->get<int>(), 14);

  // Two clicks on places plan a path, drawn over the map.
  auto ids = browser.Evaluate(
      "[...document.querySelectorAll('#world circle.place')].map(c => "
      "Number(c.dataset.place)).sort((a, b) => a - b)");
  ASSERT_TRUE(ids.ok());
  ASSERT_GE(ids->size(), 2u);
  const int64_t from = ids->front(), to = ids->back();
  for (int64_t id : {from, to}) {
    ASSERT_TRUE(
        browser
            .Evaluate(absl::StrCat(
                "(() => { const c = document.querySelector("
                "'circle[data-place=\"",
                id,
                "\"]'); const r = c.getBoundingClientRect();"
                "for (const t of ['mousedown', 'mouseup'])"
                "c.dispatchEvent(new MouseEvent(t, {bubbles: true,"
                "clientX: r.x + r.width / 2, clientY: r.y + r.height / 2"
                "})); })()"))
            .ok());
  }
  json path;
  for (int i = 0; i < 600; ++i) {
    auto p = browser.Evaluate(
        "(() => { const p = document.getElementById('planned-path');"
        "return p ? p.points.length : 0; })()");
    ASSERT_TRUE(p.ok());
    path = *p;
    if (path.get<int>() > 0) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  EXPECT_GE(path.get<int>(), 2);
  auto info =
      browser.Evaluate("document.getElementById('path-info').textContent");
  ASSERT_TRUE(info.ok());
  EXPECT_NE(
      info->get<std::string>().find(absl::StrCat("place ", from, " to ", to)),
      std::string::npos)
      << *info;
}

// docs/web_page.png: a lap that closes on itself and a second vehicle
// across it, with the cells shown and a planned path. Runs only when asked:
// TOPOMAP_WEB_SCREENSHOT=docs/web_page.png build/tests/web_integration_test
TEST_F(WebTest, ScreenshotForTheDocs) {
  const char* out = std::getenv("TOPOMAP_WEB_SCREENSHOT");
  if (out == nullptr) GTEST_SKIP() << "TOPOMAP_WEB_SCREENSHOT=FILE.png unset";
  if (HeadlessChromium::Find().empty()) GTEST_SKIP() << "no chromium";
  StartServer();
  ASSERT_TRUE(client_->CreateMap(TestScene::NewMap("reef")).ok());
  const TestScene& scene = TestScene::Get();
  std::vector<Pose2d> lap = testing::LoopTrajectory({2.56, 2.56}, 1.1, 90, 2);
  lap.resize(90 + 15);  // once round and on past the start
  int frames = 0;
  auto ingest = [&](const std::string& vehicle, const std::vector<Pose2d>& at) {
    for (size_t i = 0; i < at.size(); ++i) {
      const std::vector<uint8_t> jpeg = scene.Jpeg(at[i]);
      auto r = client_->IngestImage("reef", vehicle, i, "cam",
                                    std::string(jpeg.begin(), jpeg.end()),
                                    1000000 + 200000 * i);
      ASSERT_TRUE(r.ok()) << vehicle << " " << i << ": " << r.status();
      ++frames;
    }
  };
  ingest("auv1", lap);
  std::vector<Pose2d> across;
  for (int i = 0; i < 35; ++i)
    across.push_back(Pose2d{1.3 + 0.07 * i, 2.4, 0.0});
  ingest("auv2", across);

  auto b = HeadlessChromium::Start(1280, 800);
  ASSERT_TRUE(b.ok()) << b.status();
  HeadlessChromium& browser = **b;
  ASSERT_TRUE(
      browser.Open(absl::StrCat("http://127.0.0.1:", port_, "/?map=reef"))
          .ok());
  const std::string all = std::to_string(frames);
  json s = WaitForPage(browser, [&](const json& s) {
    return s.value("state", "") == "live" && s.value("frames", "") == all;
  });
  ASSERT_EQ(s.value("frames", ""), all) << s;
  ASSERT_TRUE(
      browser.Evaluate("document.getElementById('show-cells').click()").ok());
  auto ids = browser.Evaluate(
      "[...document.querySelectorAll('#world circle.place')].map(c => "
      "Number(c.dataset.place)).sort((a, b) => a - b)");
  ASSERT_TRUE(ids.ok());
  ASSERT_GE(ids->size(), 4u);
  for (int64_t id :
       {(*ids)[1].get<int64_t>(), (*ids)[ids->size() / 2].get<int64_t>()}) {
    ASSERT_TRUE(browser
                    .Evaluate(absl::StrCat(
                        "(() => { const c = document.querySelector("
                        "'circle[data-place=\"",
                        id,
                        "\"]'); for (const t of ['mousedown', 'mouseup'])"
                        "c.dispatchEvent(new MouseEvent(t, {bubbles: true}));"
                        "})()"))
                    .ok());
  }
  json drawn;
  for (int i = 0; i < 600; ++i) {
    auto d = browser.Evaluate(
        "!!document.getElementById('planned-path') && "
        "document.querySelectorAll('#world circle.cell').length > 0");
    ASSERT_TRUE(d.ok());
    drawn = *d;
    if (drawn == true) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  ASSERT_EQ(drawn, true);
  auto png = browser.Screenshot();
  ASSERT_TRUE(png.ok()) << png.status();
  std::ofstream(out, std::ios::binary) << *png;
}

TEST_F(WebTest, WithTokensEveryHttpRequestNeedsAReadToken) {
  char tmpl[] = "/tmp/topomap-web-tokens-XXXXXX";
  ASSERT_NE(mkdtemp(tmpl), nullptr);
  const std::string tokens = std::string(tmpl) + "/tokens.txt";
  std::ofstream(tokens) << "reader-token-0123456789 read\n"
                           "writer-token-0123456789 write\n";
  StartServer({"--tokens", tokens}, "writer-token-0123456789");
  ASSERT_TRUE(client_->CreateMap(TestScene::NewMap("reef")).ok());
  Ingest("auv1", 0, 2, 1.5);
  httplib::Client http("127.0.0.1", port_);
  for (const char* path :
       {"/", "/app.js", "/style.css", "/api/maps", "/api/maps/reef/graph",
        "/api/maps/reef/events", "/api/maps/reef/path?from=1&to=2"}) {
    auto res = http.Get(path);
    ASSERT_TRUE(res) << path;
    EXPECT_EQ(res->status, 401) << path;
    EXPECT_EQ(json::parse(res->body)["code"], "UNAUTHENTICATED") << path;
    auto wrong = http.Get(path, {{"Authorization", "Bearer not-a-token"}});
    ASSERT_TRUE(wrong) << path;
    EXPECT_EQ(wrong->status, 401) << path;
  }
  auto maps = http.Get("/api/maps",
                       {{"Authorization", "Bearer reader-token-0123456789"}});
  ASSERT_TRUE(maps);
  EXPECT_EQ(maps->status, 200);
  EXPECT_EQ(json::parse(maps->body)["maps"][0]["id"], "reef");
  // The page opened with ?token=T asks for its script and style with it.
  auto page = http.Get("/?token=reader-token-0123456789");
  ASSERT_TRUE(page);
  EXPECT_EQ(page->status, 200);
  EXPECT_NE(page->body.find("src=\"app.js?token=reader-token-0123456789\""),
            std::string::npos)
      << page->body;
  auto js = http.Get("/app.js?token=reader-token-0123456789");
  ASSERT_TRUE(js);
  EXPECT_EQ(js->status, 200);
  std::filesystem::remove_all(tmpl);

  if (HeadlessChromium::Find().empty()) return;  // the HTTP checks are done
  // And a browser given the read token gets the live page.
  auto b = HeadlessChromium::Start();
  ASSERT_TRUE(b.ok()) << b.status();
  ASSERT_TRUE(
      (*b)->Open(absl::StrCat("http://127.0.0.1:", port_,
                              "/?map=reef&token=reader-token-0123456789"))
          .ok());
  const json s = WaitForPage(**b, [](const json& s) {
    return s.value("state", "") == "live" && s.value("frames", "") == "2";
  });
  EXPECT_EQ(s.value("state", ""), "live") << s;
  EXPECT_EQ(s.value("vehicles", ""), "auv1") << s;
}

// A second topomapd asking for the page's port while another serves it is
// refused at start: cpp-httplib's default socket options (SO_REUSEPORT)
// let the second one bind it too and share the connections silently.
TEST_F(WebTest, ASecondServerOnTheSamePagePortFailsToStart) {
  StartServer();
  ASSERT_FALSE(HasFatalFailure());
  char tmpl[] = "/tmp/topomap-web-busy-XXXXXX";
  ASSERT_NE(mkdtemp(tmpl), nullptr);
  const std::string dir = tmpl;
  const std::string page = "127.0.0.1:" + std::to_string(port_);
  const ExitResult r =
      RunTopomapd({"--listen", "127.0.0.1:0", "--db", dir + "/topomap.db",
                   "--http-listen", page});
  EXPECT_NE(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("cannot listen on " + page), std::string::npos)
      << r.output;
  std::filesystem::remove_all(dir);
}

TEST(WebStartTest, NonLoopbackHttpListenWithoutTokensIsRefused) {
  char tmpl[] = "/tmp/topomap-web-refuse-XXXXXX";
  ASSERT_NE(mkdtemp(tmpl), nullptr);
  const std::string dir = tmpl;
  const ExitResult r =
      RunTopomapd({"--listen", "127.0.0.1:0", "--db", dir + "/topomap.db",
                   "--http-listen", "0.0.0.0:0"});
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("--http-listen 0.0.0.0:0"), std::string::npos)
      << r.output;
  EXPECT_NE(r.output.find("--tokens"), std::string::npos) << r.output;
  EXPECT_FALSE(std::filesystem::exists(dir + "/topomap.db"));
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace topomap::tests
