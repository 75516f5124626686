// The `topomap` console binary run as a child process against a real
// topomapd: every command's exit code and output.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/core/persistence.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <regex>
#include <set>
#include <sstream>
#include <thread>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "client/topomap_client.h"
#include "core/features/sift_extractor.h"
#include "tests/server_process.h"
#include "tests/test_scene.h"

namespace topomap::client {
namespace {

using tests::ServerProcess;
using tests::TestScene;

constexpr int kFrames = 20;

// Runs the console binary against `address_`, its output in files under
// `dir_`.
class ConsoleRunner : public ::testing::Test {
 protected:
  // Starts the console with `args` after --server; stdout/stderr go to
  // files in dir_.
  pid_t Spawn(std::vector<std::string> args) {
    args.insert(args.begin(), {TOPOMAP_CONSOLE_PATH, "--server", address_});
    const std::string out = dir_ + "/console.out";
    const std::string err = dir_ + "/console.err";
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
    std::ifstream in(dir_ + "/" + name);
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

  std::string address_, dir_;
  std::string out_, err_;
};

class ConsoleTest : public ConsoleRunner {
 protected:
  void SetUp() override {
    auto s = ServerProcess::Start();
    ASSERT_TRUE(s.ok()) << s.status();
    server_ = *std::move(s);
    address_ = server_->address();
    dir_ = server_->dir();
    ClientOptions o;
    o.server = server_->address();
    client_ = *TopomapClient::Create(o);
    frames_ = server_->dir() + "/frames";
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

  // The kFrames views of WriteFrames as a descriptor file: the server's
  // own SIFT (core/features, default options) on each view, descriptors as
  // uint8, keypoints in pixels, timestamps 1000 s + 0.1 s per frame.
  std::string WriteDescriptorFile(const std::string& name) {
    auto sift = features::SiftExtractor::Create(features::SiftOptions());
    EXPECT_TRUE(sift.ok()) << sift.status();
    const std::string path = dir_ + "/" + name;
    cv::FileStorage fs(path, cv::FileStorage::WRITE);
    fs << "sensor"
       << "cam";
    fs << "frames"
       << "[";
    for (int i = 0; i < kFrames; ++i) {
      const std::vector<uint8_t> jpeg =
          TestScene::Get().Jpeg(Pose2d{1.5 + 0.06 * i, 1.5, 0.0});
      const cv::Mat grey = cv::imdecode(jpeg, cv::IMREAD_GRAYSCALE);
      auto f = sift->Extract(grey);
      EXPECT_TRUE(f.ok()) << f.status();
      EXPECT_GT(f->size(), 100);
      cv::Mat kp(f->size(), 2, CV_32F, const_cast<float*>(f->keypoints.data()));
      cv::Mat d(f->size(), 128, CV_32F,
                const_cast<float*>(f->descriptors.data()));
      cv::Mat d8;
      d.convertTo(d8, CV_8U);
      fs << "{"
         << "timestamp" << 1000.0 + 0.1 * i << "keypoints" << kp
         << "descriptors" << d8 << "}";
    }
    fs << "]";
    fs.release();
    return path;
  }

  // Runs `ingest SOURCE` at 4 frames/s, kills it once at least five frames
  // are committed, then resumes it: every frame is acknowledged once.
  void InterruptThenResume(const std::string& source) {
    ASSERT_EQ(Run({"maps", "create", "reef"}), 0) << err_;
    const pid_t pid = Spawn({"ingest", source, "--map", "reef", "--rate", "4"});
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

    ASSERT_EQ(Run({"--json", "ingest", source, "--map", "reef", "--resume"}), 0)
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
  EXPECT_EQ(out_, "{\"map_ids\":[\"wreck\"],\"unavailable_maps\":[]}\n");
  // Usage errors are CLI11's exit code, not a crash.
  EXPECT_NE(Run({"maps", "frobnicate"}), 0);
}

// --gcs-* reach the sensor's SensorSpec.gcs: DescribeMap shows them, the
// unset ones keep the kind's defaults, and a bad one is the server's
// INVALID_ARGUMENT naming the field.
TEST_F(ConsoleTest, GcsFlagsSetTheSensorsMap) {
  ASSERT_EQ(Run({"maps", "create", "reef", "--gcs-max-nodes", "300",
                 "--gcs-insertion-distance", "250"}),
            0)
      << err_;
  ASSERT_EQ(Run({"--json", "maps", "info", "reef"}), 0) << err_;
  EXPECT_EQ(Field(out_, "max_nodes"), 300) << out_;
  EXPECT_EQ(Field(out_, "insertion_distance"), 250) << out_;
  EXPECT_EQ(Field(out_, "lambda"), 0) << out_;  // the camera's default
  ASSERT_EQ(Run({"maps", "info", "reef"}), 0) << err_;
  EXPECT_NE(out_.find("gcs insertion_distance 250 lambda 0 max_nodes 300\n"),
            std::string::npos)
      << out_;

  ASSERT_EQ(Run({"maps", "create", "wreck", "--no-sensor"}), 0) << err_;
  ASSERT_EQ(Run({"sensors", "add", "--map", "wreck", "--id", "sonar", "--kind",
                 "descriptors", "--dim", "16", "--gcs-lambda", "400"}),
            0)
      << err_;
  ASSERT_EQ(Run({"maps", "info", "wreck"}), 0) << err_;
  EXPECT_NE(out_.find("gcs insertion_distance 0 lambda 400 max_nodes 0 "
                      "(no cap)\n"),
            std::string::npos)
      << out_;

  EXPECT_EQ(Run({"sensors", "add", "--map", "wreck", "--id", "sonar2", "--kind",
                 "descriptors", "--dim", "16", "--gcs-max-nodes", "2"}),
            1);
  EXPECT_NE(err_.find("INVALID_ARGUMENT"), std::string::npos) << err_;
  EXPECT_NE(err_.find("gcs.max_nodes"), std::string::npos) << err_;
  EXPECT_EQ(Run({"maps", "create", "dock", "--gcs-lambda", "-1"}), 1);
  EXPECT_NE(err_.find("gcs.lambda"), std::string::npos) << err_;
  EXPECT_EQ(Run({"maps", "info", "dock"}), 1);  // nothing was created
  EXPECT_NE(err_.find("NOT_FOUND"), std::string::npos) << err_;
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
  // The map's own placement where the frame matched (map_position_sigma_m):
  // a first pass is placed in its own frame to within centimetres.
  std::smatch sigma;
  ASSERT_TRUE(
      std::regex_search(out_, sigma, std::regex("map sigma ([0-9.]+) m")))
      << out_;
  EXPECT_LT(std::stod(sigma[1]), 0.25) << out_;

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
  // The strip is wider than tall: the axes' box is 800 px wide, with the
  // bands of the y labels (64 px) and the legend (190 px) beside it.
  EXPECT_EQ(img.cols, 64 + 800 + 190);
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
  // Title, legend, axes and the path's ends.
  EXPECT_NE(svg_text.find(">map reef: "), std::string::npos) << svg_text;
  for (const char* label : {">track auv1<", ">planned path<", ">start<",
                            ">goal<", ">x right, y down (m)<", ">y (m)<"}) {
    EXPECT_NE(svg_text.find(label), std::string::npos) << label;
  }
  ASSERT_EQ(
      Run({"render", "--map", "reef", "--svg", svg, "--title", "reef survey"}),
      0)
      << err_;
  EXPECT_NE(Slurp("map.svg").find(">reef survey</text>"), std::string::npos);

  const std::string backup = server_->dir() + "/reef.db";
  ASSERT_EQ(Run({"backup", "--map", "reef", "--out", backup}), 0) << err_;
  EXPECT_GT(std::filesystem::file_size(backup), 1000u);
}

// A frame of another size than the sensor's camera model is refused by the
// server, naming both sizes (README, "The console"): by `ingest`, which stops
// there, and by `localize`.
TEST_F(ConsoleTest, FramesOfAnotherSizeThanTheCameraAreRefused) {
  ASSERT_EQ(Run({"maps", "create", "reef"}), 0) << err_;
  const std::string dir = server_->dir() + "/big";
  std::filesystem::create_directories(dir);
  for (int i = 0; i < 3; ++i) {
    const auto jpeg = TestScene::Get().Jpeg(Pose2d{1.5 + 0.06 * i, 1.5, 0.0});
    cv::Mat frame = cv::imdecode(jpeg, cv::IMREAD_GRAYSCALE);
    if (i == 1) cv::resize(frame, frame, cv::Size(640, 480));
    ASSERT_TRUE(cv::imwrite(absl::StrFormat("%s/%03d.jpg", dir, i), frame));
  }
  EXPECT_EQ(Run({"ingest", dir, "--map", "reef", "--quiet"}), 1);
  EXPECT_NE(err_.find("frame 1: error: INVALID_ARGUMENT: sensor 'cam': image "
                      "is 640x480 but the camera is 320x240"),
            std::string::npos)
      << err_;
  auto d = client_->DescribeMap("reef");
  ASSERT_TRUE(d.ok());
  // The frame before it; the frame after it only if it was already in
  // flight (the console sends a window of frames ahead of their acks).
  EXPECT_GE(d->frames(), 1);
  EXPECT_LE(d->frames(), 2);
  EXPECT_EQ(Run({"localize", dir + "/001.jpg", "--map", "reef"}), 1);
  EXPECT_NE(err_.find("image is 640x480 but the camera is 320x240"),
            std::string::npos)
      << err_;
}

TEST_F(ConsoleTest, IngestResumesAfterAnInterruptedRun) {
  WriteFrames();
  InterruptThenResume(frames_);
}

TEST_F(ConsoleTest, IngestDescriptorFile) {
  const std::string file = WriteDescriptorFile("frames.yml.gz");
  ASSERT_EQ(Run({"maps", "create", "reef"}), 0) << err_;
  ASSERT_EQ(
      Run({"--json", "ingest", file, "--map", "reef", "--vehicle", "auv1"}), 0)
      << err_;
  EXPECT_EQ(Field(out_, "sent"), kFrames);
  EXPECT_EQ(Field(out_, "duplicates"), 0);
  EXPECT_EQ(Field(out_, "last_sequence"), kFrames - 1);
  EXPECT_NE(err_.find(absl::StrCat("/", kFrames, "  ")), std::string::npos)
      << "the progress line shows the file's frame count: " << err_;

  ASSERT_EQ(Run({"--json", "maps", "info", "reef"}), 0);
  EXPECT_EQ(Field(out_, "frames"), kFrames);
  EXPECT_EQ(Field(out_, "last_sequence"), kFrames - 1);
  EXPECT_GT(Field(out_, "nodes"), 100);
  EXPECT_GE(Field(out_, "places"), 3);
  // The keypoints drove the visual odometry: the vehicle is where the last
  // view was taken, 19 x 6 cm along +x from the first.
  auto d = client_->DescribeMap("reef");
  ASSERT_TRUE(d.ok());
  ASSERT_EQ(d->vehicles_size(), 1);
  EXPECT_TRUE(d->vehicles(0).placed());
  EXPECT_NEAR(d->vehicles(0).pose().x(), 0.06 * (kFrames - 1), 0.05);
  EXPECT_NEAR(d->vehicles(0).pose().y(), 0.0, 0.05);
  // The timestamps arrived: each place carries the one of its frame.
  auto graph = client_->GetMapGraph("reef");
  ASSERT_TRUE(graph.ok()) << graph.status();
  ASSERT_GE(graph->places.size(), 3u);
  for (const auto& p : graph->places) {
    const int64_t t = p.timestamp_us() - 1000000000;
    EXPECT_TRUE(t >= 0 && t % 100000 == 0 && t / 100000 < kFrames)
        << p.timestamp_us();
  }
  // A camera image of the strip localises on the descriptor-built map.
  const std::string probe = dir_ + "/probe.jpg";
  {
    const auto jpeg = TestScene::Get().Jpeg(Pose2d{1.5 + 0.33, 1.52, 0.0});
    std::ofstream(probe, std::ios::binary)
        .write(reinterpret_cast<const char*>(jpeg.data()), jpeg.size());
  }
  ASSERT_EQ(Run({"--json", "localize", probe, "--map", "reef"}), 0) << err_;
  EXPECT_NEAR(Field(out_, "x"), 0.33, 0.05) << out_;

  // The same file again: every frame a duplicate, nothing changes.
  ASSERT_EQ(Run({"--json", "ingest", file, "--map", "reef", "--quiet"}), 0)
      << err_;
  EXPECT_EQ(Field(out_, "duplicates"), kFrames);
  EXPECT_TRUE(err_.empty()) << err_;
  auto again = client_->DescribeMap("reef");
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(again->frames(), kFrames);
  EXPECT_EQ(again->nodes(), d->nodes());
}

TEST_F(ConsoleTest, IngestContinuesAVehicleFromASecondSource) {
  const std::string file = WriteDescriptorFile("dive1.yml");
  ASSERT_EQ(Run({"maps", "create", "reef"}), 0) << err_;
  ASSERT_EQ(Run({"ingest", file, "--map", "reef", "--quiet"}), 0) << err_;
  // The second dive's file numbered after the first: new sequences, not
  // duplicates of the first file's.
  ASSERT_EQ(Run({"--json", "ingest", file, "--map", "reef", "--quiet",
                 "--first-sequence", absl::StrCat(kFrames)}),
            0)
      << err_;
  EXPECT_EQ(Field(out_, "first_sequence"), kFrames);
  EXPECT_EQ(Field(out_, "last_sequence"), 2 * kFrames - 1);
  EXPECT_EQ(Field(out_, "sent"), kFrames);
  EXPECT_EQ(Field(out_, "duplicates"), 0);
  auto d = client_->DescribeMap("reef");
  ASSERT_TRUE(d.ok());
  EXPECT_EQ(d->frames(), 2 * kFrames);
  EXPECT_EQ(d->vehicles(0).last_sequence(), 2 * kFrames - 1);
  // --resume with it: nothing left, and it says so.
  ASSERT_EQ(Run({"ingest", file, "--map", "reef", "--first-sequence",
                 absl::StrCat(kFrames), "--resume"}),
            0)
      << err_;
  EXPECT_NE(out_.find(absl::StrFormat(
                "ingested 0 frames (sequences %d..%d were already "
                "acknowledged) into reef as auv1: %d nodes",
                kFrames, 2 * kFrames - 1, d->nodes())),
            std::string::npos)
      << out_;
  EXPECT_TRUE(err_.empty()) << err_;
}

TEST_F(ConsoleTest, IngestDescriptorFileResumesAfterAnInterruptedRun) {
  InterruptThenResume(WriteDescriptorFile("frames.json"));
}

TEST_F(ConsoleTest, IngestRejectsBadDescriptorFiles) {
  ASSERT_EQ(Run({"maps", "create", "reef"}), 0) << err_;
  ASSERT_EQ(Run({"sensors", "add", "--map", "reef", "--id", "sonar", "--kind",
                 "descriptors", "--dim", "16"}),
            0)
      << err_;
  auto write = [&](const std::string& name, const std::string& text) {
    const std::string path = dir_ + "/" + name;
    std::ofstream(path) << text;
    return path;
  };
  // One frame of `rows` x `cols` uint8 descriptors, optionally keypoints.
  auto frame = [](const std::string& sensor, int rows, int cols, int kp_cols) {
    std::string data, kp;
    for (int i = 0; i < rows * cols; ++i) {
      absl::StrAppend(&data, i == 0 ? "" : ", ", i % 200);
    }
    for (int i = 0; i < rows * kp_cols; ++i) {
      absl::StrAppend(&kp, i == 0 ? "" : ", ", 10 + i);
    }
    std::string text =
        absl::StrCat("%YAML:1.0\n---\nframes:\n  - sensor: ", sensor, "\n");
    if (kp_cols > 0) {
      absl::StrAppend(&text,
                      "    keypoints: !!opencv-matrix\n      rows: ", rows,
                      "\n      cols: ", kp_cols,
                      "\n      dt: f\n      data: [ ", kp, " ]\n");
    }
    absl::StrAppend(
        &text, "    descriptors: !!opencv-matrix\n      rows: ", rows,
        "\n      cols: ", cols, "\n      dt: u\n      data: [ ", data, " ]\n");
    return text;
  };
  const struct {
    std::string path;
    std::string code, message;
  } cases[] = {
      {dir_ + "/missing.yml", "NOT_FOUND", "cannot read"},
      {write("syntax.yml", "%YAML:1.0\n---\nframes: [ { descriptors: [ 1,"),
       "INVALID_ARGUMENT", "not a valid OpenCV FileStorage file"},
      {write("garbage.json", "\x01\x02 not json"), "INVALID_ARGUMENT",
       "FileStorage"},
      {write("no_frames.yml", "%YAML:1.0\n---\nsensor: cam\n"),
       "INVALID_ARGUMENT", "needs `frames`"},
      {write("kp_shape.yml", frame("cam", 4, 128, 3)), "INVALID_ARGUMENT",
       "frame 0: keypoints must be N x 2"},
      // The dimension and the sensor are checked against the map before
      // the first frame is sent.
      {write("dim.yml", frame("cam", 4, 16, 2)), "INVALID_ARGUMENT",
       "16-D descriptors for sensor 'cam', which takes 128-D"},
      {write("dim_sonar.yml", frame("sonar", 4, 128, 0)), "INVALID_ARGUMENT",
       "128-D descriptors for sensor 'sonar', which takes 16-D"},
      {write("sensor.yml", frame("lidar", 4, 16, 0)), "NOT_FOUND",
       "map reef has no sensor 'lidar'"},
  };
  for (const auto& c : cases) {
    SCOPED_TRACE(c.path);
    EXPECT_EQ(Run({"ingest", c.path, "--map", "reef"}), 1);
    EXPECT_NE(err_.find("error: " + c.code + ": "), std::string::npos) << err_;
    EXPECT_NE(err_.find(c.message), std::string::npos) << err_;
    EXPECT_TRUE(out_.empty()) << out_;
  }
  // An explicit --sensor that the file's frames contradict.
  EXPECT_EQ(Run({"ingest", write("named.yml", frame("cam", 4, 128, 2)), "--map",
                 "reef", "--sensor", "sonar"}),
            1);
  EXPECT_NE(err_.find("error: INVALID_ARGUMENT: "), std::string::npos) << err_;
  EXPECT_NE(err_.find("names sensor 'cam', but --sensor sonar was given"),
            std::string::npos)
      << err_;
  // An unknown map is the server's NOT_FOUND, before any frame.
  EXPECT_EQ(Run({"ingest", write("ok.yml", frame("sonar", 4, 16, 0)), "--map",
                 "nowhere"}),
            1);
  EXPECT_NE(err_.find("NOT_FOUND"), std::string::npos) << err_;
  // Nothing was ingested, and the server is still up.
  auto d = client_->DescribeMap("reef");
  ASSERT_TRUE(d.ok());
  EXPECT_EQ(d->frames(), 0);
  ASSERT_EQ(Run({"health"}), 0);
  // The good sonar file goes in (a sensor of its own dimension).
  ASSERT_EQ(Run({"--json", "ingest", dir_ + "/ok.yml", "--map", "reef",
                 "--vehicle", "sub"}),
            0)
      << err_;
  EXPECT_EQ(Field(out_, "sent"), 1);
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

// Every --json line the console writes itself is valid JSON whatever the
// names hold: ids with quotes and backslashes (ids are printable ASCII), a
// backup path with a quote, a backslash, a newline and non-ASCII UTF-8.
// Each line is parsed back with nlohmann-json and gives the names as given.
TEST_F(ConsoleTest, JsonOutputIsValidWhateverTheNamesHold) {
  WriteFrames();
  const std::string map = "we\"i\\rd";
  const std::string vehicle = "a\"u\\v\"";
  ASSERT_EQ(Run({"maps", "create", map}), 0) << err_;
  ASSERT_EQ(Run({"--json", "ingest", frames_, "--map", map, "--vehicle",
                 vehicle, "--quiet"}),
            0)
      << err_;
  ASSERT_EQ(std::count(out_.begin(), out_.end(), '\n'), 1) << out_;
  const nlohmann::json ingest = nlohmann::json::parse(out_);
  EXPECT_EQ(ingest.at("map_id").get<std::string>(), map);
  EXPECT_EQ(ingest.at("vehicle_id").get<std::string>(), vehicle);
  EXPECT_EQ(ingest.at("sent").get<int>(), kFrames);
  EXPECT_EQ(ingest.at("first_sequence").get<int>(), 0);
  EXPECT_EQ(ingest.at("last_sequence").get<int>(), kFrames - 1);

  const std::string svg = dir_ + "/map.svg";
  ASSERT_EQ(Run({"--json", "render", "--map", map, "--svg", svg}), 0) << err_;
  const nlohmann::json render = nlohmann::json::parse(out_);
  EXPECT_GE(render.at("places").get<int>(), 3) << out_;
  EXPECT_GT(render.at("nodes").get<int>(), 0) << out_;
  EXPECT_EQ(render.at("vehicles").get<int>(), 1) << out_;

  const std::string backup = dir_ +
                             "/r\xc3\xa9"
                             "cif \"\\ \xe6\xb5\xb7\n.db";
  ASSERT_EQ(Run({"--json", "backup", "--map", map, "--out", backup}), 0)
      << err_;
  ASSERT_EQ(std::count(out_.begin(), out_.end(), '\n'), 1) << out_;
  const nlohmann::json b = nlohmann::json::parse(out_);
  EXPECT_EQ(b.at("map_id").get<std::string>(), map);
  EXPECT_EQ(b.at("path").get<std::string>(), backup);
  EXPECT_EQ(b.at("bytes").get<int64_t>(),
            static_cast<int64_t>(std::filesystem::file_size(backup)));

  ASSERT_EQ(Run({"--json", "maps", "delete", map}), 0) << err_;
  EXPECT_EQ(nlohmann::json::parse(out_).at("deleted").get<std::string>(), map);
  EXPECT_EQ(out_, "{\"deleted\":\"we\\\"i\\\\rd\"}\n");

  ASSERT_EQ(Run({"--json", "health"}), 0) << err_;
  EXPECT_EQ(nlohmann::json::parse(out_).at("status").get<std::string>(),
            "SERVING");
}

// topomapd with TLS, client certificates and a tokens file, set up with
// the README's openssl commands. Started here rather than by ServerProcess,
// whose start-up health probe speaks plaintext.
class ConsoleTlsTest : public ConsoleRunner {
 protected:
  void SetUp() override {
    std::string tmpl =
        (std::filesystem::temp_directory_path() / "topomap-tls-XXXXXX")
            .string();
    ASSERT_NE(mkdtemp(tmpl.data()), nullptr);
    dir_ = tmpl;
    // The README's "Tokens and TLS" commands, verbatim.
    const std::string script = R"(set -e
openssl req -x509 -newkey rsa:2048 -nodes -days 365 -subj "/CN=topomap CA" \
    -keyout ca.key -out ca.pem
openssl req -newkey rsa:2048 -nodes -subj "/CN=localhost" \
    -keyout server.key -out server.csr
printf 'subjectAltName=DNS:localhost,IP:127.0.0.1\n' > server.ext
openssl x509 -req -in server.csr -CA ca.pem -CAkey ca.key -CAcreateserial \
    -days 365 -extfile server.ext -out server.pem
openssl req -newkey rsa:2048 -nodes -subj "/CN=console-1" \
    -keyout client.key -out client.csr
openssl x509 -req -in client.csr -CA ca.pem -CAkey ca.key -CAcreateserial \
    -days 365 -out client.pem
)";
    std::ofstream(dir_ + "/certs.sh") << script;
    ASSERT_EQ(std::system(absl::StrCat("cd '", dir_,
                                       "' && sh certs.sh > openssl.log 2>&1")
                              .c_str()),
              0)
        << "openssl failed (is it installed?): " << Slurp("openssl.log");
    std::ofstream(dir_ + "/tokens.txt")
        << "# operators\nwriter-secret write\n\nreader-secret read\n";

    std::vector<std::string> args = {TOPOMAPD_PATH,
                                     "--listen",
                                     "127.0.0.1:0",
                                     "--db",
                                     dir_ + "/topomap.db",
                                     "--drain-seconds",
                                     "1",
                                     "--tokens",
                                     dir_ + "/tokens.txt",
                                     "--tls-cert",
                                     dir_ + "/server.pem",
                                     "--tls-key",
                                     dir_ + "/server.key",
                                     "--tls-client-ca",
                                     dir_ + "/ca.pem"};
    const std::string log = dir_ + "/topomapd.log";
    server_pid_ = fork();
    ASSERT_GE(server_pid_, 0);
    if (server_pid_ == 0) {
      FILE* f = freopen(log.c_str(), "w", stderr);
      (void)f;
      std::vector<char*> argv;
      for (auto& a : args) argv.push_back(a.data());
      argv.push_back(nullptr);
      execv(argv[0], argv.data());
      _exit(127);
    }
    const std::regex port_re(R"(\(port (\d+)\))");
    std::smatch m;
    for (int i = 0; i < 3000 && address_.empty(); ++i) {
      const std::string text = Slurp("topomapd.log");
      if (std::regex_search(text, m, port_re)) {
        address_ = absl::StrCat("localhost:", m[1].str());
      } else {
        ASSERT_EQ(waitpid(server_pid_, nullptr, WNOHANG), 0)
            << "topomapd exited: " << text;
        std::this_thread::sleep_for(std::chrono::milliseconds(20));
      }
    }
    ASSERT_FALSE(address_.empty()) << Slurp("topomapd.log");
    int health = 1;
    for (int i = 0; i < 100 && health != 0; ++i) {
      health = Run(Tls({"health"}));
      if (health != 0)
        std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    ASSERT_EQ(health, 0) << err_ << Slurp("topomapd.log");
  }

  void TearDown() override {
    if (server_pid_ > 0) {
      kill(server_pid_, SIGTERM);
      waitpid(server_pid_, nullptr, 0);
    }
    std::error_code ec;
    if (!dir_.empty()) std::filesystem::remove_all(dir_, ec);
  }

  // `args` after the mutual-TLS flags.
  std::vector<std::string> Tls(std::vector<std::string> args) const {
    args.insert(args.begin(),
                {"--tls-ca", dir_ + "/ca.pem", "--tls-cert",
                 dir_ + "/client.pem", "--tls-key", dir_ + "/client.key"});
    return args;
  }

  pid_t server_pid_ = -1;
};

TEST_F(ConsoleTlsTest, MutualTlsAndTokens) {
  ASSERT_EQ(Run(Tls({"--token", "writer-secret", "maps", "create", "reef"})), 0)
      << err_;
  ASSERT_EQ(Run(Tls({"--token", "reader-secret", "maps", "list"})), 0) << err_;
  EXPECT_EQ(out_, "reef\n");
  // A read token cannot change a map; a missing or unknown token is
  // refused.
  EXPECT_EQ(Run(Tls({"--token", "reader-secret", "maps", "delete", "reef"})),
            1);
  EXPECT_NE(err_.find("error: PERMISSION_DENIED: "), std::string::npos) << err_;
  EXPECT_EQ(Run(Tls({"maps", "list"})), 1);
  EXPECT_NE(err_.find("error: UNAUTHENTICATED: "), std::string::npos) << err_;
  EXPECT_EQ(Run(Tls({"--token", "guess", "maps", "list"})), 1);
  EXPECT_NE(err_.find("error: UNAUTHENTICATED: "), std::string::npos) << err_;
  // The token may come from the environment instead.
  setenv("TOPOMAP_TOKEN", "reader-secret", 1);
  const int from_env = Run(Tls({"maps", "list"}));
  unsetenv("TOPOMAP_TOKEN");
  EXPECT_EQ(from_env, 0) << err_;
  EXPECT_EQ(out_, "reef\n");

  // Without a client certificate, or in plaintext, there is no connection.
  EXPECT_EQ(Run({"--tls-ca", dir_ + "/ca.pem", "--token", "reader-secret",
                 "maps", "list"}),
            1);
  EXPECT_NE(err_.find("error: UNAVAILABLE: "), std::string::npos) << err_;
  EXPECT_EQ(Run({"--token", "reader-secret", "maps", "list"}), 1);
  EXPECT_NE(err_.find("error: UNAVAILABLE: "), std::string::npos) << err_;
  // Trusting the wrong CA (here the client's own certificate, which did
  // not sign the server's) fails the check of the server's certificate.
  EXPECT_EQ(Run({"--tls-ca", dir_ + "/client.pem", "--tls-cert",
                 dir_ + "/client.pem", "--tls-key", dir_ + "/client.key",
                 "--token", "reader-secret", "maps", "list"}),
            1);
  EXPECT_NE(err_.find("error: UNAVAILABLE: "), std::string::npos) << err_;

  // Flag mistakes are caught before connecting.
  EXPECT_NE(Run({"--tls-ca", dir_ + "/ca.pem", "--tls-key",
                 dir_ + "/client.key", "maps", "list"}),
            0);
  EXPECT_NE(err_.find("--tls-cert"), std::string::npos) << err_;
  EXPECT_EQ(Run({"--tls-ca", dir_ + "/tokens.txt", "maps", "list"}), 1);
  EXPECT_NE(err_.find("error: INVALID_ARGUMENT: tls_ca_file: "),
            std::string::npos)
      << err_;
  EXPECT_NE(err_.find("is not a PEM file"), std::string::npos) << err_;
}

// `topomap export`: the trajectory the server stored for each frame, as CSV
// and KITTI, and the place graph as GeoJSON, against the real server.
TEST_F(ConsoleTest, ExportTrajectoryAndGeoJson) {
  ASSERT_NO_FATAL_FAILURE(CreateAndIngest());
  ASSERT_EQ(
      Run({"export", "--map", "reef", "--vehicle", "auv1", "--format", "csv"}),
      0)
      << err_;
  std::istringstream csv(out_);
  std::string line;
  std::getline(csv, line);
  EXPECT_EQ(line.rfind("sequence,placed,x,y,heading", 0), 0u) << line;
  EXPECT_NE(line.find(",timestamp_us,run"), std::string::npos) << line;
  int rows = 0;
  double last_x = 0;
  while (std::getline(csv, line)) {
    std::vector<std::string> cells = absl::StrSplit(line, ',');
    ASSERT_EQ(cells.size(), 10u) << line;
    EXPECT_EQ(std::stoi(cells[0]), rows) << line;  // sequences in order
    last_x = std::stod(cells[2]);
    // An image's capture time is its file's modification time.
    struct stat st;
    ASSERT_EQ(
        stat(absl::StrFormat("%s/frame_%03d.jpg", frames_, rows).c_str(), &st),
        0);
    EXPECT_EQ(std::stoll(cells[8]),
              int64_t{st.st_mtim.tv_sec} * 1000000 + st.st_mtim.tv_nsec / 1000)
        << line;
    ++rows;
  }
  EXPECT_EQ(rows, kFrames);
  // The strip runs 6 cm a frame along +x from the first frame.
  EXPECT_NEAR(last_x, 0.06 * (kFrames - 1), 0.05) << out_;

  const std::string kitti = dir_ + "/auv1.kitti";
  ASSERT_EQ(Run({"export", "--map", "reef", "--vehicle", "auv1", "--format",
                 "kitti", "--out", kitti}),
            0)
      << err_;
  EXPECT_NE(out_.find("wrote kitti of reef / auv1"), std::string::npos);
  std::ifstream kin(kitti);
  int poses = 0;
  while (std::getline(kin, line)) {
    std::istringstream l(line);
    int n = 0;
    double v;
    while (l >> v) ++n;
    EXPECT_EQ(n, 12) << line;
    ++poses;
  }
  EXPECT_EQ(poses, kFrames);  // one vehicle on an empty map: all placed

  ASSERT_EQ(Run({"--json", "maps", "info", "reef"}), 0);
  const int places = static_cast<int>(Field(out_, "places"));
  ASSERT_EQ(Run({"export", "--map", "reef", "--format", "geojson"}), 0) << err_;
  const nlohmann::json geo = nlohmann::json::parse(out_);
  EXPECT_EQ(geo["type"], "FeatureCollection");
  int points = 0, lines = 0;
  for (const auto& feature : geo["features"]) {
    (feature["geometry"]["type"] == "Point" ? points : lines)++;
  }
  EXPECT_EQ(points, places);
  EXPECT_GE(lines, places - 1);  // consecutive places are joined

  // Bad input: a readable message and a non-zero exit.
  EXPECT_NE(Run({"export", "--map", "reef", "--format", "csv"}), 0);
  EXPECT_NE(err_.find("give --vehicle"), std::string::npos) << err_;
  EXPECT_EQ(Run({"export", "--map", "reef", "--vehicle", "auv9", "--format",
                 "kitti"}),
            1);
  EXPECT_NE(err_.find("has no vehicle auv9 (it has auv1)"), std::string::npos)
      << err_;
  EXPECT_NE(
      Run({"export", "--map", "reef", "--vehicle", "auv1", "--format", "g2o"}),
      0);
  EXPECT_NE(err_.find("g2o"), std::string::npos) << err_;
  EXPECT_EQ(Run({"export", "--map", "nope", "--format", "geojson"}), 1);
  EXPECT_NE(err_.find("NOT_FOUND"), std::string::npos) << err_;
}

// `ingest --timestamps LIST`: exactly the listed images, in the list's
// order, with its capture times; `export` gives those times back in every
// format, one pose per frame.
TEST_F(ConsoleTest, IngestTimestampsFileAndExportEveryFormat) {
  WriteFrames();
  ASSERT_EQ(Run({"maps", "create", "reef"}), 0) << err_;
  // The first 12 of the 20 images, at irregular times, named relative to
  // the list's folder as TUM's rgb.txt does; the other 8 must not be sent.
  constexpr int kListed = 12;
  std::vector<int64_t> us;
  std::vector<std::string> seconds;
  std::string list = "# color images\n# timestamp filename\n";
  for (int i = 0; i < kListed; ++i) {
    us.push_back(1305031102175304 + 33367 * i + (i % 3) * 11);
    seconds.push_back(
        absl::StrFormat("%d.%06d", us.back() / 1000000, us.back() % 1000000));
    absl::StrAppendFormat(&list, "%s%sframes/frame_%03d.jpg\n", seconds.back(),
                          i == 4 ? "\t" : " ", i);
  }
  std::ofstream(dir_ + "/rgb.txt") << list;
  ASSERT_EQ(Run({"--json", "ingest", frames_, "--map", "reef", "--timestamps",
                 dir_ + "/rgb.txt", "--window", "3"}),
            0)
      << err_;
  EXPECT_EQ(Field(out_, "sent"), kListed) << out_;
  EXPECT_EQ(Field(out_, "last_sequence"), kListed - 1) << out_;

  // TUM: the times exactly as listed, z = 0, a unit yaw quaternion.
  ASSERT_EQ(
      Run({"export", "--map", "reef", "--vehicle", "auv1", "--format", "tum"}),
      0)
      << err_;
  {
    std::istringstream in(out_);
    std::string line;
    int n = 0;
    while (std::getline(in, line)) {
      if (line.empty() || line[0] == '#') continue;
      std::istringstream l(line);
      std::string t;
      double tx, ty, tz, qx, qy, qz, qw;
      ASSERT_TRUE(l >> t >> tx >> ty >> tz >> qx >> qy >> qz >> qw) << line;
      ASSERT_LT(n, kListed) << line;
      EXPECT_EQ(t, seconds[n]) << line;
      EXPECT_EQ(tz, 0.0);
      EXPECT_EQ(qx, 0.0);
      EXPECT_EQ(qy, 0.0);
      EXPECT_NEAR(qz * qz + qw * qw, 1.0, 1e-6) << line;
      EXPECT_NEAR(tx, 0.06 * n, 0.05) << line;
      ++n;
    }
    EXPECT_EQ(n, kListed);
  }
  // CSV: every frame with its time in microseconds.
  ASSERT_EQ(
      Run({"export", "--map", "reef", "--vehicle", "auv1", "--format", "csv"}),
      0)
      << err_;
  {
    std::istringstream in(out_);
    std::string line;
    std::getline(in, line);  // the header
    int n = 0;
    while (std::getline(in, line)) {
      std::vector<std::string> cells = absl::StrSplit(line, ',');
      ASSERT_EQ(cells.size(), 10u) << line;
      ASSERT_LT(n, kListed) << line;
      EXPECT_EQ(std::stoll(cells[0]), n) << line;
      EXPECT_EQ(std::stoll(cells[8]), us[n]) << line;
      ++n;
    }
    EXPECT_EQ(n, kListed);
  }
  // KITTI: one 3x4 matrix per frame, to a file.
  const std::string kitti = dir_ + "/poses.txt";
  ASSERT_EQ(Run({"export", "--map", "reef", "--vehicle", "auv1", "--format",
                 "kitti", "--out", kitti}),
            0)
      << err_;
  {
    std::ifstream in(kitti);
    std::string line;
    int n = 0;
    while (std::getline(in, line)) {
      std::istringstream l(line);
      std::vector<double> v;
      double x;
      while (l >> x) v.push_back(x);
      ASSERT_EQ(v.size(), 12u) << line;
      EXPECT_EQ(v[11], 0.0);  // tz
      ++n;
    }
    EXPECT_EQ(n, kListed);
  }
  // KITTI's times.txt: a line per pose line, seconds since the first.
  ASSERT_EQ(Run({"export", "--map", "reef", "--vehicle", "auv1", "--format",
                 "kitti-times"}),
            0)
      << err_;
  {
    std::istringstream in(out_);
    double t = 0.0;
    int n = 0;
    while (in >> t) {
      ASSERT_LT(n, kListed);
      EXPECT_NEAR(t, (us[n] - us[0]) * 1e-6, 1e-9) << n;
      ++n;
    }
    EXPECT_EQ(n, kListed);
  }
  // GeoJSON: every place carries the time of the frame that made it.
  ASSERT_EQ(Run({"--json", "maps", "info", "reef"}), 0);
  const int places = static_cast<int>(Field(out_, "places"));
  ASSERT_EQ(Run({"export", "--map", "reef", "--format", "geojson"}), 0) << err_;
  const nlohmann::json geo = nlohmann::json::parse(out_);
  int points = 0;
  for (const auto& feature : geo["features"]) {
    if (feature["geometry"]["type"] != "Point") continue;
    ++points;
    const int64_t t = feature["properties"]["timestamp_us"];
    EXPECT_NE(std::find(us.begin(), us.end(), t), us.end()) << t;
  }
  EXPECT_EQ(points, places);
  EXPECT_GE(points, 2);

  // A broken list is refused before any frame is sent, naming the line and
  // the rule.
  std::ofstream(dir_ + "/bad.txt")
      << "# t f\n2.0 frames/frame_000.jpg\n1.5 frames/frame_001.jpg\n";
  EXPECT_EQ(Run({"ingest", frames_, "--map", "reef", "--vehicle", "auv2",
                 "--timestamps", dir_ + "/bad.txt"}),
            1);
  EXPECT_NE(err_.find("bad.txt:3: timestamps must increase: 1.5 is not after "
                      "2.0"),
            std::string::npos)
      << err_;
  auto d = client_->DescribeMap("reef");
  ASSERT_TRUE(d.ok());
  EXPECT_EQ(d->frames(), kListed);

  // --rate: an image's capture time is sequence / rate.
  ASSERT_EQ(Run({"maps", "create", "dock"}), 0) << err_;
  ASSERT_EQ(
      Run({"ingest", frames_, "--map", "dock", "--rate", "400", "--quiet"}), 0)
      << err_;
  ASSERT_EQ(
      Run({"export", "--map", "dock", "--vehicle", "auv1", "--format", "csv"}),
      0)
      << err_;
  {
    std::istringstream in(out_);
    std::string line;
    std::getline(in, line);
    int n = 0;
    while (std::getline(in, line)) {
      std::vector<std::string> cells = absl::StrSplit(line, ',');
      ASSERT_EQ(cells.size(), 10u) << line;
      EXPECT_EQ(std::stoll(cells[8]), 2500 * n) << line;
      ++n;
    }
    EXPECT_EQ(n, kFrames);
  }
}

}  // namespace
}  // namespace topomap::client
