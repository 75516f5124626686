// The `topomap` console binary run as a child process against a real
// topomapd: every command's exit code and output.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <regex>
#include <set>
#include <sstream>
#include <thread>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "client/topomap_client.h"
#include "tests/server_process.h"
#include "tests/test_scene.h"

namespace topomap::client {
namespace {

using tests::ServerProcess;
using tests::TestScene;

constexpr int kFrames = 20;

class ConsoleTest : public ::testing::Test {
 protected:
  void SetUp() override {
    auto s = ServerProcess::Start();
    ASSERT_TRUE(s.ok()) << s.status();
    server_ = *std::move(s);
    ClientOptions o;
    o.server = server_->address();
    client_ = *TopomapClient::Create(o);
    frames_ = server_->dir() + "/frames";
  }

  // Starts the console with `args` after --server; stdout/stderr go to
  // files in the server's folder.
  pid_t Spawn(std::vector<std::string> args) {
    args.insert(args.begin(),
                {TOPOMAP_CONSOLE_PATH, "--server", server_->address()});
    const std::string out = server_->dir() + "/console.out";
    const std::string err = server_->dir() + "/console.err";
    pid_t pid = fork();
    if (pid == 0) {
      FILE* f1 = freopen(out.c_str(), "w", stdout);
      FILE* f2 = freopen(err.c_str(), "w", stderr);
      (void)f1, (void)f2;
      std::vector<char*> argv;
      for (auto& a : args) argv.push_back(a.data());
      argv.push_back(nullptr);
      execv(argv[0], argv.data());
      _exit(127);
    }
    return pid;
  }

  static int Wait(pid_t pid) {
    int status = 0;
    waitpid(pid, &status, 0);
    return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  }

  std::string Slurp(const std::string& name) const {
    std::ifstream in(server_->dir() + "/" + name);
    std::stringstream s;
    s << in.rdbuf();
    return s.str();
  }

  // Runs the console to completion; its exit code, stdout in `out_`.
  int Run(std::vector<std::string> args) {
    const int code = Wait(Spawn(std::move(args)));
    out_ = Slurp("console.out");
    err_ = Slurp("console.err");
    return code;
  }

  // The numeric value of "field" in a JSON line (proto JSON quotes int64).
  static double Field(const std::string& json, const std::string& field) {
    std::smatch m;
    std::regex re("\"" + field + "\":\"?(-?[0-9.eE+-]+)\"?");
    if (!std::regex_search(json, m, re)) return -12345;
    return std::stod(m[1]);
  }

  // kFrames JPEGs along +x, 6 cm apart, named in order.
  void WriteFrames() {
    std::filesystem::create_directories(frames_);
    for (int i = 0; i < kFrames; ++i) {
      const std::vector<uint8_t> jpeg =
          TestScene::Get().Jpeg(Pose2d{1.5 + 0.06 * i, 1.5, 0.0});
      std::ofstream f(absl::StrFormat("%s/frame_%03d.jpg", frames_, i),
                      std::ios::binary);
      f.write(reinterpret_cast<const char*>(jpeg.data()), jpeg.size());
    }
  }

  void CreateAndIngest() {
    WriteFrames();
    ASSERT_EQ(Run({"maps", "create", "reef"}), 0) << err_;
    ASSERT_EQ(Run({"--json", "ingest", frames_, "--map", "reef", "--vehicle",
                   "auv1"}),
              0)
        << err_;
    EXPECT_EQ(Field(out_, "sent"), kFrames);
    EXPECT_EQ(Field(out_, "duplicates"), 0);
    // The progress line went to stderr.
    EXPECT_NE(err_.find("frames/s"), std::string::npos) << err_;
  }

