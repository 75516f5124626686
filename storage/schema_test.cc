#include "storage/schema.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <vector>

#include "absl/strings/str_cat.h"
#include "storage/blob_codec.h"
#include "storage/options_codec.h"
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
                         "gcs_positions", "gcs_state", "maps", "place_edges",
                         "place_nodes", "place_views", "places",
                         "schema_version", "sensors", "vehicles"}));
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

// Version 2 -> 3 (runs and digests): the frames table is rebuilt with the
// run in its unique key; every row, log id and the AUTOINCREMENT counter
// survive, old frames are run 0 without a digest.
TEST(SchemaTest, Version2IsUpgradedKeepingEveryFrame) {
  TempDir dir;
  const std::string path = dir.File("v2.db");
  {
    absl::StatusOr<Database> db = Database::Open(path, {});
    ASSERT_TRUE(db.ok());
    ASSERT_TRUE(MigrateTo(*db, 2).ok());
    ASSERT_EQ(*ReadSchemaVersion(*db), 2);
    ASSERT_TRUE(db->Exec("INSERT INTO maps VALUES('m', '')").ok());
    for (int seq : {0, 1, 2}) {
      ASSERT_TRUE(
          db->Exec(absl::StrCat(
                       "INSERT INTO frames(map, vehicle, sequence, "
                       "timestamp_us, placed, odometry_ok, keypoints, "
                       "odometry_matches, odometry_inliers, localized, "
                       "localization_matches, localization_support, "
                       "nodes_added, nodes_removed, node_count, revisit, "
                       "tracking_state) VALUES('m', 'v', ",
                       seq, ", ", 100 * seq, ", 1, 1, 7, 0, 0, 0, 0, 0, 0, 0, ",
                       seq, ", 0, 1)"))
              .ok());
    }
    // A frame logged and deleted again: its log id must not come back.
    ASSERT_TRUE(db->Exec("INSERT INTO frames(map, vehicle, sequence, "
                         "timestamp_us, placed, odometry_ok, keypoints, "
                         "odometry_matches, odometry_inliers, localized, "
                         "localization_matches, localization_support, "
                         "nodes_added, nodes_removed, node_count, revisit) "
                         "VALUES('m', 'w', 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, "
                         "0, 0, 0)")
                    .ok());
    ASSERT_TRUE(db->Exec("DELETE FROM frames WHERE vehicle = 'w'").ok());
  }
  absl::StatusOr<Database> db = Database::Open(path, {});
  ASSERT_TRUE(db.ok());
  ASSERT_TRUE(db->Exec("PRAGMA foreign_keys = ON").ok());
  ASSERT_TRUE(Migrate(*db).ok());
  EXPECT_EQ(*ReadSchemaVersion(*db), kSchemaVersion);
  EXPECT_EQ(*db->QueryTexts("SELECT group_concat(log_id || ':' || sequence || "
                            "':' || run || ':' || ifnull(digest, 'null') || "
                            "':' || tracking_state || ':' || timestamp_us) "
                            "FROM frames ORDER BY log_id"),
            std::vector<std::string>{
                "1:0:0:null:1:0,2:1:0:null:1:100,3:2:0:null:1:200"});
  EXPECT_EQ(*db->QueryInt("SELECT seq FROM sqlite_sequence WHERE name = "
                          "'frames'"),
            4);
  EXPECT_EQ(*db->QueryInt("SELECT count(*) FROM sqlite_sequence WHERE name "
                          "= 'frames_v3'"),
            0);
  EXPECT_EQ(*db->QueryTexts("PRAGMA foreign_key_check"),
            std::vector<std::string>{});
  EXPECT_EQ(*db->QueryTexts("PRAGMA integrity_check"),
            std::vector<std::string>{"ok"});
  // The same sequence in another run is a new frame; in the same run not.
  const std::string insert =
      "INSERT INTO frames(map, vehicle, sequence, timestamp_us, placed, "
      "odometry_ok, keypoints, odometry_matches, odometry_inliers, "
      "localized, localization_matches, localization_support, nodes_added, "
      "nodes_removed, node_count, revisit, run) VALUES('m', 'v', 1, 0, 0, 0, "
      "0, 0, 0, 0, 0, 0, 0, 0, 0, 0, ";
  EXPECT_TRUE(db->Exec(insert + "1)").ok());
  EXPECT_EQ(*db->QueryInt("SELECT max(log_id) FROM frames"), 5);
  EXPECT_TRUE(absl::IsAlreadyExists(db->Exec(insert + "1)")));
  EXPECT_TRUE(absl::IsAlreadyExists(db->Exec(insert + "0)")));
  // The index on (map, log_id) came back.
  EXPECT_EQ(*db->QueryInt("SELECT count(*) FROM sqlite_schema WHERE type = "
                          "'index' AND name = 'frames_map_log'"),
            1);
}

