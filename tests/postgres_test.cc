// topomapd on PostgreSQL (--db postgresql://..., issue 18): a PostgreSQL
// server of the test's own on loopback, the real topomapd and the real
// stubs. Maps survive a clean restart with the same answers, and every
// acknowledged frame survives a SIGKILL of topomapd.
#include <gtest/gtest.h>
#include <signal.h>

#include <string>
#include <vector>

#include "grpc/health/v1/health.grpc.pb.h"
#include "storage/pg_db.h"
#include "storage/pg_test_server.h"
#include "tests/server_process.h"
#include "tests/test_scene.h"

namespace topomap::tests {
namespace {

absl::StatusOr<std::unique_ptr<ServerProcess>> StartOn(const std::string& uri) {
  ServerProcess::Options o;
  o.default_args = false;
  o.args = {"--listen", "127.0.0.1:0",     "--db", uri, "--log-level",
            "info",     "--drain-seconds", "10"};
  return ServerProcess::Start(o);
}

// Creates the map "reef" of TestScene.
::testing::AssertionResult CreateReef(ServerProcess& server) {
  auto maps = v1::MapService::NewStub(server.channel());
  v1::CreateMapResponse created;
  const grpc::Status s =
      maps->CreateMap(Ctx().get(), TestScene::NewMap("reef"), &created);
  if (s.ok()) return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure() << s.error_message();
}

v1::MapDescription Describe(ServerProcess& server) {
  auto maps = v1::MapService::NewStub(server.channel());
  v1::DescribeMapRequest d;
  d.set_map_id("reef");
  v1::MapDescription desc;
  const grpc::Status s = maps->DescribeMap(Ctx().get(), d, &desc);
  EXPECT_TRUE(s.ok()) << s.error_message();
  return desc;
}

v1::LocalizeResponse Where(ServerProcess& server) {
  auto nav = v1::NavigationService::NewStub(server.channel());
  v1::LocalizeRequest loc;
  loc.set_map_id("reef");
  *loc.add_observations() =
      TestScene::Get().CameraObservation(Pose2d{1.7, 1.51, 0.0});
  v1::LocalizeResponse where;
  const grpc::Status s = nav->Localize(Ctx().get(), loc, &where);
  EXPECT_TRUE(s.ok()) << s.error_message();
  return where;
}

// The acknowledged frames of `vehicle`: ingests `count` frames from
// `first` on and returns how many were acknowledged.
int Ingest(ServerProcess& server, const std::string& vehicle, int first,
           int count) {
  auto mapping = v1::MappingService::NewStub(server.channel());
  int acked = 0;
  for (int i = first; i < first + count; ++i) {
    v1::IngestFrameResponse r;
    const grpc::Status s = mapping->IngestFrame(
        Ctx().get(),
        TestScene::Get().ImageFrame("reef", vehicle, i,
                                    Pose2d{1.5 + 0.06 * (i % 10), 1.5, 0.0}),
        &r);
    EXPECT_TRUE(s.ok()) << s.error_message();
    if (s.ok()) ++acked;
  }
  return acked;
}

TEST(PostgresTest, MapsSurviveARestartAndAKill) {
  storage::testing::PgTestServer* pg = storage::testing::PgTestServer::Shared();
  ASSERT_NE(pg, nullptr);
  absl::StatusOr<std::string> uri = pg->CreateDatabase();
  ASSERT_TRUE(uri.ok()) << uri.status();

  v1::MapDescription before;
  v1::LocalizeResponse where_before;
  {
    auto s = StartOn(*uri);
    ASSERT_TRUE(s.ok()) << s.status();
    ASSERT_TRUE(CreateReef(**s));
    ASSERT_EQ(Ingest(**s, "auv1", 0, 10), 10);
    before = Describe(**s);
    where_before = Where(**s);
    EXPECT_EQ((*s)->Stop(), 0) << (*s)->Log();
  }
  EXPECT_EQ(before.frames(), 10);
  {
    auto s = StartOn(*uri);
    ASSERT_TRUE(s.ok()) << s.status();
    const v1::MapDescription after = Describe(**s);
    EXPECT_EQ(after.frames(), before.frames());
    EXPECT_EQ(after.nodes(), before.nodes());
    EXPECT_EQ(after.places(), before.places());
    EXPECT_EQ(after.place_edges(), before.place_edges());
    const v1::LocalizeResponse where = Where(**s);
    EXPECT_DOUBLE_EQ(where.pose().x(), where_before.pose().x());
    EXPECT_DOUBLE_EQ(where.pose().y(), where_before.pose().y());
    EXPECT_EQ(where.supporting_matches(), where_before.supporting_matches());
    // More frames, then SIGKILL: no clean shutdown, no final checkpoint.
    ASSERT_EQ(Ingest(**s, "auv2", 0, 8), 8);
    ASSERT_EQ(::kill((*s)->pid(), SIGKILL), 0);
  }
  auto s = StartOn(*uri);
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_EQ(Describe(**s).frames(), before.frames() + 8);
  // A retry of an acknowledged frame is a duplicate, not a new frame.
  ASSERT_EQ(Ingest(**s, "auv2", 7, 1), 1);
  EXPECT_EQ(Describe(**s).frames(), before.frames() + 8);
  EXPECT_EQ((*s)->Stop(), 0) << (*s)->Log();
}

// Issue 18: PostgreSQL dropped topomapd's connection (a database restart,
// a failover, an idle timeout; here pg_terminate_backend on every one of
// its connections). The call that finds it broken is UNAVAILABLE, the
// client resends, and the next call reconnects: every frame is
// acknowledged and stored once, health is SERVING again, and no restart
// of topomapd was needed.
TEST(PostgresTest, ADroppedConnectionIsReopenedWithoutARestart) {
  storage::testing::PgTestServer* pg = storage::testing::PgTestServer::Shared();
  ASSERT_NE(pg, nullptr);
  absl::StatusOr<std::string> uri = pg->CreateDatabase();
  ASSERT_TRUE(uri.ok()) << uri.status();
  auto s = StartOn(*uri);
  ASSERT_TRUE(s.ok()) << s.status();
  ASSERT_TRUE(CreateReef(**s));
  ASSERT_EQ(Ingest(**s, "auv1", 0, 4), 4);

  auto db = storage::PgDatabase::Open(*uri);
  ASSERT_TRUE(db.ok()) << db.status();
  const absl::StatusOr<int64_t> dropped = (*db)->QueryInt(
      "SELECT count(pg_terminate_backend(pid)) FROM pg_stat_activity "
      "WHERE datname = current_database() AND pid <> pg_backend_pid()");
  ASSERT_TRUE(dropped.ok()) << dropped.status();
  EXPECT_GE(*dropped, 1);

  auto mapping = v1::MappingService::NewStub((*s)->channel());
  int unavailable = 0;
  for (int i = 4; i < 10; ++i) {
    const v1::IngestFrameRequest f = TestScene::Get().ImageFrame(
        "reef", "auv1", i, Pose2d{1.5 + 0.06 * (i % 10), 1.5, 0.0});
    grpc::Status st;
    for (int attempt = 0; attempt < 5; ++attempt) {
      v1::IngestFrameResponse r;
      st = mapping->IngestFrame(Ctx().get(), f, &r);
      if (st.error_code() != grpc::StatusCode::UNAVAILABLE) break;
      ++unavailable;
    }
    ASSERT_TRUE(st.ok()) << "frame " << i << ": " << st.error_message();
  }
  EXPECT_LE(unavailable, 2);  // the call that found it broken, at most
  EXPECT_EQ(Describe(**s).frames(), 10);
  EXPECT_TRUE(WaitForHealth((*s)->channel(),
                            grpc::health::v1::HealthCheckResponse::SERVING));
  EXPECT_EQ(*(*db)->QueryInt("SELECT count(*) FROM frames"), 10);
  EXPECT_EQ((*s)->Stop(), 0) << (*s)->Log();
}

}  // namespace
}  // namespace topomap::tests
