// Two replicas (a PostgresStore, MapEngine and MapOwnership each) on one
// PostgreSQL database of the test's own: who serves a map, takeover, the
// fencing of the replica that lost it, idle release.
#include "server/map_ownership.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <atomic>
#include <functional>
#include <mutex>
#include <random>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "spdlog/sinks/null_sink.h"
#include "storage/pg_db.h"
#include "storage/pg_test_server.h"
#include "storage/postgres_store.h"

namespace topomap::server {
namespace {

using ::testing::HasSubstr;

constexpr int kDim = 16;
const MapId kMap("reef");

struct Replica {
  std::unique_ptr<storage::PostgresStore> store;
  std::unique_ptr<engine::MapEngine> engine;
  std::unique_ptr<MapOwnership> ownership;
};

class MapOwnershipTest : public ::testing::Test {
 protected:
  void SetUp() override {
    storage::testing::PgTestServer* server =
        storage::testing::PgTestServer::Shared();
    ASSERT_NE(server, nullptr);
    absl::StatusOr<std::string> uri = server->CreateDatabase();
    ASSERT_TRUE(uri.ok()) << uri.status();
    uri_ = *uri;
  }

  // `idle`: the idle release; the ttl is long unless a test expires a
  // lease by SQL.
  Replica Start(const std::string& name, absl::Duration idle = absl::Hours(1),
                absl::Duration renew = absl::Milliseconds(50),
                std::function<void(MapOwnershipOptions&)> hooks = nullptr) {
    Replica r;
    auto store = storage::PostgresStore::Open(
        {.uri = uri_, .lease_owner = MapOwnership::LeaseOwnerName(name)});
    EXPECT_TRUE(store.ok()) << store.status();
    if (!store.ok()) return r;
    r.store = *std::move(store);
    r.engine = std::make_unique<engine::MapEngine>(r.store.get());
    MapOwnershipOptions o;
    o.replica_id = name;
    o.lease_ttl = absl::Minutes(10);
    o.renew_interval = renew;
    o.idle_release = idle;
    if (hooks) hooks(o);
    EXPECT_TRUE(o.Validate().ok());
    r.ownership = std::make_unique<MapOwnership>(
        r.store.get(), r.store.get(), r.engine.get(), o,
        std::make_shared<spdlog::logger>(
            "test", std::make_shared<spdlog::sinks::null_sink_mt>()));
    r.ownership->Start();
    return r;
  }

  absl::Status Create(Replica& r) {
    return r.ownership->Create(kMap, [&] {
      return r.engine->CreateMap(
          kMap, engine::MapOptions(),
          {engine::SensorConfig::Descriptors(SensorId("sonar"), kDim, 1.0)});
    });
  }

  engine::FrameInput Frame(int64_t seq) {
    engine::FrameInput f;
    f.map = kMap;
    f.vehicle = VehicleId("auv");
    f.sequence = seq;
    f.timestamp_us = seq * 100'000;
    f.pose_prior = Pose2d{0.5 + 0.05 * seq, 1.0, 0.0};
    engine::SensorObservation obs;
    obs.sensor = SensorId("sonar");
    obs.descriptors.resize(64, kDim);
    std::uniform_int_distribution<int> byte(0, 255);
    for (int i = 0; i < obs.descriptors.size(); ++i) {
      obs.descriptors.data()[i] = static_cast<float>(byte(rng_));
    }
    f.observations.push_back(std::move(obs));
    return f;
  }

  // A frame as a call does it: Serve, ingest, Explain.
  absl::StatusOr<engine::IngestResult> Ingest(Replica& r,
                                              const engine::FrameInput& f) {
    absl::Status s = r.ownership->Serve(kMap);
    if (!s.ok()) return r.ownership->Explain(kMap, s);
    absl::StatusOr<engine::IngestResult> result = r.engine->Ingest(f);
    if (!result.ok()) return r.ownership->Explain(kMap, result.status());
    return result;
  }

  // What a replica that stopped renewing leaves (set by SQL instead of
  // waiting for the ttl).
  void Expire() {
    auto db = storage::PgDatabase::Open(uri_);
    ASSERT_TRUE(db.ok());
    ASSERT_TRUE((*db)
                    ->Exec("UPDATE map_leases SET expires_at = now() - "
                           "interval '1 second'")
                    .ok());
  }

  int64_t FramesStored() {
    auto db = storage::PgDatabase::Open(uri_);
    EXPECT_TRUE(db.ok());
    return db.ok() ? *(*db)->QueryInt("SELECT count(*) FROM frames") : -1;
  }

