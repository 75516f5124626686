// Overload: with --max-inflight-ingests 1, vehicles sending camera frames
// at once get RESOURCE_EXHAUSTED for some (with a readable message) and OK
// for the rest; no call hangs, health keeps answering, and every frame
// that was acknowledged is stored exactly once while no rejected one is.
// Camera frames, because their SIFT runs inside the in-flight slot and so
// makes the calls overlap.
#include <gtest/gtest.h>

#include <atomic>
#include <map>
#include <thread>

#include "grpc/health/v1/health.grpc.pb.h"
#include "tests/map_readback.h"
#include "tests/server_process.h"
#include "tests/test_scene.h"

namespace topomap::tests {
namespace {

constexpr int kUnaryVehicles = 5;
constexpr int kFrames = 8;

TEST(OverloadTest, ExcessIngestsAreRejectedAndNothingIsLostOrDoubled) {
  auto started = ServerProcess::Start("", {"--max-inflight-ingests", "1"});
  ASSERT_TRUE(started.ok()) << started.status();
  std::unique_ptr<ServerProcess> server = *std::move(started);
  auto maps = v1::MapService::NewStub(server->channel());
  v1::CreateMapResponse created;
  ASSERT_TRUE(
      maps->CreateMap(Ctx().get(), TestScene::NewMap("reef"), &created).ok());

  // Frames rendered up front, so the vehicles start together. Vehicle v
  // drives its own lane; the last one streams, the others call IngestFrame.
  const TestScene& scene = TestScene::Get();
  const int vehicles = kUnaryVehicles + 1;
  std::vector<std::vector<v1::IngestFrameRequest>> frames(vehicles);
  for (int v = 0; v < vehicles; ++v) {
    for (int i = 0; i < kFrames; ++i) {
      frames[v].push_back(
          scene.ImageFrame("reef", "auv" + std::to_string(v), i,
                           Pose2d{1.0 + 0.05 * i, 0.8 + 0.5 * v, 0.0}));
    }
  }

  // codes[v][i]: how frame i of vehicle v ended; messages of rejections.
  std::vector<std::vector<grpc::StatusCode>> codes(
      vehicles,
      std::vector<grpc::StatusCode>(kFrames, grpc::StatusCode::UNKNOWN));
  std::vector<std::vector<std::string>> messages(
      vehicles, std::vector<std::string>(kFrames));
  std::atomic<bool> go{false}, done{false};
  std::vector<std::thread> threads;
  for (int v = 0; v < kUnaryVehicles; ++v) {
    threads.emplace_back([&, v] {
      auto mapping = v1::MappingService::NewStub(server->NewChannel());
      while (!go) std::this_thread::yield();
      for (int i = 0; i < kFrames; ++i) {
        v1::IngestFrameResponse r;
        grpc::Status s = mapping->IngestFrame(Ctx().get(), frames[v][i], &r);
        codes[v][i] = s.error_code();
        messages[v][i] = s.error_message();
      }
    });
  }
  grpc::Status stream_status;
  threads.emplace_back([&] {
    const int v = kUnaryVehicles;
    auto mapping = v1::MappingService::NewStub(server->NewChannel());
    while (!go) std::this_thread::yield();
    auto ctx = Ctx();
    auto stream = mapping->IngestStream(ctx.get());
    for (int i = 0; i < kFrames; ++i) {
      // One at a time, as a vehicle waiting for each ack would.
      if (!stream->Write(frames[v][i])) break;
      v1::IngestAck ack;
      if (!stream->Read(&ack)) break;
      codes[v][ack.sequence()] = static_cast<grpc::StatusCode>(ack.code());
      messages[v][ack.sequence()] = ack.message();
    }
    stream->WritesDone();
    stream_status = stream->Finish();
  });
  // Health while the server is busy.
  int health_ok = 0, health_bad = 0;
  std::thread prober([&] {
    auto channel = server->NewChannel();
    while (!done) {
      absl::StatusOr<int> h = CheckHealth(channel);
      if (h.ok() && *h == grpc::health::v1::HealthCheckResponse::SERVING) {
        ++health_ok;
      } else {
        ++health_bad;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
  });
  go = true;
  for (auto& t : threads) t.join();
  done = true;
  prober.join();

  EXPECT_TRUE(stream_status.ok()) << stream_status.error_message();
  EXPECT_GT(health_ok, 0);
  EXPECT_EQ(health_bad, 0);
  int ok = 0, rejected = 0;
  std::map<std::string, std::vector<int64_t>> acked;
  for (int v = 0; v < vehicles; ++v) {
    for (int i = 0; i < kFrames; ++i) {
      // Nothing hung (a 60 s deadline would be DEADLINE_EXCEEDED) and
      // nothing failed for another reason.
      if (codes[v][i] == grpc::StatusCode::OK) {
        ++ok;
        acked["auv" + std::to_string(v)].push_back(i);
      } else {
        ASSERT_EQ(codes[v][i], grpc::StatusCode::RESOURCE_EXHAUSTED)
            << "vehicle " << v << " frame " << i << ": " << messages[v][i];
        EXPECT_NE(messages[v][i].find("retry later"), std::string::npos)
            << messages[v][i];
        ++rejected;
      }
    }
  }
  RecordProperty("ok", ok);
  RecordProperty("rejected", rejected);
  EXPECT_GT(rejected, 0) << "no call was ever refused";
  EXPECT_GT(ok, 0);

  // Stored: exactly the acknowledged frames, once each, in order.
  absl::StatusOr<StoredFrames> stored =
      ReadStoredFrames(server->channel(), "reef");
  ASSERT_TRUE(stored.ok()) << stored.status();
  EXPECT_EQ(stored->frames, ok);
  for (auto& [vehicle, seqs] : acked) {
    EXPECT_EQ(stored->sequences[vehicle], seqs) << vehicle;
  }
  for (auto& [vehicle, seqs] : stored->sequences) {
    EXPECT_EQ(acked.count(vehicle), 1u) << vehicle << " was never acked";
  }

  // Without contention a retry goes through. A rejected frame older than
  // its vehicle's newest is refused as out of order; a vehicle whose last
  // frame was rejected can resend it; an acknowledged frame again is a
  // duplicate.
  auto mapping = v1::MappingService::NewStub(server->channel());
  for (int v = 0; v < vehicles; ++v) {
    if (codes[v][kFrames - 1] != grpc::StatusCode::RESOURCE_EXHAUSTED) continue;
    v1::IngestFrameResponse r;
    grpc::Status s =
        mapping->IngestFrame(Ctx().get(), frames[v][kFrames - 1], &r);
    ASSERT_TRUE(s.ok()) << s.error_message();
    EXPECT_FALSE(r.result().duplicate());
    ++ok;
    break;
  }
  for (int v = 0; v < vehicles; ++v) {
    if (codes[v][0] != grpc::StatusCode::OK) continue;
    v1::IngestFrameResponse r;
    ASSERT_TRUE(mapping->IngestFrame(Ctx().get(), frames[v][0], &r).ok());
    EXPECT_TRUE(r.result().duplicate());
    break;
  }
  stored = ReadStoredFrames(server->channel(), "reef");
  ASSERT_TRUE(stored.ok()) << stored.status();
  EXPECT_EQ(stored->frames, ok);
  EXPECT_EQ(server->Stop(), 0) << server->Log();
}

}  // namespace
}  // namespace topomap::tests