// Version 7 adds the frames' global search cells; a frame logged before it
// has none (it was searched by the exact scan, as its replay will be).
TEST(SchemaTest, Version6IsUpgradedWithFramesWithoutGlobalCandidates) {
  TempDir dir;
  const std::string path = dir.File("v6.db");
  {
    absl::StatusOr<Database> db = Database::Open(path, {});
    ASSERT_TRUE(db.ok());
    ASSERT_TRUE(MigrateTo(*db, 6).ok());
    ASSERT_TRUE(db->Exec("INSERT INTO maps VALUES('m', '')").ok());
    ASSERT_TRUE(db->Exec("INSERT INTO frames(map, vehicle, sequence, "
                         "timestamp_us, placed, odometry_ok, keypoints, "
                         "odometry_matches, odometry_inliers, localized, "
                         "localization_matches, localization_support, "
                         "nodes_added, nodes_removed, node_count, revisit, "
                         "payload) VALUES('m', 'v', 0, 0, 0, 0, 0, 0, 0, 0, "
                         "0, 0, 0, 0, 0, 0, x'00')")
                    .ok());
    EXPECT_FALSE(db->Exec("SELECT global_candidates FROM frames").ok());
  }
  absl::StatusOr<Database> db = Database::Open(path, {});
  ASSERT_TRUE(db.ok());
  ASSERT_TRUE(Migrate(*db).ok());
  EXPECT_EQ(*ReadSchemaVersion(*db), kSchemaVersion);
  EXPECT_EQ(*db->QueryInt("SELECT count(*) FROM frames WHERE "
                          "global_candidates IS NULL AND payload IS NOT NULL"),
            1);
}

