#include "storage/schema.h"

#include <gtest/gtest.h>

#include "absl/strings/str_cat.h"
#include "storage/sqlite_store.h"
#include "storage/test_dir.h"

namespace topomap::storage {
namespace {

using testing::ReadBytes;
using testing::TempDir;

TEST(SchemaTest, EmptyFileGetsTheSchemaAndReopeningIsANoOp) {
  TempDir dir;
  const std::string path = dir.File("a.db");
  { std::ofstream(path).flush(); }  // an empty file, as a fresh deployment
  absl::StatusOr<Database> db = Database::Open(path, {});
  ASSERT_TRUE(db.ok());
  EXPECT_EQ(*ReadSchemaVersion(*db), 0);
  ASSERT_TRUE(Migrate(*db).ok());
  EXPECT_EQ(*ReadSchemaVersion(*db), kSchemaVersion);
  absl::StatusOr<std::vector<std::string>> tables = db->QueryTexts(
      "SELECT name FROM sqlite_schema WHERE type = 'table' AND name NOT LIKE "
      "'sqlite_%' ORDER BY name");
  ASSERT_TRUE(tables.ok());
  EXPECT_EQ(*tables, (std::vector<std::string>{
                         "checkpoints", "frames", "gcs_edges", "gcs_nodes",
                         "gcs_state", "maps", "place_edges", "place_nodes",
                         "places", "schema_version", "sensors", "vehicles"}));
  // A second Migrate changes nothing: the data version (bumped by every
  // commit from any connection) stays put.
  const int64_t changes_before = *db->QueryInt("PRAGMA data_version");
  const int64_t total_before = sqlite3_total_changes(db->raw());
  ASSERT_TRUE(Migrate(*db).ok());
  EXPECT_EQ(sqlite3_total_changes(db->raw()), total_before);
  EXPECT_EQ(*db->QueryInt("PRAGMA data_version"), changes_before);
  EXPECT_EQ(*db->QueryInt("SELECT count(*) FROM schema_version"), 1);
}

TEST(SchemaTest, ReopeningAStoreKeepsItsData) {
  TempDir dir;
  StoreOptions options;
  options.path = dir.File("a.db");
  {
    auto store = SqliteStore::Open(options);
    ASSERT_TRUE(store.ok()) << store.status();
    ASSERT_TRUE((*store)->CreateMap(MapId("m"), {}).ok());
  }
  auto store = SqliteStore::Open(options);
  ASSERT_TRUE(store.ok()) << store.status();
  auto maps = (*store)->ListMaps();
  ASSERT_TRUE(maps.ok());
  EXPECT_EQ(*maps, std::vector<MapId>{MapId("m")});
}

TEST(SchemaTest, NewerSchemaIsRefusedAndTheFileIsNotTouched) {
  TempDir dir;
  const std::string path = dir.File("newer.db");
  {
    absl::StatusOr<Database> db = Database::Open(path, {});
    ASSERT_TRUE(db.ok());
    ASSERT_TRUE(Migrate(*db).ok());
    ASSERT_TRUE(db->Exec(absl::StrCat("UPDATE schema_version SET version = ",
                                      kSchemaVersion + 1))
                    .ok());
  }
  const std::string before = ReadBytes(path);
  ASSERT_FALSE(before.empty());
  StoreOptions options;
  options.path = path;
  auto store = SqliteStore::Open(options);
  EXPECT_TRUE(absl::IsFailedPrecondition(store.status())) << store.status();
  EXPECT_NE(store.status().message().find("newer"), std::string::npos);
  EXPECT_EQ(ReadBytes(path), before);
  EXPECT_FALSE(std::filesystem::exists(path + "-wal"));
}

TEST(SchemaTest, GarbageFileIsDataLoss) {
  TempDir dir;
  const std::string path = dir.File("garbage.db");
  std::ofstream(path) << std::string(8192, '\x5a');
  StoreOptions options;
  options.path = path;
  auto store = SqliteStore::Open(options);
  EXPECT_TRUE(absl::IsDataLoss(store.status())) << store.status();
}

TEST(SchemaTest, CorruptPageFailsQuickCheckWithItsOutput) {
  TempDir dir;
  const std::string path = dir.File("corrupt.db");
  {
    absl::StatusOr<Database> db = Database::Open(path, {});
    ASSERT_TRUE(db.ok());
    ASSERT_TRUE(
        db->Exec("CREATE TABLE t(x TEXT); CREATE INDEX ti ON t(x);").ok());
    ASSERT_TRUE(db->Exec("WITH RECURSIVE c(i) AS (SELECT 1 UNION ALL "
                         "SELECT i + 1 FROM c WHERE i < 2000) INSERT INTO t "
                         "SELECT printf('%0100d', i) FROM c")
                    .ok());
  }
  // Scribble over the middle of the file, past the header and schema page.
  std::string bytes = ReadBytes(path);
  ASSERT_GT(bytes.size(), 20 * 4096u);
  for (size_t i = 10 * 4096 + 100; i < 10 * 4096 + 1000; ++i) bytes[i] = 0x7f;
  std::ofstream(path, std::ios::binary | std::ios::trunc) << bytes;
  StoreOptions options;
  options.path = path;
  auto store = SqliteStore::Open(options);
  ASSERT_TRUE(absl::IsDataLoss(store.status())) << store.status();
  EXPECT_NE(store.status().message().find("quick_check"), std::string::npos);
}

}  // namespace
}  // namespace topomap::storage
