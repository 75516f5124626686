// A sensor's GCS options (SensorSpec.gcs) through the real topomapd: they
// shape the map that is built, DescribeMap shows them, they survive a
// restart on the same database, and bad values are INVALID_ARGUMENT.
#include <gtest/gtest.h>

#include <filesystem>

#include "grpc/health/v1/health.grpc.pb.h"
#include "tests/server_process.h"
#include "tests/test_scene.h"

namespace topomap::tests {
namespace {

constexpr int kCap = 300;
constexpr int kFrames = 30;
constexpr int kMoreFrames = 10;

// Frame `i` of a strip along +x, 6 cm apart (a new view of the floor every
// frame, so the camera map keeps wanting new cells).
Pose2d StripPose(int i) { return Pose2d{1.2 + 0.06 * i, 1.5, 0.0}; }

const v1::SensorDescription* FindSensor(const v1::MapDescription& d,
                                        const std::string& id) {
  for (const auto& s : d.sensors()) {
    if (s.spec().sensor_id() == id) return &s;
  }
  return nullptr;
}

class SensorGcsTest : public ::testing::Test {
 protected:
  void SetUp() override {
    char tmpl[] = "/tmp/topomap-gcs-XXXXXX";
    ASSERT_NE(mkdtemp(tmpl), nullptr);
    dir_ = tmpl;
    ASSERT_NO_FATAL_FAILURE(Start());
  }
  void TearDown() override {
    if (server_) {
      EXPECT_EQ(server_->Stop(), 0) << server_->Log();
    }
    server_.reset();
    std::filesystem::remove_all(dir_);
  }
  void Start() {
    auto s = ServerProcess::Start(dir_);
    ASSERT_TRUE(s.ok()) << s.status();
    server_ = *std::move(s);
    maps_ = v1::MapService::NewStub(server_->channel());
    mapping_ = v1::MappingService::NewStub(server_->channel());
  }
  v1::MapDescription Describe(const std::string& map) {
    v1::DescribeMapRequest d;
    d.set_map_id(map);
    v1::MapDescription desc;
    const grpc::Status s = maps_->DescribeMap(Ctx().get(), d, &desc);
    EXPECT_TRUE(s.ok()) << s.error_message();
    return desc;
  }
  // Ingests frames [begin, end) of the strip into every map of `maps`
  // (rendered once each); the camera nodes each frame added, summed per
  // map.
  std::vector<int> Ingest(const std::vector<std::string>& maps, int begin,
                          int end) {
    std::vector<int> added(maps.size(), 0);
    for (int i = begin; i < end; ++i) {
      v1::IngestFrameRequest r =
          TestScene::Get().ImageFrame("", "auv1", i, StripPose(i));
      for (size_t m = 0; m < maps.size(); ++m) {
        r.set_map_id(maps[m]);
        v1::IngestFrameResponse resp;
        const grpc::Status s = mapping_->IngestFrame(Ctx().get(), r, &resp);
        EXPECT_TRUE(s.ok())
            << maps[m] << " frame " << i << ": " << s.error_message();
        added[m] += resp.result().nodes_added();
      }
    }
    return added;
  }