// Version 8 adds the cell position chunks (gcs_positions). A checkpoint of
// version 7, written row by row as that build wrote it, reads the same
// after the upgrade (no chunks: every position is its row's), and the next
// delta's moved cells go to chunks over it.
TEST(SchemaTest, Version7IsUpgradedAndReadsTheSameCellPositions) {
  TempDir dir;
  const std::string path = dir.File("v7.db");
  const engine::SensorConfig sonar =
      engine::SensorConfig::Descriptors(SensorId("sonar"), 2, 0.5);
  const std::vector<Eigen::Vector2d> positions = {
      {-0.0, std::numeric_limits<double>::denorm_min()},
      {1e300, -1e-310},
      {0.1, std::nextafter(0.2, 1.0)}};
  {
    absl::StatusOr<Database> db = Database::Open(path, {});
    ASSERT_TRUE(db.ok());
    ASSERT_TRUE(MigrateTo(*db, 7).ok());
    ASSERT_EQ(*ReadSchemaVersion(*db), 7);
    {
      absl::StatusOr<Statement> s =
          db->Prepare("INSERT INTO maps(id, options) VALUES('m', ?)");
      ASSERT_TRUE(s.ok());
      s->Bind(1, EncodeMapOptions({}));
      ASSERT_TRUE(s->Run().ok());
    }
    {
      absl::StatusOr<Statement> s = db->Prepare(
          "INSERT INTO sensors(map, id, kind, dimension, trust, config, "
          "ordinal) VALUES('m', 'sonar', ?, 2, 0.5, ?, 0)");
      ASSERT_TRUE(s.ok());
      s->Bind(1, static_cast<int64_t>(sonar.kind));
      s->Bind(2, EncodeSensorConfig(sonar));
      ASSERT_TRUE(s->Run().ok());
    }
    ASSERT_TRUE(db->Exec("INSERT INTO checkpoints(map, through_log_id, "
                         "frames, next_place_id, written_at) "
                         "VALUES('m', 0, 3, 1, 0);"
                         "INSERT INTO gcs_state VALUES('m', 'sonar', 2, 3, "
                         "30, 1.0);")
                    .ok());
    for (int64_t id = 0; id < 3; ++id) {
      absl::StatusOr<Statement> s = db->Prepare(
          "INSERT INTO gcs_nodes VALUES('m', 'sonar', ?, ?, ?, ?, 1, 0.5, "
          "0.25, 7)");
      ASSERT_TRUE(s.ok());
      const Blob proto = EncodeFloats(std::vector<float>{1.0f * id, 2.0f});
      s->Bind(1, id).BindBlob(2, proto);
      s->Bind(3, positions[id].x()).Bind(4, positions[id].y());
      ASSERT_TRUE(s->Run().ok());
    }
    EXPECT_FALSE(db->Exec("SELECT * FROM gcs_positions").ok());
  }
  auto same_bits = [](const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
    return std::memcmp(a.data(), b.data(), 2 * sizeof(double)) == 0;
  };
  StoreOptions options;
  options.path = path;
  auto store = SqliteStore::Open(options);  // migrates
  ASSERT_TRUE(store.ok()) << store.status();
  {
    absl::StatusOr<Database> db = Database::Open(path, {});
    ASSERT_TRUE(db.ok());
    EXPECT_EQ(*ReadSchemaVersion(*db), kSchemaVersion);
    EXPECT_EQ(*db->QueryInt("SELECT count(*) FROM gcs_positions"), 0);
  }
  absl::StatusOr<engine::StoredMap> m = (*store)->LoadMap(MapId("m"));
  ASSERT_TRUE(m.ok()) << m.status();
  ASSERT_TRUE(m->checkpoint.has_value());
  ASSERT_EQ(m->checkpoint->sensors.size(), 1u);
  engine::MapSnapshot snap = *m->checkpoint;
  const std::vector<gcs::Node>& nodes = snap.sensors[0].gcs.nodes;
  ASSERT_EQ(nodes.size(), 3u);
  for (int i = 0; i < 3; ++i) {
    EXPECT_TRUE(same_bits(nodes[i].position, positions[i])) << i;
  }

  // A loop closure's delta over the upgraded database.
  engine::MapDelta d;
  d.id = snap.id;
  engine::SensorDelta& s = d.sensors.emplace_back();
  s.config = snap.sensors[0].config;
  s.gcs.dimension = 2;
  s.gcs.next_id = 3;
  s.gcs.signals = 30;
  for (const gcs::Node& n : nodes) {
    s.gcs.moved.emplace_back(n.id, n.position + Eigen::Vector2d(0.5, -0.0));
  }
  d.places.next_id = 1;
  d.frames = 3;
  ASSERT_TRUE((*store)->WriteCheckpointDelta(d, 0).ok());
  m = (*store)->LoadMap(MapId("m"));
  ASSERT_TRUE(m.ok()) << m.status();
  ASSERT_EQ(m->checkpoint->sensors[0].gcs.nodes.size(), 3u);
  for (int i = 0; i < 3; ++i) {
    EXPECT_TRUE(same_bits(m->checkpoint->sensors[0].gcs.nodes[i].position,
                          s.gcs.moved[i].second))
        << i;
  }
  absl::StatusOr<Database> db = Database::Open(path, {});
  ASSERT_TRUE(db.ok());
  EXPECT_EQ(*db->QueryInt("SELECT count(*) FROM gcs_positions"), 1);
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

// stored_map_fuzzer: a negative version made MigrateTo read the migration
// list before its start.
TEST(SchemaTest, NegativeSchemaVersionIsDataLoss) {
  TempDir dir;
  const std::string path = dir.File("negative.db");
  {
    absl::StatusOr<Database> db = Database::Open(path, {});
    ASSERT_TRUE(db.ok());
    ASSERT_TRUE(Migrate(*db).ok());
    ASSERT_TRUE(db->Exec("UPDATE schema_version SET version = -7").ok());
  }
  StoreOptions options;
  options.path = path;
  auto store = SqliteStore::Open(options);
  EXPECT_TRUE(absl::IsDataLoss(store.status())) << store.status();
  EXPECT_NE(store.status().message().find("schema version -7"),
            std::string::npos)
      << store.status();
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
