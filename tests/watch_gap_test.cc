// Issue 14 item 4: a watcher that does not read must not grow the server,
// and one that asked for it (WatchMapRequest.resync_on_gap) is told where
// it lost changes and keeps watching instead of being cut off. Two
// watchers hold their streams without reading while a vehicle ingests far
// more changes than their queues (--watch-queue 16) and their connection's
// flow-control window hold, then the map is deleted, then they read. The
// plain one gets what fitted and RESOURCE_EXHAUSTED; the resyncing one
// gets what fitted, a gap marker, the changes queued after it and the
// map_deleted notice, and its stream ends OK.
#include <gtest/gtest.h>

#include <iostream>
#include <random>
#include <string>
#include <thread>

#include "tests/server_process.h"
#include "tests/test_scene.h"

namespace topomap::tests {
namespace {

constexpr int kFrames = 1000;

// Long ids make every change ~300 bytes, so kFrames of them are far more
// than a 64 KiB window.
const std::string kMap(120, 'm');
const std::string kVehicle(120, 'v');

// A channel of its own whose receive window does not grow (no BDP
// probing), so an unread stream stops the server's writes after ~64 KiB.
// `n` tells the channels apart, so each has its own connection and window.
std::shared_ptr<grpc::Channel> SmallWindowChannel(const ServerProcess& s,
                                                  int n) {
  grpc::ChannelArguments args;
  args.SetInt(GRPC_ARG_HTTP2_BDP_PROBE, 0);
  args.SetInt("topomap.test.channel", n);
  return grpc::CreateCustomChannel(s.address(),
                                   grpc::InsecureChannelCredentials(), args);
}

TEST(WatchGapTest, ASlowWatcherGetsAGapMarkerAndKeepsWatching) {
  auto started = ServerProcess::Start("", {"--watch-queue", "16"});
  ASSERT_TRUE(started.ok()) << started.status();
  std::unique_ptr<ServerProcess> server = *std::move(started);
  auto maps = v1::MapService::NewStub(server->channel());
  v1::CreateMapResponse created;
  ASSERT_TRUE(
      maps->CreateMap(Ctx().get(), TestScene::NewMap(kMap), &created).ok());

  auto resync_inspect =
      v1::InspectionService::NewStub(SmallWindowChannel(*server, 1));
  auto plain_inspect =
      v1::InspectionService::NewStub(SmallWindowChannel(*server, 2));
  v1::WatchMapRequest w;
  w.set_map_id(kMap);
  auto plain_ctx = Ctx();
  auto plain = plain_inspect->WatchMap(plain_ctx.get(), w);
  w.set_resync_on_gap(true);
  auto resync_ctx = Ctx();
  auto resync = resync_inspect->WatchMap(resync_ctx.get(), w);
  plain->WaitForInitialMetadata();  // both subscribed from here on
  resync->WaitForInitialMetadata();

  auto mapping = v1::MappingService::NewStub(server->channel());
  std::mt19937 rng(3);
  ASSERT_EQ(StreamSonarFrames(*mapping, kMap, kVehicle, 0, kFrames, rng),
            absl::OkStatus());

  // Every change was published before its ack. Deleting the map is the
  // fence: its notice is queued even behind a full queue, so it is the
  // last thing each watcher can get.
  v1::DeleteMapRequest del;
  del.set_map_id(kMap);
  v1::DeleteMapResponse deleted;
  ASSERT_TRUE(maps->DeleteMap(Ctx().get(), del, &deleted).ok());

  v1::MapChange c;
  int before_gap = 0, gaps = 0, after_gap = 0;
  int64_t last = -1;
  bool map_deleted = false;
  while (resync->Read(&c)) {
    ASSERT_FALSE(map_deleted) << "a change after the map_deleted notice";
    EXPECT_EQ(c.map_id(), kMap);
    if (c.map_deleted()) {
      map_deleted = true;
    } else if (c.gap()) {
      EXPECT_EQ(c.vehicle_id(), "");
      ++gaps;
      after_gap = 0;
    } else {
      EXPECT_GT(c.sequence(), last);  // in commit order, gaps aside
      last = c.sequence();
      (gaps == 0 ? before_gap : after_gap)++;
    }
  }
  grpc::Status s = resync->Finish();
  EXPECT_TRUE(s.ok()) << s.error_message();  // not cut off
  EXPECT_TRUE(map_deleted);
  EXPECT_GE(gaps, 1);
  EXPECT_LE(after_gap, 16);  // what its queue held after the last drop
  EXPECT_LT(before_gap, kFrames / 2);  // the window let only some through
  std::cout << before_gap << " changes before the first gap, " << gaps
            << " gap(s), " << after_gap << " after the last\n";

  // The plain watcher: what it had in flight, then the overflow.
  int plain_changes = 0;
  while (plain->Read(&c)) {
    EXPECT_FALSE(c.gap());
    EXPECT_FALSE(c.map_deleted());
    ++plain_changes;
  }
  s = plain->Finish();
  EXPECT_EQ(s.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED)
      << s.error_message();
  EXPECT_LT(plain_changes, kFrames);

  EXPECT_EQ(server->Stop(), 0);
}

}  // namespace
}  // namespace topomap::tests