  std::unique_ptr<ServerProcess> server_;
  std::unique_ptr<TopomapClient> client_;
  std::string frames_;
  std::string out_, err_;
};

TEST_F(ConsoleTest, MapsCreateListInfoDelete) {
  ASSERT_EQ(Run({"maps", "create", "reef"}), 0) << err_;
  EXPECT_NE(out_.find("created map reef"), std::string::npos) << out_;
  EXPECT_EQ(Run({"maps", "create", "reef"}), 1);
  EXPECT_NE(err_.find("ALREADY_EXISTS"), std::string::npos) << err_;
  ASSERT_EQ(Run({"maps", "create", "wreck", "--no-sensor"}), 0) << err_;
  ASSERT_EQ(Run({"sensors", "add", "--map", "wreck", "--id", "sonar", "--kind",
                 "descriptors", "--dim", "16", "--trust", "0.5"}),
            0)
      << err_;
  ASSERT_EQ(Run({"maps", "list"}), 0);
  EXPECT_EQ(out_, "reef\nwreck\n");
  ASSERT_EQ(Run({"--json", "maps", "info", "wreck"}), 0) << err_;
  EXPECT_NE(out_.find("\"sensor_id\":\"sonar\""), std::string::npos) << out_;
  EXPECT_EQ(Field(out_, "descriptor_dimension"), 16);
  ASSERT_EQ(Run({"maps", "info", "reef"}), 0);
  EXPECT_NE(out_.find("sensor cam"), std::string::npos) << out_;
  ASSERT_EQ(Run({"maps", "delete", "reef"}), 0) << err_;
  EXPECT_EQ(Run({"maps", "info", "reef"}), 1);
  EXPECT_NE(err_.find("NOT_FOUND"), std::string::npos) << err_;
  ASSERT_EQ(Run({"--json", "maps", "list"}), 0);
  EXPECT_EQ(out_, "{\"map_ids\":[\"wreck\"]}\n");
  // Usage errors are CLI11's exit code, not a crash.
  EXPECT_NE(Run({"maps", "frobnicate"}), 0);
}

TEST_F(ConsoleTest, IngestLocalizePathRenderBackup) {
  ASSERT_NO_FATAL_FAILURE(CreateAndIngest());
  ASSERT_EQ(Run({"--json", "maps", "info", "reef"}), 0);
  EXPECT_EQ(Field(out_, "frames"), kFrames);
  EXPECT_EQ(Field(out_, "last_sequence"), kFrames - 1);
  const int places = static_cast<int>(Field(out_, "places"));
  EXPECT_GE(places, 3);
  // Ingesting the same folder again changes nothing: all duplicates.
  ASSERT_EQ(Run({"--json", "ingest", frames_, "--map", "reef", "--quiet"}), 0);
  EXPECT_EQ(Field(out_, "duplicates"), kFrames);

  // An unseen view 0.33 m along the strip (the map frame starts at the first
  // frame).
  const std::string probe = server_->dir() + "/probe.jpg";
  {
    const auto jpeg = TestScene::Get().Jpeg(Pose2d{1.5 + 0.33, 1.52, 0.0});
    std::ofstream(probe, std::ios::binary)
        .write(reinterpret_cast<const char*>(jpeg.data()), jpeg.size());
  }
  ASSERT_EQ(Run({"--json", "localize", probe, "--map", "reef"}), 0) << err_;
  EXPECT_NEAR(Field(out_, "x"), 0.33, 0.05) << out_;
  EXPECT_NEAR(Field(out_, "y"), 0.02, 0.05) << out_;
  ASSERT_EQ(Run({"localize", probe, "--map", "reef"}), 0);
  EXPECT_NE(out_.find("confidence"), std::string::npos);

  ASSERT_EQ(Run({"--json", "path", "--map", "reef", "--from", "place:1", "--to",
                 absl::StrCat("place:", places), "--algo", "dijkstra"}),
            0)
      << err_;
  EXPECT_NE(out_.find("PLAN_ALGORITHM_DIJKSTRA"), std::string::npos);
  const double cost = Field(out_, "cost");
  EXPECT_GT(cost, 0.25);
  // From the vehicle back to the origin, A*: the same path reversed.
  ASSERT_EQ(Run({"--json", "path", "--map", "reef", "--from", "vehicle:auv1",
                 "--to", "0,0"}),
            0)
      << err_;
  EXPECT_NEAR(Field(out_, "cost"), cost, 1e-6);
  ASSERT_EQ(Run({"path", "--map", "reef", "--from", "place:1", "--to",
                 "image:" + probe}),
            0)
      << err_;
  EXPECT_NE(out_.find("place 1 at"), std::string::npos) << out_;
  EXPECT_EQ(
      Run({"path", "--map", "reef", "--from", "place:999", "--to", "place:1"}),
      1);

  const std::string png = server_->dir() + "/map.png";
  const std::string svg = server_->dir() + "/map.svg";
  ASSERT_EQ(
      Run({"render", "--map", "reef", "--png", png, "--svg", svg, "--size",
           "800", "--from", "place:1", "--to", absl::StrCat("place:", places)}),
      0)
      << err_;
  cv::Mat img = cv::imread(png, cv::IMREAD_COLOR);
  ASSERT_FALSE(img.empty());
  EXPECT_EQ(std::max(img.cols, img.rows), 800);
  std::set<int> colours;
  int non_white = 0;
  for (int y = 0; y < img.rows; ++y) {
    for (int x = 0; x < img.cols; ++x) {
      const cv::Vec3b p = img.at<cv::Vec3b>(y, x);
      colours.insert((p[0] << 16) | (p[1] << 8) | p[2]);
      non_white += p != cv::Vec3b(255, 255, 255);
    }
  }
  EXPECT_GT(colours.size(), 8u);
  EXPECT_GT(non_white, 1000);
  // The path highlight and the vehicle's colour are both present.
  EXPECT_TRUE(colours.count((0 << 16) | (215 << 8) | 255));
  EXPECT_TRUE(colours.count((40 << 16) | (40 << 8) | 220));
  const std::string svg_text = Slurp("map.svg");
  EXPECT_NE(svg_text.find("<svg"), std::string::npos);
  EXPECT_NE(svg_text.find(">auv1</text>"), std::string::npos);

  const std::string backup = server_->dir() + "/reef.db";
  ASSERT_EQ(Run({"backup", "--map", "reef", "--out", backup}), 0) << err_;
  EXPECT_GT(std::filesystem::file_size(backup), 1000u);
}

TEST_F(ConsoleTest, IngestResumesAfterAnInterruptedRun) {
  WriteFrames();
  ASSERT_EQ(Run({"maps", "create", "reef"}), 0) << err_;
  // 4 frames/s, killed once at least five frames are committed.
  const pid_t pid = Spawn({"ingest", frames_, "--map", "reef", "--rate", "4"});
  int64_t frames = 0;
  for (int i = 0; i < 600 && frames < 5; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    auto d = client_->DescribeMap("reef");
    ASSERT_TRUE(d.ok());
    frames = d->frames();
  }
  ASSERT_GE(frames, 5);
  kill(pid, SIGKILL);
  EXPECT_EQ(Wait(pid), -1);
  // A frame in flight when it died is committed (or not) by now.
  std::this_thread::sleep_for(std::chrono::seconds(1));
  auto before = client_->DescribeMap("reef");
  ASSERT_TRUE(before.ok());
  ASSERT_EQ(before->vehicles_size(), 1);
  const int64_t last = before->vehicles(0).last_sequence();
  ASSERT_LT(last, kFrames - 1) << "the first run was not interrupted";
  EXPECT_EQ(before->frames(), last + 1);

  ASSERT_EQ(Run({"--json", "ingest", frames_, "--map", "reef", "--resume"}), 0)
      << err_;
  EXPECT_EQ(Field(out_, "first_sequence"), last + 1);
  EXPECT_EQ(Field(out_, "sent"), kFrames - (last + 1));
  EXPECT_EQ(Field(out_, "duplicates"), 0);
  auto after = client_->DescribeMap("reef");
  ASSERT_TRUE(after.ok());
  EXPECT_EQ(after->frames(), kFrames);  // every frame acknowledged once
  EXPECT_EQ(after->vehicles(0).last_sequence(), kFrames - 1);
  EXPECT_EQ(after->vehicles(0).frames(), kFrames);
}

TEST_F(ConsoleTest, WatchPrintsChanges) {
  ASSERT_EQ(Run({"maps", "create", "reef"}), 0) << err_;
  const pid_t pid = Spawn({"--json", "watch", "--map", "reef", "--count", "2"});
  // Frames until the watcher has seen two and exited.
  int status = 0, seq = 0;
  pid_t done = 0;
  for (; seq < 60 && done == 0; ++seq) {
    const auto jpeg = TestScene::Get().Jpeg(Pose2d{1.5 + 0.06 * seq, 1.5, 0});
    ASSERT_TRUE(client_
                    ->IngestImage("reef", "auv1", seq, "cam",
                                  std::string(jpeg.begin(), jpeg.end()))
                    .ok());
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    done = waitpid(pid, &status, WNOHANG);
  }
  if (done == 0) done = waitpid(pid, &status, 0);
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 0);
  const std::string out = Slurp("console.out");
  EXPECT_EQ(std::count(out.begin(), out.end(), '\n'), 2) << out;
  EXPECT_NE(out.find("\"vehicle_id\":\"auv1\""), std::string::npos) << out;
}

TEST_F(ConsoleTest, HealthExitCodes) {
  ASSERT_EQ(Run({"health"}), 0) << err_;
  EXPECT_EQ(out_, "SERVING\n");
  ASSERT_EQ(Run({"--json", "health"}), 0);
  EXPECT_EQ(out_, "{\"status\":\"SERVING\"}\n");
  ASSERT_EQ(server_->Stop(), 0);
  EXPECT_EQ(Run({"health"}), 1);
  EXPECT_EQ(out_, "UNREACHABLE\n");
}

}  // namespace
}  // namespace topomap::client
