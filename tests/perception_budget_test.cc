// Issue 14 item 6: one small request must not take gigabytes. A map whose
// camera is 4096 x 4096 (the largest the image gate allows) is sent tiny
// JPEGs whose headers declare 4096 x 4096: before the perception memory
// budget each was decoded and run through SIFT (17.9 s and 3.9 GB for one,
// 7.3 GB for two at once). Now each is priced from its header, refused at
// once with RESOURCE_EXHAUSTED and never decoded, however many arrive
// together, the server's peak memory stays small, and a map with a small
// camera is still served meanwhile.
#include <gtest/gtest.h>

#include <fstream>
#include <string>
#include <thread>
#include <vector>

#include "core/testing/image_encoding.h"
#include "tests/server_process.h"
#include "tests/test_scene.h"

namespace topomap::tests {
namespace {

constexpr int kBig = 4096;
constexpr int kCalls = 12;

// A real 32 x 32 JPEG whose frame header (SOF0) is rewritten to declare
// kBig x kBig: a few hundred bytes that libjpeg decodes into a full-size
// frame (the missing scan data reads as grey), i.e. what an attacker sends.
std::string HugeHeaderJpeg() {
  std::vector<uint8_t> jpeg =
      testing::EncodeJpeg(cv::Mat(32, 32, CV_8UC1, cv::Scalar(90)), 90);
  for (size_t i = 2; i + 8 < jpeg.size(); ++i) {
    if (jpeg[i] == 0xFF && jpeg[i + 1] == 0xC0) {
      // FFC0, length(2), precision(1), height(2), width(2)
      jpeg[i + 5] = kBig >> 8;
      jpeg[i + 6] = kBig & 0xFF;
      jpeg[i + 7] = kBig >> 8;
      jpeg[i + 8] = kBig & 0xFF;
      return std::string(jpeg.begin(), jpeg.end());
    }
  }
  ADD_FAILURE() << "no SOF0 in the encoded JPEG";
  return {};
}

v1::CreateMapRequest BigCameraMap(const std::string& id) {
  v1::CreateMapRequest r;
  r.set_map_id(id);
  v1::SensorSpec* cam = r.add_sensors();
  cam->set_sensor_id("cam");
  cam->set_kind(v1::SENSOR_KIND_CAMERA);
  v1::CameraModel* m = cam->mutable_camera();
  m->set_width(kBig);
  m->set_height(kBig);
  m->set_fx(2000);
  m->set_fy(2000);
  m->set_cx(kBig / 2.0);
  m->set_cy(kBig / 2.0);
  m->set_metres_per_pixel(0.001);
  return r;
}

// VmHWM of /proc/<pid>/status (peak resident memory), bytes; -1 if unread.
int64_t PeakRss(pid_t pid) {
  std::ifstream status("/proc/" + std::to_string(pid) + "/status");
  std::string line;
  while (std::getline(status, line)) {
    if (line.rfind("VmHWM:", 0) == 0) {
      return std::stoll(line.substr(6)) * 1024;  // "VmHWM:  1234 kB"
    }
  }
  return -1;
}

TEST(PerceptionBudgetTest, HugeDeclaredFramesAreRefusedBeforeDecoding) {
  auto started = ServerProcess::Start();  // --perception-memory-mb 2048
  ASSERT_TRUE(started.ok()) << started.status();
  std::unique_ptr<ServerProcess> server = *std::move(started);
  auto maps = v1::MapService::NewStub(server->channel());
  v1::CreateMapResponse created;
  grpc::Status s = maps->CreateMap(Ctx().get(), BigCameraMap("big"), &created);
  ASSERT_TRUE(s.ok()) << s.error_message();
  ASSERT_TRUE(
      maps->CreateMap(Ctx().get(), TestScene::NewMap("small"), &created).ok());

  const std::string jpeg = HugeHeaderJpeg();
  ASSERT_LT(jpeg.size(), 1024u);
  v1::LocalizeRequest look;
  look.set_map_id("big");
  v1::Observation* obs = look.add_observations();
  obs->set_sensor_id("cam");
  obs->set_image(jpeg);

  std::vector<grpc::Status> statuses(kCalls);
  std::vector<std::thread> threads;
  for (int i = 0; i < kCalls; ++i) {
    threads.emplace_back([&, i] {
      auto nav = v1::NavigationService::NewStub(server->NewChannel());
      v1::LocalizeResponse r;
      statuses[i] = nav->Localize(Ctx().get(), look, &r);
    });
  }
  for (auto& t : threads) t.join();
  for (const grpc::Status& st : statuses) {
    EXPECT_EQ(st.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED)
        << st.error_message();
    EXPECT_NE(st.error_message().find("4096x4096"), std::string::npos)
        << st.error_message();
    EXPECT_NE(st.error_message().find("perception memory budget (2048 MiB)"),
              std::string::npos)
        << st.error_message();
  }

  // The same frame ingested: refused the same way, nothing stored.
  auto mapping = v1::MappingService::NewStub(server->channel());
  v1::IngestFrameRequest ingest;
  ingest.set_map_id("big");
  ingest.mutable_frame()->set_vehicle_id("auv");
  *ingest.mutable_frame()->add_observations() = *obs;
  v1::IngestFrameResponse ingested;
  s = mapping->IngestFrame(Ctx().get(), ingest, &ingested);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED)
      << s.error_message();
  v1::DescribeMapRequest describe;
  describe.set_map_id("big");
  v1::MapDescription described;
  ASSERT_TRUE(maps->DescribeMap(Ctx().get(), describe, &described).ok());
  EXPECT_EQ(described.frames(), 0);

  // A frame of a small camera still goes through the whole perception.
  v1::IngestFrameResponse small;
  s = mapping->IngestFrame(
      Ctx().get(),
      TestScene::Get().ImageFrame("small", "auv", 0, Pose2d{2.0, 2.0, 0.0}),
      &small);
  EXPECT_TRUE(s.ok()) << s.error_message();

  const int64_t peak = PeakRss(server->pid());
  ASSERT_GT(peak, 0);
  EXPECT_LT(peak, int64_t{1} << 30) << "peak RSS " << (peak >> 20) << " MiB";
  EXPECT_EQ(server->Stop(), 0);
}

}  // namespace
}  // namespace topomap::tests
