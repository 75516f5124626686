#include "storage/pg_db.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <memory>
#include <string>

#include "absl/strings/str_cat.h"
#include "storage/pg_test_server.h"

namespace topomap::storage {
namespace {

// A database of its own on the test's PostgreSQL server, and its URI.
struct FreshDb {
  std::string uri;
  std::unique_ptr<PgDatabase> db;
};
FreshDb OpenFresh() {
  testing::PgTestServer* server = testing::PgTestServer::Shared();
  EXPECT_NE(server, nullptr);
  if (server == nullptr) return {};
  absl::StatusOr<std::string> uri = server->CreateDatabase();
  EXPECT_TRUE(uri.ok()) << uri.status();
  if (!uri.ok()) return {};
  absl::StatusOr<std::unique_ptr<PgDatabase>> db = PgDatabase::Open(*uri);
  EXPECT_TRUE(db.ok()) << db.status();
  if (!db.ok()) return {};
  return {*uri, *std::move(db)};
}

TEST(PgDbTest, TranslatesSqliteParametersAndConflicts) {
  EXPECT_EQ(TranslateSql("SELECT a FROM t WHERE x = ? AND y = ?"),
            "SELECT a FROM t WHERE x = $1 AND y = $2");
  EXPECT_EQ(TranslateSql("DELETE FROM v WHERE map = ?1 AND p IN (SELECT id "
                         "FROM w WHERE map = ?1)"),
            "DELETE FROM v WHERE map = $1 AND p IN (SELECT id FROM w WHERE "
            "map = $1)");
  EXPECT_EQ(TranslateSql("INSERT OR IGNORE INTO place_views(map, place) "
                         "VALUES(?,?)"),
            "INSERT INTO place_views(map, place) VALUES($1,$2) ON CONFLICT DO "
            "NOTHING");
  EXPECT_EQ(TranslateSql("INSERT OR REPLACE INTO checkpoints(map, frames, "
                         "written_at) VALUES(?,?,?)"),
            "INSERT INTO checkpoints(map, frames, written_at) VALUES($1,$2,$3) "
            "ON CONFLICT (map) DO UPDATE SET frames = excluded.frames, "
            "written_at = excluded.written_at");
}

bool SameBits(double a, double b) { return std::memcmp(&a, &b, 8) == 0; }

// Values go over the wire as text: every double must come back bit for bit
// (-0, NaN, infinities, the smallest denormal, the largest finite), every
// int64 and every byte of a blob.
TEST(PgDbTest, ValuesRoundTripBitForBit) {
  FreshDb fresh = OpenFresh();
  ASSERT_NE(fresh.db, nullptr);
  std::unique_ptr<PgDatabase>* db = &fresh.db;
  ASSERT_TRUE(
      (*db)->Exec("CREATE TABLE v(d float8, i bigint, b bytea, t text)").ok());
  const double doubles[] = {-0.0,
                            0.1,
                            1.0 / 3.0,
                            std::numeric_limits<double>::denorm_min(),
                            std::numeric_limits<double>::max(),
                            -std::numeric_limits<double>::infinity(),
                            std::numeric_limits<double>::infinity(),
                            std::numeric_limits<double>::quiet_NaN()};
  const int64_t ints[] = {std::numeric_limits<int64_t>::min(), -1, 0,
                          std::numeric_limits<int64_t>::max()};
  std::vector<uint8_t> blob(70000);
  for (size_t i = 0; i < blob.size(); ++i) blob[i] = (i * 131) & 255;
  for (double d : doubles) {
    for (int64_t i : ints) {
      ASSERT_TRUE((*db)->Exec("DELETE FROM v").ok());
      {
        auto s = (*db)->Cached("INSERT INTO v VALUES(?, ?, ?, ?)");
        ASSERT_TRUE(s.ok()) << s.status();
        (*s)->Bind(1, d).Bind(2, i).BindBlob(3, blob).Bind(4, "it's \"x\"");
        ASSERT_TRUE((*s)->Run().ok());
      }
      auto s = (*db)->Cached("SELECT d, i, b, t FROM v");
      ASSERT_TRUE(s.ok());
      ASSERT_TRUE(*(*s)->Step());
      if (std::isnan(d)) {
        EXPECT_TRUE(std::isnan((*s)->ColumnDouble(0)));
      } else {
        EXPECT_TRUE(SameBits((*s)->ColumnDouble(0), d)) << d;
      }
      EXPECT_EQ((*s)->ColumnInt(1), i);
      const absl::Span<const uint8_t> got = (*s)->ColumnBlob(2);
      EXPECT_EQ(std::vector<uint8_t>(got.begin(), got.end()), blob);
      EXPECT_EQ((*s)->ColumnText(3), "it's \"x\"");
      EXPECT_FALSE(*(*s)->Step());
    }
  }
}

TEST(PgDbTest, ErrorsAreMapped) {
  FreshDb fresh = OpenFresh();
  ASSERT_NE(fresh.db, nullptr);
  std::unique_ptr<PgDatabase>* db = &fresh.db;
  ASSERT_TRUE((*db)
                  ->Exec("CREATE TABLE p(id bigint PRIMARY KEY); "
                         "CREATE TABLE c(id bigint REFERENCES p(id))")
                  .ok());
  ASSERT_TRUE((*db)->Exec("INSERT INTO p VALUES(1)").ok());
  EXPECT_TRUE(absl::IsAlreadyExists((*db)->Exec("INSERT INTO p VALUES(1)")));
  EXPECT_TRUE(
      absl::IsFailedPrecondition((*db)->Exec("INSERT INTO c VALUES(2)")));
  // A failed statement inside a transaction rolls all of it back.
  {
    auto txn = PgTransaction::Begin(**db);
    ASSERT_TRUE(txn.ok());
    ASSERT_TRUE((*db)->Exec("INSERT INTO p VALUES(2)").ok());
    EXPECT_FALSE((*db)->Exec("INSERT INTO p VALUES(1)").ok());
  }
  EXPECT_EQ(*(*db)->QueryInt("SELECT count(*) FROM p"), 1);
  EXPECT_TRUE(absl::IsUnavailable(
      PgDatabase::Open("postgresql://postgres@127.0.0.1:1/none").status()));
}

// Issue 18: a connection the server dropped (a PostgreSQL restart, a
// failover, an idle timeout; here pg_terminate_backend) fails the call
// that finds it broken with Unavailable, and the next call reconnects:
// statements prepared before are prepared again, transactions work.
TEST(PgDbTest, ABrokenConnectionIsReopenedByTheNextCall) {
  FreshDb fresh = OpenFresh();
  ASSERT_NE(fresh.db, nullptr);
  std::unique_ptr<PgDatabase>* db = &fresh.db;
  ASSERT_TRUE((*db)->Exec("CREATE TABLE t(id bigint PRIMARY KEY)").ok());
  auto insert = [&](int64_t id) -> absl::Status {
    absl::StatusOr<PgScopedStatement> s =
        (*db)->Cached("INSERT INTO t VALUES(?)");
    if (!s.ok()) return s.status();
    return (*s)->Bind(1, id).Run();
  };
  ASSERT_TRUE(insert(1).ok());
  auto killer = PgDatabase::Open(fresh.uri);
  ASSERT_TRUE(killer.ok());
  const int64_t pid = *(*db)->QueryInt("SELECT pg_backend_pid()");
  ASSERT_TRUE((*killer)
                  ->Exec(absl::StrCat("SELECT pg_terminate_backend(", pid, ")"))
                  .ok());
  const absl::Status broken = insert(2);
  EXPECT_TRUE(absl::IsUnavailable(broken)) << broken;
  // The next call reconnects.
  const absl::Status again = insert(3);
  EXPECT_TRUE(again.ok()) << again;
  EXPECT_NE(*(*db)->QueryInt("SELECT pg_backend_pid()"), pid);
  {
    auto txn = PgTransaction::Begin(**db);
    ASSERT_TRUE(txn.ok()) << txn.status();
    ASSERT_TRUE(insert(4).ok());
    ASSERT_TRUE(txn->Commit().ok());
  }
  EXPECT_EQ(*(*db)->QueryInt("SELECT count(*) FROM t"), 3);  // 1, 3, 4
  // Broken inside a transaction: that call fails, the next one works.
  {
    auto txn = PgTransaction::Begin(**db);
    ASSERT_TRUE(txn.ok()) << txn.status();
    ASSERT_TRUE(insert(5).ok());
    const int64_t now = *(*db)->QueryInt("SELECT pg_backend_pid()");
    ASSERT_TRUE(
        (*killer)
            ->Exec(absl::StrCat("SELECT pg_terminate_backend(", now, ")"))
            .ok());
    EXPECT_TRUE(absl::IsUnavailable(insert(6)));
    EXPECT_TRUE(absl::IsUnavailable(txn->Commit()));
  }
  EXPECT_TRUE(insert(7).ok());
  EXPECT_EQ(*(*db)->QueryInt("SELECT count(*) FROM t"), 4);  // 1, 3, 4, 7
  // Found broken by a BEGIN, where nothing had run yet: it reconnects and
  // begins again, and the call goes through.
  const int64_t idle = *(*db)->QueryInt("SELECT pg_backend_pid()");
  ASSERT_TRUE(
      (*killer)
          ->Exec(absl::StrCat("SELECT pg_terminate_backend(", idle, ")"))
          .ok());
  {
    auto txn = PgTransaction::Begin(**db);
    ASSERT_TRUE(txn.ok()) << txn.status();
    ASSERT_TRUE(insert(8).ok());
    ASSERT_TRUE(txn->Commit().ok());
  }
  EXPECT_EQ(*(*db)->QueryInt("SELECT count(*) FROM t"), 5);
}

}  // namespace
}  // namespace topomap::storage
