// Map leases with fencing tokens (issue 18 item 2): two stores, as two
// replicas would be, on one PostgreSQL database of the test's own.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "absl/strings/str_cat.h"
#include "absl/time/time.h"
#include "storage/pg_db.h"
#include "storage/pg_test_server.h"
#include "storage/postgres_store.h"
#include "storage/test_frames.h"

namespace topomap::storage {
namespace {

using testing::MakeFrame;
using testing::TestFrame;

const MapId kMap("reef");
constexpr absl::Duration kTtl = absl::Minutes(10);

class PostgresLeaseTest : public ::testing::Test {
 protected:
  void SetUp() override {
    testing::PgTestServer* server = testing::PgTestServer::Shared();
    ASSERT_NE(server, nullptr);
    absl::StatusOr<std::string> uri = server->CreateDatabase();
    ASSERT_TRUE(uri.ok()) << uri.status();
    uri_ = *uri;
    a_ = Open("replica-a");
    b_ = Open("replica-b");
    ASSERT_NE(a_, nullptr);
    ASSERT_NE(b_, nullptr);
  }

  std::unique_ptr<PostgresStore> Open(const std::string& owner) {
    auto store = PostgresStore::Open({.uri = uri_, .lease_owner = owner});
    EXPECT_TRUE(store.ok()) << store.status();
    return store.ok() ? *std::move(store) : nullptr;
  }

  // What a replica that stopped renewing leaves: the lease's time is up
  // (set by SQL instead of waiting for it).
  void Expire(const MapId& map) {
    auto db = PgDatabase::Open(uri_);
    ASSERT_TRUE(db.ok());
    ASSERT_TRUE((*db)
                    ->Exec(absl::StrCat("UPDATE map_leases SET expires_at = "
                                        "now() - interval '1 second' WHERE "
                                        "map = '",
                                        map.value(), "'"))
                    .ok());
  }

  int64_t Frames() {
    auto db = PgDatabase::Open(uri_);
    EXPECT_TRUE(db.ok());
    return db.ok() ? *(*db)->QueryInt("SELECT count(*) FROM frames") : -1;
  }

  absl::StatusOr<int64_t> Commit(PostgresStore& store, int64_t sequence) {
    TestFrame f = MakeFrame(kMap, VehicleId("auv"), sequence, 10);
    return store.CommitFrame(kMap, f.frame, f.perceptions, f.result);
  }

  std::string uri_;
  std::unique_ptr<PostgresStore> a_, b_;
};

TEST_F(PostgresLeaseTest, WritesNeedTheLease) {
  EXPECT_TRUE(absl::IsFailedPrecondition(a_->CreateMap(kMap, {})));
  ASSERT_TRUE(b_->AcquireLease(kMap, kTtl).ok());
  ASSERT_TRUE(b_->CreateMap(kMap, {}).ok());
  EXPECT_TRUE(absl::IsFailedPrecondition(Commit(*a_, 0).status()));
  EXPECT_TRUE(absl::IsFailedPrecondition(a_->DeleteMap(kMap)));
  EXPECT_EQ(Frames(), 0);
  // Reads need none.
  EXPECT_EQ(*a_->ListMaps(), std::vector<MapId>{kMap});
  EXPECT_TRUE(a_->LoadMap(kMap).ok());
  // Without a lease_owner leases are not used.
  auto plain = PostgresStore::Open({.uri = uri_});
  ASSERT_TRUE(plain.ok());
  EXPECT_TRUE(
      absl::IsFailedPrecondition((*plain)->AcquireLease(kMap, kTtl).status()));
  EXPECT_TRUE(Commit(**plain, 0).ok());
}

TEST_F(PostgresLeaseTest, ATakeoverFencesTheOldOwner) {
  absl::StatusOr<int64_t> first = a_->AcquireLease(kMap, kTtl);
  ASSERT_TRUE(first.ok()) << first.status();
  EXPECT_EQ(*first, 1);
  // Held and unexpired: nobody else gets it, and the refusal names the
  // holder (a replica's client is told who serves the map).
  const absl::Status refused = b_->AcquireLease(kMap, kTtl).status();
  EXPECT_TRUE(absl::IsFailedPrecondition(refused)) << refused;
  EXPECT_THAT(refused.message(), ::testing::HasSubstr(absl::StrCat(
                                     "held by ", a_->options().lease_owner)));
  ASSERT_TRUE(a_->CreateMap(kMap, {}).ok());
  ASSERT_TRUE(Commit(*a_, 0).ok());
  ASSERT_TRUE(a_->RenewLease(kMap, kTtl).ok());

  // A stops renewing (a pause, a partition); B takes the map over.
  Expire(kMap);
  absl::StatusOr<int64_t> second = b_->AcquireLease(kMap, kTtl);
  ASSERT_TRUE(second.ok()) << second.status();
  EXPECT_EQ(*second, 2);
  // A has not noticed, but its writes are refused and store nothing.
  absl::StatusOr<int64_t> late = Commit(*a_, 1);
  EXPECT_TRUE(absl::IsFailedPrecondition(late.status())) << late.status();
  EXPECT_NE(late.status().message().find("taken over"), absl::string_view::npos)
      << late.status();
  engine::MapSnapshot snapshot;
  snapshot.id = kMap;
  EXPECT_TRUE(absl::IsFailedPrecondition(a_->WriteCheckpoint(snapshot, 1)));
  EXPECT_EQ(Frames(), 1);
  EXPECT_TRUE(absl::IsFailedPrecondition(a_->RenewLease(kMap, kTtl)));
  // The new owner writes on from the stored log.
  ASSERT_TRUE(Commit(*b_, 1).ok());
  EXPECT_EQ(Frames(), 2);
  ASSERT_TRUE(b_->RenewLease(kMap, kTtl).ok());

  // Released, the lease goes to whoever asks, with a higher token again.
  ASSERT_TRUE(b_->ReleaseLease(kMap).ok());
  EXPECT_TRUE(absl::IsFailedPrecondition(Commit(*b_, 2).status()));
  absl::StatusOr<int64_t> third = a_->AcquireLease(kMap, kTtl);
  ASSERT_TRUE(third.ok()) << third.status();
  EXPECT_EQ(*third, 3);
  EXPECT_TRUE(Commit(*a_, 2).ok());
  EXPECT_EQ(Frames(), 3);
}

// A store that acquires its own unexpired lease again gets a new token:
// a restarted replica with the same name fences its previous incarnation.
TEST_F(PostgresLeaseTest, ReacquiringGivesANewToken) {
  ASSERT_EQ(*a_->AcquireLease(kMap, kTtl), 1);
  ASSERT_TRUE(a_->CreateMap(kMap, {}).ok());
  std::unique_ptr<PostgresStore> again = Open("replica-a");
  ASSERT_NE(again, nullptr);
  ASSERT_EQ(*again->AcquireLease(kMap, kTtl), 2);
  EXPECT_TRUE(absl::IsFailedPrecondition(Commit(*a_, 0).status()));
  EXPECT_TRUE(Commit(*again, 0).ok());
}

}  // namespace
}  // namespace topomap::storage
