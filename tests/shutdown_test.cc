// SIGTERM with long-lived calls open and a long --drain-seconds: the
// process still exits promptly with code 0 (open streams are ended at
// shutdown, not waited on for the whole drain deadline), and what was
// acknowledged before the signal is there after a restart. The bound on
// the exit time is generous: this checks that nothing hangs, not speed.
#include <gtest/gtest.h>

#include <filesystem>
#include <thread>

#include "grpc/health/v1/health.grpc.pb.h"
#include "tests/map_readback.h"
#include "tests/server_process.h"
#include "tests/test_scene.h"

namespace topomap::tests {
namespace {

#if TOPOMAP_TESTS_HAVE_STORAGE

constexpr double kDrainSeconds = 30;
constexpr double kExitBoundSeconds = 10;

class ShutdownTest : public ::testing::Test {
 protected:
  void SetUp() override {
    char tmpl[] = "/tmp/topomap-shutdown-XXXXXX";
    ASSERT_NE(mkdtemp(tmpl), nullptr);
    dir_ = tmpl;
    ServerProcess::Options o;
    o.dir = dir_;
    o.drain_seconds = kDrainSeconds;
    auto s = ServerProcess::Start(o);
    ASSERT_TRUE(s.ok()) << s.status();
    server_ = *std::move(s);
    auto maps = v1::MapService::NewStub(server_->channel());
    v1::CreateMapResponse created;
    ASSERT_TRUE(
        maps->CreateMap(Ctx().get(), TestScene::NewMap("reef"), &created).ok());
    auto mapping = v1::MappingService::NewStub(server_->channel());
    std::mt19937 rng(21);
    for (int i = 0; i < 5; ++i) {
      v1::IngestFrameResponse r;
      ASSERT_TRUE(mapping
                      ->IngestFrame(Ctx().get(),
                                    TestScene::SonarFrame(
                                        "reef", "auv", i,
                                        Pose2d{1.0 + 0.05 * i, 1.0, 0.0}, rng),
                                    &r)
                      .ok());
    }
  }
  void TearDown() override {
    server_.reset();
    std::filesystem::remove_all(dir_);
  }
  // SIGTERM; the exit code, and how long the exit took in *seconds.
  int Terminate(double* seconds) {
    const auto t0 = std::chrono::steady_clock::now();
    const int code = server_->Stop(kDrainSeconds + 30);
    *seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0)
            .count();
    return code;
  }
  // After a restart on the same folder: the five frames, once each.
  void ExpectFramesAfterRestart() {
    auto s = ServerProcess::Start(dir_);
    ASSERT_TRUE(s.ok()) << s.status();
    absl::StatusOr<StoredFrames> stored =
        ReadStoredFrames((*s)->channel(), "reef");
    ASSERT_TRUE(stored.ok()) << stored.status();
    EXPECT_EQ(stored->frames, 5);
    EXPECT_EQ(stored->sequences["auv"], (std::vector<int64_t>{0, 1, 2, 3, 4}));
    EXPECT_EQ((*s)->Stop(), 0) << (*s)->Log();
  }

