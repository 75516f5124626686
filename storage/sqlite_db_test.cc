#include "storage/sqlite_db.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <fstream>

#include "storage/test_dir.h"

namespace topomap::storage {
namespace {

using testing::TempDir;

Database OpenOrDie(const std::string& path) {
  absl::StatusOr<Database> db = Database::Open(path, {});
  EXPECT_TRUE(db.ok()) << db.status();
  return *std::move(db);
}

TEST(SqliteDbTest, BindStepAndColumnsRoundTrip) {
  TempDir dir;
  Database db = OpenOrDie(dir.File("a.db"));
  ASSERT_TRUE(db.Exec("CREATE TABLE t(i INTEGER, d, s TEXT, b BLOB)").ok());
  const uint8_t bytes[] = {0, 1, 255};
  {
    auto s = db.Cached("INSERT INTO t VALUES(?,?,?,?)");
    ASSERT_TRUE(s.ok());
    (*s)->Bind(1, int64_t{-42}).Bind(2, 0.1).Bind(3, "héllo");
    (*s)->BindBlob(4, bytes);
    ASSERT_TRUE((*s)->Run().ok());
  }
  auto s = db.Cached("SELECT i, d, s, b FROM t");
  ASSERT_TRUE(s.ok());
  auto row = (*s)->Step();
  ASSERT_TRUE(row.ok() && *row);
  EXPECT_EQ((*s)->ColumnInt(0), -42);
  EXPECT_EQ((*s)->ColumnDouble(1), 0.1);
  EXPECT_EQ((*s)->ColumnText(2), "héllo");
  auto blob = (*s)->ColumnBlob(3);
  ASSERT_EQ(blob.size(), 3u);
  EXPECT_EQ(std::memcmp(blob.data(), bytes, 3), 0);
  row = (*s)->Step();
  ASSERT_TRUE(row.ok());
  EXPECT_FALSE(*row);
}

// Why the schema declares bit-exact doubles without a type: REAL affinity
// would store -0.0 as the integer 0.
TEST(SqliteDbTest, UntypedColumnKeepsNegativeZeroRealColumnDoesNot) {
  TempDir dir;
  Database db = OpenOrDie(dir.File("a.db"));
  ASSERT_TRUE(db.Exec("CREATE TABLE t(untyped, typed REAL)").ok());
  {
    auto s = db.Cached("INSERT INTO t VALUES(?, ?)");
    ASSERT_TRUE(s.ok());
    (*s)->Bind(1, -0.0).Bind(2, -0.0);
    ASSERT_TRUE((*s)->Run().ok());
  }
  auto s = db.Cached("SELECT untyped, typed FROM t");
  ASSERT_TRUE(s.ok());
  ASSERT_TRUE(*(*s)->Step());
  EXPECT_TRUE(std::signbit((*s)->ColumnDouble(0)));
  EXPECT_FALSE(std::signbit((*s)->ColumnDouble(1)));
}

TEST(SqliteDbTest, TransactionRollsBackUnlessCommitted) {
  TempDir dir;
  Database db = OpenOrDie(dir.File("a.db"));
  ASSERT_TRUE(db.Exec("CREATE TABLE t(i INTEGER)").ok());
  {
    auto txn = Transaction::Begin(db);
    ASSERT_TRUE(txn.ok());
    ASSERT_TRUE(db.Exec("INSERT INTO t VALUES(1)").ok());
  }  // dropped: rolled back
  EXPECT_EQ(*db.QueryInt("SELECT count(*) FROM t"), 0);
  {
    auto txn = Transaction::Begin(db);
    ASSERT_TRUE(txn.ok());
    ASSERT_TRUE(db.Exec("INSERT INTO t VALUES(2)").ok());
    ASSERT_TRUE(txn->Commit().ok());
  }
  EXPECT_EQ(*db.QueryInt("SELECT sum(i) FROM t"), 2);
}

TEST(SqliteDbTest, ErrorsAreMappedToSpecificCodes) {
  TempDir dir;
  Database db = OpenOrDie(dir.File("a.db"));
  ASSERT_TRUE(db.Exec("CREATE TABLE t(i INTEGER PRIMARY KEY)").ok());
  ASSERT_TRUE(db.Exec("INSERT INTO t VALUES(1)").ok());
  EXPECT_TRUE(absl::IsAlreadyExists(db.Exec("INSERT INTO t VALUES(1)")));
  EXPECT_TRUE(absl::IsInternal(db.Exec("SELEKT 1")));
  EXPECT_TRUE(absl::IsUnavailable(SqliteStatus(SQLITE_BUSY, "x", "y")));
  EXPECT_TRUE(
      absl::IsFailedPrecondition(SqliteStatus(SQLITE_READONLY, "x", "y")));
  EXPECT_TRUE(absl::IsResourceExhausted(SqliteStatus(SQLITE_FULL, "x", "y")));

  const std::string garbage = dir.File("garbage.db");
  std::ofstream(garbage) << std::string(4096, 'x');
  Database bad = OpenOrDie(garbage);
  absl::StatusOr<int64_t> n =
      bad.QueryInt("SELECT count(*) FROM sqlite_schema");
  EXPECT_TRUE(absl::IsDataLoss(n.status())) << n.status();
}

}  // namespace
}  // namespace topomap::storage