  std::string dir_;
  std::unique_ptr<ServerProcess> server_;
  std::unique_ptr<v1::MapService::Stub> maps_;
  std::unique_ptr<v1::MappingService::Stub> mapping_;
};

TEST_F(SensorGcsTest, MaxNodesCapsTheCameraMapAcrossARestart) {
  v1::CreateMapRequest capped = TestScene::NewMap("capped");
  ASSERT_EQ(capped.sensors(0).sensor_id(), "cam");
  capped.mutable_sensors(0)->mutable_gcs()->set_max_nodes(kCap);
  v1::CreateMapResponse created;
  grpc::Status s = maps_->CreateMap(Ctx().get(), capped, &created);
  ASSERT_TRUE(s.ok()) << s.error_message();
  // CreateMap answers with the options in force: the cap, and the camera's
  // defaults for the rest.
  const v1::SensorDescription* cam = FindSensor(created.map(), "cam");
  ASSERT_NE(cam, nullptr);
  EXPECT_EQ(cam->spec().gcs().max_nodes(), kCap);
  EXPECT_EQ(cam->spec().gcs().insertion_distance(), 200.0);
  EXPECT_EQ(cam->spec().gcs().lambda(), 0);
  s = maps_->CreateMap(Ctx().get(), TestScene::NewMap("default"), &created);
  ASSERT_TRUE(s.ok()) << s.error_message();
  cam = FindSensor(created.map(), "cam");
  ASSERT_NE(cam, nullptr);
  EXPECT_EQ(cam->spec().gcs().max_nodes(), 0);

  Ingest({"capped", "default"}, 0, kFrames);
  const v1::MapDescription capped_desc = Describe("capped");
  const v1::MapDescription default_desc = Describe("default");
  const v1::SensorDescription* capped_cam = FindSensor(capped_desc, "cam");
  const v1::SensorDescription* default_cam = FindSensor(default_desc, "cam");
  ASSERT_NE(capped_cam, nullptr);
  ASSERT_NE(default_cam, nullptr);
  EXPECT_EQ(capped_desc.frames(), kFrames);
  EXPECT_EQ(default_desc.frames(), kFrames);
  RecordProperty("capped_nodes", capped_cam->nodes());
  RecordProperty("default_nodes", default_cam->nodes());
  EXPECT_GT(capped_cam->nodes(), 3);
  EXPECT_LE(capped_cam->nodes(), kCap);
  // Without the cap the same frames grow well past it.
  EXPECT_GT(default_cam->nodes(), kCap);
  EXPECT_GT(default_cam->nodes(), capped_cam->nodes());

#if TOPOMAP_TESTS_HAVE_STORAGE
  EXPECT_EQ(server_->Stop(), 0) << server_->Log();
  server_.reset();
  ASSERT_NO_FATAL_FAILURE(Start());
  const v1::MapDescription reopened = Describe("capped");
  const v1::SensorDescription* again = FindSensor(reopened, "cam");
  ASSERT_NE(again, nullptr);
  EXPECT_EQ(again->spec().gcs().max_nodes(), kCap);
  EXPECT_EQ(again->spec().gcs().insertion_distance(), 200.0);
  EXPECT_EQ(again->nodes(), capped_cam->nodes());
  // New ground after the restart: the map still inserts cells, and the
  // reloaded cap still holds them.
  const std::vector<int> added =
      Ingest({"capped"}, kFrames, kFrames + kMoreFrames);
  EXPECT_GT(added[0], 0);
  const v1::MapDescription after = Describe("capped");
  const v1::SensorDescription* after_cam = FindSensor(after, "cam");
  ASSERT_NE(after_cam, nullptr);
  RecordProperty("capped_nodes_after_restart", after_cam->nodes());
  RecordProperty("nodes_added_after_restart", added[0]);
  EXPECT_EQ(after.frames(), kFrames + kMoreFrames);
  EXPECT_LE(after_cam->nodes(), kCap);
  EXPECT_EQ(after_cam->spec().gcs().max_nodes(), kCap);
#endif
}

TEST_F(SensorGcsTest, BadGcsValuesAreInvalidArgument) {
  v1::CreateMapResponse created;
  ASSERT_TRUE(
      maps_->CreateMap(Ctx().get(), TestScene::NewMap("reef"), &created).ok());

  // AddSensor with a cap below a triangle's three cells.
  v1::AddSensorRequest add;
  add.set_map_id("reef");
  add.mutable_sensor()->set_sensor_id("sonar2");
  add.mutable_sensor()->set_kind(v1::SENSOR_KIND_DESCRIPTORS);
  add.mutable_sensor()->set_descriptor_dimension(16);
  add.mutable_sensor()->mutable_gcs()->set_max_nodes(2);
  v1::AddSensorResponse added;
  grpc::Status s = maps_->AddSensor(Ctx().get(), add, &added);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(s.error_message().find("gcs.max_nodes"), std::string::npos)
      << s.error_message();
  EXPECT_NE(s.error_message().find("sonar2"), std::string::npos)
      << s.error_message();

  // A negative lambda in CreateMap creates nothing.
  v1::CreateMapRequest bad = TestScene::NewMap("wreck");
  bad.mutable_sensors(1)->mutable_gcs()->set_lambda(-1);
  s = maps_->CreateMap(Ctx().get(), bad, &created);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(s.error_message().find("gcs.lambda"), std::string::npos)
      << s.error_message();
  v1::DescribeMapRequest d;
  d.set_map_id("wreck");
  v1::MapDescription desc;
  EXPECT_EQ(maps_->DescribeMap(Ctx().get(), d, &desc).error_code(),
            grpc::StatusCode::NOT_FOUND);

  // The server still answers, the map still has only its two sensors, and
  // the same sensor with a valid cap is accepted.
  absl::StatusOr<int> h = CheckHealth(server_->channel());
  ASSERT_TRUE(h.ok()) << h.status();
  EXPECT_EQ(*h, grpc::health::v1::HealthCheckResponse::SERVING);
  EXPECT_EQ(Describe("reef").sensors_size(), 2);
  add.mutable_sensor()->mutable_gcs()->set_max_nodes(3);
  s = maps_->AddSensor(Ctx().get(), add, &added);
  EXPECT_TRUE(s.ok()) << s.error_message();
  const v1::MapDescription reef = Describe("reef");
  const v1::SensorDescription* sonar2 = FindSensor(reef, "sonar2");
  ASSERT_NE(sonar2, nullptr);
  EXPECT_EQ(sonar2->spec().gcs().max_nodes(), 3);
}

}  // namespace
}  // namespace topomap::tests
