#include "storage/pg_schema.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "storage/blob_codec.h"
#include "storage/options_codec.h"
#include "storage/pg_db.h"
#include "storage/pg_test_server.h"
#include "storage/postgres_store.h"

namespace topomap::storage {
namespace {

bool SameBits(const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
  return std::memcmp(a.data(), b.data(), 2 * sizeof(double)) == 0;
}

// Version 5 adds the cell position chunks (gcs_positions), as SQLite's
// version 8 (SchemaTest.Version7IsUpgradedAndReadsTheSameCellPositions): a
// checkpoint of version 4, written row by row, reads the same after the
// upgrade, and the next delta's moved cells go to chunks over it.
TEST(PgSchemaTest, Version4IsUpgradedAndReadsTheSameCellPositions) {
  testing::PgTestServer* server = testing::PgTestServer::Shared();
  ASSERT_NE(server, nullptr);
  absl::StatusOr<std::string> uri = server->CreateDatabase();
  ASSERT_TRUE(uri.ok()) << uri.status();
  const engine::SensorConfig sonar =
      engine::SensorConfig::Descriptors(SensorId("sonar"), 2, 0.5);
  const std::vector<Eigen::Vector2d> positions = {
      {-0.0, std::numeric_limits<double>::denorm_min()},
      {1e300, -1e-310},
      {0.1, std::nextafter(0.2, 1.0)}};
  {
    absl::StatusOr<std::unique_ptr<PgDatabase>> db = PgDatabase::Open(*uri);
    ASSERT_TRUE(db.ok()) << db.status();
    PgDatabase& pg = **db;
    ASSERT_TRUE(MigratePgTo(pg, 4).ok());
    ASSERT_EQ(*ReadPgSchemaVersion(pg), 4);
    {
      auto s = pg.Cached("INSERT INTO maps(id, options) VALUES('m', ?)");
      ASSERT_TRUE(s.ok()) << s.status();
      (*s)->Bind(1, EncodeMapOptions({}));
      ASSERT_TRUE((*s)->Run().ok());
    }
    {
      auto s = pg.Cached(
          "INSERT INTO sensors(map, id, kind, dimension, trust, config, "
          "ordinal) VALUES('m', 'sonar', ?, 2, 0.5, ?, 0)");
      ASSERT_TRUE(s.ok()) << s.status();
      (*s)->Bind(1, static_cast<int64_t>(sonar.kind));
      (*s)->Bind(2, EncodeSensorConfig(sonar));
      ASSERT_TRUE((*s)->Run().ok());
    }
    ASSERT_TRUE(pg.Exec("INSERT INTO checkpoints(map, through_log_id, frames, "
                        "next_place_id, written_at) VALUES('m', 0, 3, 1, 0)")
                    .ok());
    ASSERT_TRUE(
        pg.Exec("INSERT INTO gcs_state VALUES('m', 'sonar', 2, 3, 30, 1.0)")
            .ok());
    for (int64_t id = 0; id < 3; ++id) {
      auto s = pg.Cached(
          "INSERT INTO gcs_nodes VALUES('m', 'sonar', ?, ?, ?, ?, 1, 0.5, "
          "0.25, 7)");
      ASSERT_TRUE(s.ok()) << s.status();
      const Blob proto = EncodeFloats(std::vector<float>{1.0f * id, 2.0f});
      (*s)->Bind(1, id).BindBlob(2, proto);
      (*s)->Bind(3, positions[id].x()).Bind(4, positions[id].y());
      ASSERT_TRUE((*s)->Run().ok());
    }
    EXPECT_EQ(*pg.QueryInt("SELECT count(*) FROM pg_catalog.pg_tables WHERE "
                           "tablename = 'gcs_positions'"),
              0);
  }
  auto store = PostgresStore::Open({.uri = *uri});  // migrates
  ASSERT_TRUE(store.ok()) << store.status();
  {
    absl::StatusOr<std::unique_ptr<PgDatabase>> db = PgDatabase::Open(*uri);
    ASSERT_TRUE(db.ok()) << db.status();
    EXPECT_EQ(*ReadPgSchemaVersion(**db), kPgSchemaVersion);
    EXPECT_EQ(*(*db)->QueryInt("SELECT count(*) FROM gcs_positions"), 0);
  }
  absl::StatusOr<engine::StoredMap> m = (*store)->LoadMap(MapId("m"));
  ASSERT_TRUE(m.ok()) << m.status();
  ASSERT_TRUE(m->checkpoint.has_value());
  ASSERT_EQ(m->checkpoint->sensors.size(), 1u);
  const engine::MapSnapshot snap = *m->checkpoint;
  const std::vector<gcs::Node>& nodes = snap.sensors[0].gcs.nodes;
  ASSERT_EQ(nodes.size(), 3u);
  for (int i = 0; i < 3; ++i) {
    EXPECT_TRUE(SameBits(nodes[i].position, positions[i])) << i;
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
    EXPECT_TRUE(SameBits(m->checkpoint->sensors[0].gcs.nodes[i].position,
                         s.gcs.moved[i].second))
        << i;
  }
  absl::StatusOr<std::unique_ptr<PgDatabase>> db = PgDatabase::Open(*uri);
  ASSERT_TRUE(db.ok()) << db.status();
  EXPECT_EQ(*(*db)->QueryInt("SELECT count(*) FROM gcs_positions"), 1);
}

}  // namespace
}  // namespace topomap::storage