  // Polls (at most 20 s) until `done`; a condition, not a time, is tested.
  static bool Eventually(const std::function<bool()>& done) {
    for (int i = 0; i < 2000; ++i) {
      if (done()) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    return done();
  }

  std::string uri_;
  std::mt19937 rng_{3};
};

TEST_F(MapOwnershipTest, OneReplicaServesAMapTheOtherNamesIt) {
  Replica a = Start("a"), b = Start("b");
  ASSERT_TRUE(Create(a).ok());
  EXPECT_EQ(a.ownership->Served(), std::vector<MapId>{kMap});
  // The catalog is shared; the map is served by its lease holder only.
  EXPECT_EQ(*b.ownership->Catalog(), std::vector<MapId>{kMap});
  const absl::Status refused = b.ownership->Serve(kMap);
  EXPECT_TRUE(absl::IsUnavailable(refused)) << refused;
  EXPECT_THAT(refused.message(), HasSubstr("held by a/"));
  EXPECT_TRUE(absl::IsUnavailable(Create(b)));
  EXPECT_TRUE(b.engine->ListMaps().empty());
  // An unknown map is NotFound, and no lease is kept for it.
  EXPECT_TRUE(absl::IsNotFound(b.ownership->Serve(MapId("nowhere"))));
  EXPECT_TRUE(b.ownership->Served().empty());
  ASSERT_TRUE(Ingest(a, Frame(0)).ok());

  // A hands over at shutdown: B takes the map at once, with its frame.
  a.ownership->Stop();
  ASSERT_TRUE(b.ownership->Serve(kMap).ok());
  absl::StatusOr<engine::MapInfo> info = b.engine->Describe(kMap);
  ASSERT_TRUE(info.ok()) << info.status();
  EXPECT_EQ(info->frames, 1);
  EXPECT_TRUE(absl::IsUnavailable(a.ownership->Serve(kMap)));
}

// A stops renewing (a pause, a partition) and B takes the map over: A's
// next write is refused by the store's fencing and reported Unavailable,
// A's renewal unloads the map, and B's retry of a frame A acknowledged is
// answered as a duplicate: nothing is applied twice.
TEST_F(MapOwnershipTest, ATakeoverFencesAndUnloadsTheOldReplica) {
  Replica a = Start("a"), b = Start("b");
  ASSERT_TRUE(Create(a).ok());
  std::vector<engine::FrameInput> frames;
  for (int seq = 0; seq < 3; ++seq) {
    frames.push_back(Frame(seq));
    ASSERT_TRUE(Ingest(a, frames.back()).ok());
  }
  a.ownership->Stop();  // no renewal, as if paused; the lease is let go
  ASSERT_TRUE(b.ownership->Serve(kMap).ok());
  // A still has the map in memory, but its writes no longer commit.
  absl::StatusOr<engine::IngestResult> stale = a.engine->Ingest(Frame(3));
  EXPECT_TRUE(absl::IsFailedPrecondition(stale.status())) << stale.status();
  EXPECT_EQ(FramesStored(), 3);

  absl::StatusOr<engine::IngestResult> again = Ingest(b, frames[2]);
  ASSERT_TRUE(again.ok()) << again.status();
  EXPECT_TRUE(again->duplicate);
  ASSERT_TRUE(Ingest(b, Frame(3)).ok());
  EXPECT_EQ(FramesStored(), 4);
}

TEST_F(MapOwnershipTest, ALostLeaseUnloadsTheMapAndItsCallsRetry) {
  Replica a = Start("a"), b = Start("b");
  ASSERT_TRUE(Create(a).ok());
  ASSERT_TRUE(Ingest(a, Frame(0)).ok());
  // Expired, B takes it (A's renewal may extend it first: an expired lease
  // nobody took is still A's; then expire it again).
  ASSERT_TRUE(Eventually([&] {
    Expire();
    return b.ownership->Serve(kMap).ok();
  }));
  // A's renewal thread finds the lease taken over and unloads the map.
  EXPECT_TRUE(Eventually([&] { return a.ownership->Served().empty(); }));
  EXPECT_TRUE(a.engine->ListMaps().empty());
  const absl::StatusOr<engine::IngestResult> moved = Ingest(a, Frame(1));
  EXPECT_TRUE(absl::IsUnavailable(moved.status())) << moved.status();
  EXPECT_THAT(moved.status().message(), HasSubstr("held by b/"));
  // A NotFound of a call that raced the unload is made retryable.
  const absl::Status raced =
      a.ownership->Explain(kMap, absl::NotFoundError("no map 'reef'"));
  EXPECT_TRUE(absl::IsUnavailable(raced)) << raced;
  // Others stay what they are.
  EXPECT_TRUE(absl::IsNotFound(a.ownership->Explain(
      MapId("nowhere"), absl::NotFoundError("no map 'nowhere'"))));
  EXPECT_TRUE(absl::IsInvalidArgument(
      b.ownership->Explain(kMap, absl::InvalidArgumentError("bad frame"))));
}

// A fenced write found by a call before the renewal thread noticed (it
// renews every 5 minutes here) is Unavailable too, and unloads the map.
TEST_F(MapOwnershipTest, AFencedWriteIsUnavailable) {
  Replica a = Start("a", absl::Hours(1), absl::Minutes(5)), b = Start("b");
  ASSERT_TRUE(Create(a).ok());
  Expire();
  ASSERT_TRUE(b.ownership->Serve(kMap).ok());
  EXPECT_EQ(a.ownership->Served(), std::vector<MapId>{kMap});
  const absl::StatusOr<engine::IngestResult> fenced = Ingest(a, Frame(0));
  EXPECT_TRUE(absl::IsUnavailable(fenced.status())) << fenced.status();
  EXPECT_TRUE(a.ownership->Served().empty());
  EXPECT_EQ(FramesStored(), 0);
  // B holds it: a FailedPrecondition of its own (a reused sequence, say)
  // stays what it is, and B keeps the map.
  const absl::Status own = b.ownership->Explain(
      kMap, absl::FailedPreconditionError("a reused sequence"));
  EXPECT_TRUE(absl::IsFailedPrecondition(own)) << own;
  EXPECT_EQ(b.ownership->Served(), std::vector<MapId>{kMap});
}

TEST_F(MapOwnershipTest, AnIdleMapIsReleased) {
  Replica a = Start("a", absl::Milliseconds(200)), b = Start("b");
  ASSERT_TRUE(Create(a).ok());
  ASSERT_TRUE(Ingest(a, Frame(0)).ok());
  EXPECT_TRUE(Eventually([&] { return a.ownership->Served().empty(); }));
  // Released, not only expired: B takes it without waiting for the ttl
  // (10 minutes), once A's release (just after it stopped serving) is in.
  ASSERT_TRUE(Eventually([&] { return b.ownership->Serve(kMap).ok(); }));
  absl::StatusOr<engine::MapInfo> info = b.engine->Describe(kMap);
  ASSERT_TRUE(info.ok()) << info.status();
  EXPECT_EQ(info->frames, 1);
}

// Issue 18: a watched map is in use, so it is not released when idle;
// once nobody watches it, it is, and the watchers' hook hears why; a lost
// lease is reported the same way.
TEST_F(MapOwnershipTest, AWatchedMapStaysAndADroppedOneIsReported) {
  std::atomic<bool> watched{true};
  std::mutex mu;
  std::vector<std::string> dropped;  // guarded by mu
  auto hooks = [&](MapOwnershipOptions& o) {
    o.in_use = [&](const MapId& map) { return map == kMap && watched.load(); };
    o.on_dropped = [&](const MapId& map, const std::string& why) {
      std::lock_guard lock(mu);
      dropped.push_back(absl::StrCat(map.value(), ": ", why));
    };
  };
  auto reports = [&] {
    std::lock_guard lock(mu);
    return dropped;
  };
  Replica a =
      Start("a", absl::Milliseconds(100), absl::Milliseconds(20), hooks);
  ASSERT_TRUE(Create(a).ok());
  ASSERT_TRUE(Ingest(a, Frame(0)).ok());
  // Twenty idle periods with a watcher: still served, nothing reported.
  std::this_thread::sleep_for(std::chrono::seconds(2));
  EXPECT_EQ(a.ownership->Served(), std::vector<MapId>{kMap});
  EXPECT_TRUE(reports().empty());
  // Nobody watches: released as idle, and said so.
  watched = false;
  ASSERT_TRUE(Eventually([&] { return a.ownership->Served().empty(); }));
  ASSERT_TRUE(Eventually([&] { return !reports().empty(); }));
  EXPECT_EQ(reports(), std::vector<std::string>{"reef: idle"});

  // Served again, watched, and its lease taken by B: reported with the
  // renewal's failure.
  watched = true;
  Replica b = Start("b");
  ASSERT_TRUE(Ingest(a, Frame(1)).ok());
  ASSERT_TRUE(Eventually([&] {
    Expire();
    return b.ownership->Serve(kMap).ok();
  }));
  ASSERT_TRUE(Eventually([&] { return reports().size() == 2; }));
  EXPECT_THAT(reports()[1], HasSubstr("reef: the lease did not renew"));
  // Deleting a map is not a drop: the watchers get the deletion instead.
  ASSERT_TRUE(b.engine->DeleteMap(kMap).ok());
  b.ownership->Deleted(kMap);
  EXPECT_EQ(reports().size(), 2u);
}

}  // namespace
}  // namespace topomap::server