  std::string dir_;
  std::unique_ptr<ServerProcess> server_;
};

TEST_F(ShutdownTest, AnIdleWatchDoesNotHoldTheDrain) {
  // An idle console: subscribed, nothing changing.
  auto inspect = v1::InspectionService::NewStub(server_->NewChannel());
  grpc::ClientContext watch_ctx;
  v1::WatchMapRequest w;
  w.set_map_id("reef");
  auto watch = inspect->WatchMap(&watch_ctx, w);
  watch->WaitForInitialMetadata();
  std::thread console([&] {
    v1::MapChange c;
    while (watch->Read(&c)) {
    }
  });
  double seconds = 0;
  EXPECT_EQ(Terminate(&seconds), 0) << server_->Log();
  EXPECT_LT(seconds, kExitBoundSeconds) << server_->Log();
  RecordProperty("exit_seconds", std::to_string(seconds));
  console.join();
  // The console learns the stream ended (OK: the server closed it).
  grpc::Status s = watch->Finish();
  EXPECT_TRUE(s.ok() || s.error_code() == grpc::StatusCode::UNAVAILABLE)
      << s.error_code() << " " << s.error_message();
  ExpectFramesAfterRestart();
}

TEST_F(ShutdownTest, AnIdleHealthWatchDoesNotHoldTheDrain) {
  // A load balancer watching health.
  auto health = grpc::health::v1::Health::NewStub(server_->NewChannel());
  grpc::ClientContext health_ctx;
  grpc::health::v1::HealthCheckRequest hr;
  auto health_watch = health->Watch(&health_ctx, hr);
  grpc::health::v1::HealthCheckResponse r;
  ASSERT_TRUE(health_watch->Read(&r));
  EXPECT_EQ(r.status(), grpc::health::v1::HealthCheckResponse::SERVING);
  std::vector<int> seen;
  std::thread balancer([&] {
    grpc::health::v1::HealthCheckResponse next;
    while (health_watch->Read(&next)) seen.push_back(next.status());
  });
  double seconds = 0;
  EXPECT_EQ(Terminate(&seconds), 0) << server_->Log();
  EXPECT_LT(seconds, kExitBoundSeconds) << server_->Log();
  RecordProperty("exit_seconds", std::to_string(seconds));
  balancer.join();
  // It was told NOT_SERVING before the stream ended.
  ASSERT_FALSE(seen.empty());
  EXPECT_EQ(seen.back(), grpc::health::v1::HealthCheckResponse::NOT_SERVING);
  (void)health_watch->Finish();
  ExpectFramesAfterRestart();
}

TEST_F(ShutdownTest, AnIdleIngestStreamDoesNotHoldTheDrain) {
  // A vehicle with its stream open between frames: it sent one and got
  // the ack.
  auto mapping = v1::MappingService::NewStub(server_->NewChannel());
  grpc::ClientContext stream_ctx;
  auto stream = mapping->IngestStream(&stream_ctx);
  std::mt19937 rng(5);
  ASSERT_TRUE(stream->Write(
      TestScene::SonarFrame("reef", "auv2", 0, Pose2d{1.0, 2.0, 0.0}, rng)));
  v1::IngestAck ack;
  ASSERT_TRUE(stream->Read(&ack));
  ASSERT_EQ(ack.code(), 0) << ack.message();

  double seconds = 0;
  EXPECT_EQ(Terminate(&seconds), 0) << server_->Log();
  EXPECT_LT(seconds, kExitBoundSeconds) << server_->Log();
  RecordProperty("exit_seconds", std::to_string(seconds));
  // The vehicle's stream ends with an error it can act on (reconnect to
  // the restarted server and resend what was not acknowledged).
  EXPECT_FALSE(stream->Read(&ack));
  grpc::Status s = stream->Finish();
  EXPECT_TRUE(s.error_code() == grpc::StatusCode::UNAVAILABLE ||
              s.error_code() == grpc::StatusCode::CANCELLED)
      << s.error_code() << " " << s.error_message();

  // The acknowledged stream frame survived as well.
  auto restarted = ServerProcess::Start(dir_);
  ASSERT_TRUE(restarted.ok()) << restarted.status();
  absl::StatusOr<StoredFrames> stored =
      ReadStoredFrames((*restarted)->channel(), "reef");
  ASSERT_TRUE(stored.ok()) << stored.status();
  EXPECT_EQ(stored->frames, 6);
  EXPECT_EQ(stored->sequences["auv2"], (std::vector<int64_t>{0}));
  EXPECT_EQ((*restarted)->Stop(), 0);
}

// The other side: a call still in flight at SIGTERM is drained, not cut.
// A backup download read slowly keeps its handler blocked in Write (flow
// control) across the signal; it must still deliver every byte and end OK.
TEST_F(ShutdownTest, ACallInFlightIsDrainedNotCut) {
  // ~12 MB of descriptors, so the download cannot sit in buffers whole.
  auto maps = v1::MapService::NewStub(server_->channel());
  v1::AddSensorRequest add;
  add.set_map_id("reef");
  add.mutable_sensor()->set_sensor_id("wide");
  add.mutable_sensor()->set_kind(v1::SENSOR_KIND_DESCRIPTORS);
  add.mutable_sensor()->set_descriptor_dimension(128);
  v1::AddSensorResponse added;
  ASSERT_TRUE(maps->AddSensor(Ctx().get(), add, &added).ok());
  auto mapping = v1::MappingService::NewStub(server_->channel());
  std::mt19937 rng(8);
  std::uniform_int_distribution<int> byte(0, 255);
  for (int i = 0; i < 48; ++i) {
    v1::IngestFrameRequest r;
    r.set_map_id("reef");
    r.mutable_frame()->set_vehicle_id("bulk");
    r.mutable_frame()->set_sequence(i);
    r.mutable_frame()->mutable_pose_prior()->set_x(1.0 + 0.02 * i);
    r.mutable_frame()->mutable_pose_prior()->set_y(3.0);
    auto* o = r.mutable_frame()->add_observations();
    o->set_sensor_id("wide");
    auto* d = o->mutable_descriptors();
    d->set_encoding(v1::PackedDescriptors::ENCODING_UINT8);
    d->set_dimension(128);
    std::string data(2048 * 128, '\0');
    for (char& c : data) c = static_cast<char>(byte(rng));
    d->set_data(data);
    v1::IngestFrameResponse resp;
    grpc::Status s = mapping->IngestFrame(Ctx().get(), r, &resp);
    ASSERT_TRUE(s.ok()) << s.error_message();
  }

  auto backup = v1::BackupService::NewStub(server_->NewChannel());
  grpc::ClientContext ctx;
  v1::DownloadBackupRequest req;
  req.set_map_id("reef");
  req.set_chunk_bytes(64 << 10);
  auto download = backup->DownloadBackup(&ctx, req);
  v1::BackupChunk chunk;
  ASSERT_TRUE(download->Read(&chunk));
  int64_t received = chunk.data().size();
  const int64_t total = chunk.total_bytes();
  ASSERT_GT(total, 8 << 20);

  double seconds = 0;
  int code = -2;
  std::thread stop([&] { code = Terminate(&seconds); });
  // The reader stalls across the signal, then takes the rest.
  std::this_thread::sleep_for(std::chrono::seconds(2));
  EXPECT_TRUE(server_->Running()) << "stopped with a call in flight";
  bool last = chunk.last();
  while (download->Read(&chunk)) {
    EXPECT_EQ(chunk.offset(), received);
    received += chunk.data().size();
    last = chunk.last();
  }
  grpc::Status s = download->Finish();
  EXPECT_TRUE(s.ok()) << s.error_code() << " " << s.error_message();
  EXPECT_EQ(received, total);
  EXPECT_TRUE(last);
  stop.join();
  EXPECT_EQ(code, 0) << server_->Log();
  // It ended when the call did, not at the end of the drain. (The exit also
  // checkpoints this large map; on a loaded machine the test took 12 s.)
  EXPECT_LT(seconds, kDrainSeconds) << server_->Log();
}

#else

TEST(ShutdownTest, NeedsStorage) {
  GTEST_SKIP() << "topomapd built without storage/: nothing survives a stop";
}

#endif

}  // namespace
}  // namespace topomap::tests
