// IngestStream (TopomapClient::OpenIngestStream) against a real topomapd
// (tests/server_process.h): acks in order, a frame's own error, cancel, and
// a server killed with SIGKILL and restarted in the middle of a stream.
#include "client/ingest_stream.h"

#include <gtest/gtest.h>
#include <signal.h>
#include <stdlib.h>

#include <filesystem>

#include "absl/strings/str_cat.h"
#include "client/topomap_client.h"
#include "tests/server_process.h"
#include "tests/test_scene.h"

namespace topomap::client {
namespace {

using tests::ServerProcess;
using tests::TestScene;

// Camera frame `i` of vehicle auv1: the strip 6 cm a frame along +x.
v1::Frame StripFrame(int i) {
  v1::Frame f;
  f.set_vehicle_id("auv1");
  f.set_sequence(i);
  f.set_timestamp_us(1000000 + 100000 * i);
  *f.add_observations() =
      TestScene::Get().CameraObservation(Pose2d{1.5 + 0.06 * i, 1.5, 0.0});
  return f;
}

std::unique_ptr<TopomapClient> ClientOf(const std::string& address) {
  ClientOptions o;
  o.server = address;
  auto c = TopomapClient::Create(o);
  EXPECT_TRUE(c.ok()) << c.status();
  return c.ok() ? *std::move(c) : nullptr;
}

TEST(IngestStreamTest, AcksInOrderAndAFramesOwnErrorGoesOn) {
  auto server = ServerProcess::Start();
  ASSERT_TRUE(server.ok()) << server.status();
  auto client = ClientOf((*server)->address());
  ASSERT_TRUE(client->CreateMap(TestScene::NewMap("reef")).ok());

  std::vector<FrameAck> acks;
  IngestStreamOptions o;
  o.window = 4;
  auto stream = client->OpenIngestStream(
      "reef", o, [&](const FrameAck& a) { acks.push_back(a); });
  ASSERT_TRUE(stream.ok()) << stream.status();
  constexpr int kFrames = 12;
  for (int i = 0; i < kFrames; ++i) {
    v1::Frame f = StripFrame(i);
    if (i == 5) f.clear_observations();  // refused on its own
    ASSERT_TRUE((*stream)->Write(std::move(f)).ok());
  }
  IngestStreamSummary summary;
  ASSERT_TRUE((*stream)->Finish(&summary).ok());
  ASSERT_EQ(acks.size(), static_cast<size_t>(kFrames));
  for (int i = 0; i < kFrames; ++i) {
    EXPECT_EQ(acks[i].sequence, i);
    if (i == 5) {
      EXPECT_EQ(acks[i].status.code(), absl::StatusCode::kInvalidArgument)
          << acks[i].status;
      continue;
    }
    ASSERT_TRUE(acks[i].status.ok()) << i << ": " << acks[i].status;
    EXPECT_EQ(acks[i].result.sequence(), i);
    EXPECT_FALSE(acks[i].result.duplicate());
  }
  EXPECT_EQ(summary.acknowledged, kFrames);
  EXPECT_EQ(summary.errors, 1);
  EXPECT_EQ(summary.reconnects, 0);
  EXPECT_TRUE(summary.unacknowledged.empty());
  auto d = client->DescribeMap("reef");
  ASSERT_TRUE(d.ok());
  EXPECT_EQ(d->frames(), kFrames - 1);

  // Bad options are refused up front; a cancelled stream says so.
  EXPECT_EQ(
      client
          ->OpenIngestStream("reef", IngestStreamOptions{.window = 0}, nullptr)
          .status()
          .code(),
      absl::StatusCode::kInvalidArgument);
  auto cancelled = client->OpenIngestStream("reef", {}, nullptr);
  ASSERT_TRUE(cancelled.ok());
  (*cancelled)->Cancel();
  EXPECT_EQ((*cancelled)->Write(StripFrame(kFrames)).code(),
            absl::StatusCode::kCancelled);
  EXPECT_EQ((*cancelled)->Finish().code(), absl::StatusCode::kCancelled);
}

// The server dies (SIGKILL) with frames in flight and comes back on the
// same port and database: the stream reopens, resends what was not
// acknowledged, and every frame ends up acknowledged once and stored once.
TEST(IngestStreamTest, ServerKilledMidStreamLosesNothing) {
  std::string dir =
      (std::filesystem::temp_directory_path() / "ingest-stream-XXXXXX")
          .string();
  ASSERT_NE(mkdtemp(dir.data()), nullptr);
  ServerProcess::Options so;
  so.dir = dir;
  so.default_args = false;
  so.port = tests::FreePort();
  so.args = {"--listen",    absl::StrCat("127.0.0.1:", so.port),
             "--db",        dir + "/topomap.db",
             "--log-level", "info"};
  auto first = ServerProcess::Start(so);
  ASSERT_TRUE(first.ok()) << first.status();
  std::unique_ptr<ServerProcess> server = *std::move(first);
  auto client = ClientOf(server->address());
  ASSERT_TRUE(client->CreateMap(TestScene::NewMap("reef")).ok());

  constexpr int kFrames = 16;
  constexpr int kKillAfter = 5;  // acks before the kill
  std::vector<FrameAck> acks;
  bool restarted = false;
  IngestStreamOptions o;
  o.window = 4;
  o.initial_backoff = std::chrono::milliseconds(50);
  auto stream = client->OpenIngestStream("reef", o, [&](const FrameAck& a) {
    acks.push_back(a);
    if (acks.size() != kKillAfter) return;
    // Frames after this one are in flight (or queued) right now.
    kill(server->pid(), SIGKILL);
    server.reset();  // reaps it
    auto again = ServerProcess::Start(so);
    ASSERT_TRUE(again.ok()) << again.status();
    server = *std::move(again);
    restarted = true;
  });
  ASSERT_TRUE(stream.ok()) << stream.status();
  for (int i = 0; i < kFrames; ++i) {
    ASSERT_TRUE((*stream)->Write(StripFrame(i)).ok()) << i;
  }
  IngestStreamSummary summary;
  const absl::Status finished = (*stream)->Finish(&summary);
  ASSERT_TRUE(finished.ok()) << finished << "\n" << server->Log();
  ASSERT_TRUE(restarted);
  EXPECT_GE(summary.reconnects, 1);
  EXPECT_TRUE(summary.unacknowledged.empty());
  // One ack per frame, in order, all OK (some may be duplicates: committed
  // before the kill, acknowledged after it).
  ASSERT_EQ(acks.size(), static_cast<size_t>(kFrames));
  for (int i = 0; i < kFrames; ++i) {
    EXPECT_EQ(acks[i].sequence, i);
    EXPECT_TRUE(acks[i].status.ok()) << i << ": " << acks[i].status;
  }
  for (int i = 0; i < kKillAfter; ++i) EXPECT_FALSE(acks[i].result.duplicate());

  // Stored exactly once: the frame count and the trajectory agree.
  auto d = client->DescribeMap("reef");
  ASSERT_TRUE(d.ok()) << d.status();
  EXPECT_EQ(d->frames(), kFrames);
  ASSERT_EQ(d->vehicles_size(), 1);
  EXPECT_EQ(d->vehicles(0).frames(), kFrames);
  EXPECT_EQ(d->vehicles(0).last_sequence(), kFrames - 1);
  auto g = client->GetMapGraph("reef");
  ASSERT_TRUE(g.ok()) << g.status();
  ASSERT_EQ(g->vehicles.size(), 1u);
  ASSERT_EQ(g->vehicles[0].trajectory_size(), kFrames);
  for (int i = 0; i < kFrames; ++i) {
    EXPECT_EQ(g->vehicles[0].trajectory(i).sequence(), i);
    EXPECT_EQ(g->vehicles[0].trajectory(i).timestamp_us(),
              1000000 + 100000 * i);
  }
  // The capture times also come back from the checkpoint a clean stop
  // writes (the frame log's history rather than a replay).
  ASSERT_EQ(server->Stop(), 0) << server->Log();
  auto third = ServerProcess::Start(so);
  ASSERT_TRUE(third.ok()) << third.status();
  server = *std::move(third);
  g = client->GetMapGraph("reef");
  ASSERT_TRUE(g.ok()) << g.status();
  ASSERT_EQ(g->vehicles.size(), 1u);
  ASSERT_EQ(g->vehicles[0].trajectory_size(), kFrames);
  for (int i = 0; i < kFrames; ++i) {
    EXPECT_EQ(g->vehicles[0].trajectory(i).timestamp_us(),
              1000000 + 100000 * i);
  }
  server.reset();
  std::error_code ec;
  std::filesystem::remove_all(dir, ec);
}

}  // namespace
}  // namespace topomap::client
