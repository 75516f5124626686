#include "storage/sqlite_store.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstring>
#include <functional>
#include <limits>
#include <opencv2/core.hpp>
#include <thread>

#include "absl/strings/str_cat.h"
#include "storage/blob_codec.h"
#include "storage/sqlite_db.h"
#include "storage/test_dir.h"
#include "storage/test_frames.h"
#include "storage/test_store_backend.h"

namespace topomap::storage {
namespace {

using testing::Backend;
using testing::MakeFrame;
using testing::TempDir;
using testing::TestFrame;
using testing::TestStoreLocation;

const MapId kMap("reef");

std::unique_ptr<SqliteStore> OpenStore(const std::string& path) {
  StoreOptions options;
  options.path = path;
  auto store = SqliteStore::Open(options);
  EXPECT_TRUE(store.ok()) << store.status();
  return store.ok() ? *std::move(store) : nullptr;
}

// A map with two sensors of different dimensions, ready for checkpoints.
void CreateTestMap(engine::MapStore& store) {
  engine::MapOptions options;
  options.place_distance_m = 0.75;
  ASSERT_TRUE(store.CreateMap(kMap, options).ok());
  CameraModel camera;
  ASSERT_TRUE(store
                  .AddSensor(kMap, engine::SensorConfig::Camera(SensorId("cam"),
                                                                camera))
                  .ok());
  ASSERT_TRUE(store
                  .AddSensor(kMap, engine::SensorConfig::Descriptors(
                                       SensorId("sonar"), 3, 0.5))
                  .ok());
}

gcs::Node MakeNode(int64_t id, int dim, float seed) {
  gcs::Node n;
  n.id = NodeId(id);
  n.prototype.resize(dim);
  for (int i = 0; i < dim; ++i) n.prototype[i] = seed * (i + 1) / 7.0f;
  n.position = {0.1 * id, -0.2 * id};
  n.win_count = 3 * id + 1;
  n.signal_counter = 0.1 + id;
  n.error = 1.0 / (id + 3.0);
  n.last_update = 1000 + id;
  return n;
}

engine::MapSnapshot MakeSnapshot(const engine::StoredMap& stored) {
  engine::MapSnapshot s;
  s.id = kMap;
  s.options = stored.options;
  // Camera: a triangle 0-1-2 plus node 5 joined to 2, with odd float bits.
  engine::SensorSnapshot cam{stored.sensors[0], {}};
  cam.gcs.dimension = 128;
  for (int64_t id : {0, 1, 2, 5})
    cam.gcs.nodes.push_back(MakeNode(id, 128, id + 1.0f));
  cam.gcs.nodes[0].prototype[0] = -0.0f;
  cam.gcs.nodes[0].prototype[1] = std::numeric_limits<float>::denorm_min();
  cam.gcs.nodes[0].prototype[2] = std::numeric_limits<float>::max();
  cam.gcs.nodes[0].prototype[3] = -1e-42f;  // a negative denormal
  cam.gcs.nodes[1].position = {-0.0, 1e300};
  cam.gcs.nodes[1].signal_counter = 4.9e-324;
  cam.gcs.nodes[0].neighbours = {NodeId(1), NodeId(2)};
  cam.gcs.nodes[1].neighbours = {NodeId(0), NodeId(2)};
  cam.gcs.nodes[2].neighbours = {NodeId(0), NodeId(1), NodeId(5)};
  cam.gcs.nodes[3].neighbours = {NodeId(2)};
  cam.gcs.next_id = 6;
  cam.gcs.signals = 123456789012;
  cam.gcs.counter_scale = 0.999;
  // Sonar: one edge.
  engine::SensorSnapshot sonar{stored.sensors[1], {}};
  sonar.gcs.dimension = 3;
  sonar.gcs.nodes = {MakeNode(10, 3, 0.5f), MakeNode(11, 3, 0.25f)};
  sonar.gcs.nodes[0].neighbours = {NodeId(11)};
  sonar.gcs.nodes[1].neighbours = {NodeId(10)};
  sonar.gcs.next_id = 12;
  s.sensors = {cam, sonar};

  for (int64_t id : {1, 2, 4}) {
    map::Place p;
    p.id = PlaceId(id);
    p.pose = {0.5 * id, -0.0, M_PI / id};
    p.vehicle = VehicleId(id == 4 ? "b" : "a");
    p.timestamp = 77 * id;
    if (id != 2) {
      p.observed_nodes = {{SensorId("cam"), NodeId(5)},
                          {SensorId("sonar"), NodeId(10)},
                          {SensorId("cam"), NodeId(999)}};  // a deleted node
    }
    s.places.push_back(p);
  }
  s.edges = {{PlaceId(2), PlaceId(4), 1.0, map::EdgeKind::kRevisit},
             {PlaceId(1), PlaceId(2), 0.5, map::EdgeKind::kOdometry}};
  s.next_place_id = 9;
  s.frames = 42;
  for (int64_t id : {1, 4}) {
    engine::PlaceView view;
    view.texture.factor = 2;
    view.texture.image = cv::Mat(3, 5, CV_8SC1, cv::Scalar(-7 * id));
    view.texture.image.at<int8_t>(1, 2) = 127;
    view.metres_per_pixel = 0.0101 * id;
    s.place_views.emplace_back(PlaceId(id), view);
  }

  engine::VehicleSnapshot a;
  a.id = VehicleId("a");
  a.placed = true;
  a.pose = {1.0, 2.0, -0.0};
  a.position_variance = 0.01;
  a.heading_variance = 0.002;
  a.last_run = 2;
  a.last_sequence = 41;
  a.last_place = PlaceId(2);
  a.recent_places = {PlaceId(1), PlaceId(2)};
  a.has_odometry = true;
  a.odometry_sensor = SensorId("cam");
  a.odometry_pose = {1.5, 2.5, 0.25};
  features::FrameFeatures ref;
  ref.keypoints = KeypointMatrix::Constant(4, 2, 10.5f);
  ref.descriptors = DescriptorMatrix::Constant(4, 128, 3.0f);
  ref.scales = {1, 2, 3, 4};
  ref.image_width = 320;
  ref.image_height = 240;
  a.odometry_reference = ref;
  features::FrameFeatures keyframe = ref;
  keyframe.keypoints(1, 0) = 99.25f;
  keyframe.descriptors(3, 7) = 17.0f;
  a.odometry_keyframe = keyframe;
  a.odometry_keyframe_metres_per_pixel = 0.01037;
  a.odometry_inliers = {0, 20, 31};
  a.odometry_failures = 2;
  engine::VehicleSnapshot b;  // never sent a camera frame
  b.id = VehicleId("b");
  b.last_sequence = 3;
  s.vehicles = {a, b};
  return s;
}

void ExpectSameNodes(const gcs::GcsState& want, const gcs::GcsState& got) {
  EXPECT_EQ(got.dimension, want.dimension);
  EXPECT_EQ(got.next_id, want.next_id);
  EXPECT_EQ(got.signals, want.signals);
  EXPECT_EQ(got.counter_scale, want.counter_scale);
  ASSERT_EQ(got.nodes.size(), want.nodes.size());
  for (size_t i = 0; i < want.nodes.size(); ++i) {
    const gcs::Node& w = want.nodes[i];
    const gcs::Node& g = got.nodes[i];
    EXPECT_EQ(g.id, w.id);
    ASSERT_EQ(g.prototype.size(), w.prototype.size());
    EXPECT_EQ(std::memcmp(g.prototype.data(), w.prototype.data(),
                          w.prototype.size() * sizeof(float)),
              0)
        << "node " << w.id;
    EXPECT_EQ(std::memcmp(g.position.data(), w.position.data(), 16), 0)
        << "node " << w.id;
    EXPECT_EQ(g.win_count, w.win_count);
    EXPECT_EQ(std::memcmp(&g.signal_counter, &w.signal_counter, 8), 0);
    EXPECT_EQ(g.error, w.error);
    EXPECT_EQ(g.last_update, w.last_update);
    EXPECT_EQ(g.neighbours, w.neighbours);
  }
}

bool SameBits(double a, double b) { return std::memcmp(&a, &b, 8) == 0; }

void ExpectSameSnapshot(const engine::MapSnapshot& want,
                        const engine::MapSnapshot& got) {
  EXPECT_EQ(got.id, want.id);
  EXPECT_EQ(got.options.place_distance_m, want.options.place_distance_m);
  EXPECT_EQ(got.frames, want.frames);
  EXPECT_EQ(got.next_place_id, want.next_place_id);
  ASSERT_EQ(got.sensors.size(), want.sensors.size());
  for (size_t i = 0; i < want.sensors.size(); ++i) {
    EXPECT_EQ(got.sensors[i].config.id, want.sensors[i].config.id);
    EXPECT_EQ(got.sensors[i].config.descriptor_dimension,
              want.sensors[i].config.descriptor_dimension);
    ExpectSameNodes(want.sensors[i].gcs, got.sensors[i].gcs);
  }
  ASSERT_EQ(got.places.size(), want.places.size());
  for (size_t i = 0; i < want.places.size(); ++i) {
    const map::Place& w = want.places[i];
    const map::Place& g = got.places[i];
    EXPECT_EQ(g.id, w.id);
    EXPECT_TRUE(SameBits(g.pose.x, w.pose.x) && SameBits(g.pose.y, w.pose.y) &&
                SameBits(g.pose.heading, w.pose.heading));
    EXPECT_EQ(g.vehicle, w.vehicle);
    EXPECT_EQ(g.timestamp, w.timestamp);
    EXPECT_EQ(g.observed_nodes, w.observed_nodes);
  }
  ASSERT_EQ(got.place_views.size(), want.place_views.size());
  for (size_t i = 0; i < want.place_views.size(); ++i) {
    const auto& [wid, w] = want.place_views[i];
    const auto& [gid, g] = got.place_views[i];
    EXPECT_EQ(gid, wid);
    EXPECT_TRUE(SameBits(g.metres_per_pixel, w.metres_per_pixel));
    EXPECT_EQ(g.texture.factor, w.texture.factor);
    ASSERT_EQ(g.texture.image.size(), w.texture.image.size());
    EXPECT_EQ(cv::countNonZero(g.texture.image != w.texture.image), 0);
  }
  ASSERT_EQ(got.edges.size(), want.edges.size());
  for (size_t i = 0; i < want.edges.size(); ++i) {
    EXPECT_EQ(got.edges[i].a, want.edges[i].a);
    EXPECT_EQ(got.edges[i].b, want.edges[i].b);
    EXPECT_EQ(got.edges[i].weight, want.edges[i].weight);
    EXPECT_EQ(got.edges[i].kind, want.edges[i].kind);
  }
  ASSERT_EQ(got.vehicles.size(), want.vehicles.size());
  for (size_t i = 0; i < want.vehicles.size(); ++i) {
    const engine::VehicleSnapshot& w = want.vehicles[i];
    const engine::VehicleSnapshot& g = got.vehicles[i];
    EXPECT_EQ(g.id, w.id);
    EXPECT_EQ(g.placed, w.placed);
    EXPECT_TRUE(SameBits(g.pose.x, w.pose.x) && SameBits(g.pose.y, w.pose.y) &&
                SameBits(g.pose.heading, w.pose.heading));
    EXPECT_EQ(g.position_variance, w.position_variance);
    EXPECT_EQ(g.heading_variance, w.heading_variance);
    EXPECT_EQ(g.last_run, w.last_run);
    EXPECT_EQ(g.last_sequence, w.last_sequence);
    EXPECT_EQ(g.last_place, w.last_place);
    EXPECT_EQ(g.recent_places, w.recent_places);
    EXPECT_EQ(g.has_odometry, w.has_odometry);
    EXPECT_EQ(g.odometry_sensor, w.odometry_sensor);
    EXPECT_EQ(g.odometry_pose.x, w.odometry_pose.x);
    EXPECT_EQ(g.odometry_pose.heading, w.odometry_pose.heading);
    ASSERT_EQ(g.odometry_reference.has_value(),
              w.odometry_reference.has_value());
    if (w.odometry_reference.has_value()) {
      EXPECT_EQ(g.odometry_reference->keypoints,
                w.odometry_reference->keypoints);
      EXPECT_EQ(g.odometry_reference->descriptors,
                w.odometry_reference->descriptors);
      EXPECT_EQ(g.odometry_reference->scales, w.odometry_reference->scales);
      EXPECT_EQ(g.odometry_reference->image_width,
                w.odometry_reference->image_width);
    }
    ASSERT_EQ(g.odometry_keyframe.has_value(), w.odometry_keyframe.has_value());
    if (w.odometry_keyframe.has_value()) {
      EXPECT_EQ(g.odometry_keyframe->keypoints, w.odometry_keyframe->keypoints);
      EXPECT_EQ(g.odometry_keyframe->descriptors,
                w.odometry_keyframe->descriptors);
      EXPECT_EQ(g.odometry_keyframe->scales, w.odometry_keyframe->scales);
    }
    EXPECT_EQ(g.odometry_keyframe_metres_per_pixel,
              w.odometry_keyframe_metres_per_pixel);
    EXPECT_EQ(g.odometry_inliers, w.odometry_inliers);
    EXPECT_EQ(g.odometry_failures, w.odometry_failures);
  }
}

// The store tests, on SQLite and on PostgreSQL (issue 18): the same calls
// and the same answers.
class MapStoreTest : public ::testing::TestWithParam<Backend> {
 protected:
  MapStoreTest() : location_(GetParam()) {}
  std::unique_ptr<engine::MapStore> Open() const { return location_.Open(); }
  int64_t QueryInt(const std::string& sql) const {
    absl::StatusOr<int64_t> v = location_.QueryInt(sql);
    EXPECT_TRUE(v.ok()) << v.status() << ": " << sql;
    return v.ok() ? *v : -1;
  }

  TestStoreLocation location_;
};

INSTANTIATE_TEST_SUITE_P(Stores, MapStoreTest,
                         ::testing::Values(Backend::kSqlite,
                                           Backend::kPostgres),
                         testing::BackendName);

TEST_P(MapStoreTest, MapsAndSensorsRoundTrip) {
  auto store = Open();
  CreateTestMap(*store);
  EXPECT_TRUE(absl::IsAlreadyExists(store->CreateMap(kMap, {})));
  EXPECT_TRUE(absl::IsAlreadyExists(store->AddSensor(
      kMap, engine::SensorConfig::Descriptors(SensorId("sonar"), 3, 0.5))));
  EXPECT_TRUE(absl::IsNotFound(store->AddSensor(
      MapId("nope"), engine::SensorConfig::Descriptors(SensorId("x"), 3, 1))));
  ASSERT_TRUE(store->CreateMap(MapId("atoll"), {}).ok());
  EXPECT_EQ(*store->ListMaps(), (std::vector<MapId>{MapId("atoll"), kMap}));

  absl::StatusOr<engine::StoredMap> m = store->LoadMap(kMap);
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(m->options.place_distance_m, 0.75);
  ASSERT_EQ(m->sensors.size(), 2u);
  EXPECT_EQ(m->sensors[0].id, SensorId("cam"));
  EXPECT_EQ(m->sensors[0].kind, engine::SensorKind::kCamera);
  EXPECT_EQ(m->sensors[1].id, SensorId("sonar"));
  EXPECT_EQ(m->sensors[1].descriptor_dimension, 3);
  EXPECT_EQ(m->sensors[1].trust, 0.5);
  EXPECT_FALSE(m->checkpoint.has_value());
  EXPECT_TRUE(absl::IsNotFound(store->LoadMap(MapId("nope")).status()));

  ASSERT_TRUE(store->DeleteMap(kMap).ok());
  EXPECT_TRUE(absl::IsNotFound(store->DeleteMap(kMap)));
  EXPECT_EQ(*store->ListMaps(), std::vector<MapId>{MapId("atoll")});
}

// Issue 14 item 8: CreateMap and its sensors in one transaction. A sensor
// that cannot be stored (here a duplicate id) leaves no map behind.
TEST_P(MapStoreTest, CreateMapWithSensorsIsAllOrNothing) {
  auto store = Open();
  const auto sonar = engine::SensorConfig::Descriptors(SensorId("sonar"), 3, 1);
  const auto laser = engine::SensorConfig::Descriptors(SensorId("laser"), 5, 1);
  EXPECT_TRUE(absl::IsAlreadyExists(
      store->CreateMapWithSensors(kMap, {}, {sonar, laser, sonar})));
  EXPECT_TRUE(store->ListMaps()->empty());
  ASSERT_TRUE(store->CreateMapWithSensors(kMap, {}, {sonar, laser}).ok());
  absl::StatusOr<engine::StoredMap> m = store->LoadMap(kMap);
  ASSERT_TRUE(m.ok()) << m.status();
  ASSERT_EQ(m->sensors.size(), 2u);
  EXPECT_EQ(m->sensors[0].id, SensorId("sonar"));
  EXPECT_EQ(m->sensors[1].id, SensorId("laser"));
  // AddSensor still appends after them.
  ASSERT_TRUE(store
                  ->AddSensor(kMap, engine::SensorConfig::Descriptors(
                                        SensorId("dvl"), 2, 1))
                  .ok());
  EXPECT_EQ(store->LoadMap(kMap)->sensors.back().id, SensorId("dvl"));
}

TEST_P(MapStoreTest, CheckpointRoundTripsEveryTableBitForBit) {
  engine::MapSnapshot snap;
  {
    auto store = Open();
    CreateTestMap(*store);
    TestFrame f = MakeFrame(kMap, VehicleId("a"), 0);
    absl::StatusOr<int64_t> log_id =
        store->CommitFrame(kMap, f.frame, f.perceptions, f.result);
    ASSERT_TRUE(log_id.ok()) << log_id.status();
    snap = MakeSnapshot(*store->LoadMap(kMap));
    ASSERT_TRUE(store->WriteCheckpoint(snap, *log_id).ok());
    // A second checkpoint replaces the first one's rows entirely.
    snap.sensors[1].gcs.nodes.pop_back();
    snap.sensors[1].gcs.nodes[0].neighbours.clear();
    snap.places.pop_back();  // place 4, and with it its view
    snap.place_views.pop_back();
    snap.edges.erase(snap.edges.begin());
    ASSERT_TRUE(store->WriteCheckpoint(snap, *log_id).ok());
  }
  auto store = Open();  // from disk, a fresh connection
  absl::StatusOr<engine::StoredMap> m = store->LoadMap(kMap);
  ASSERT_TRUE(m.ok()) << m.status();
  ASSERT_TRUE(m->checkpoint.has_value());
  EXPECT_EQ(m->checkpoint_log_id, 1);
  ExpectSameSnapshot(snap, *m->checkpoint);

  EXPECT_EQ(QueryInt("SELECT count(*) FROM gcs_edges"), 4);
  EXPECT_EQ(QueryInt("SELECT count(*) FROM gcs_edges WHERE a >= b"), 0);
  EXPECT_EQ(QueryInt("SELECT count(*) FROM place_nodes"), 3);
  EXPECT_EQ(QueryInt("SELECT count(*) FROM place_views"), 1);
}

// The delta of `snap` in which every cell of every sensor only moved, to
// `position(id)`; `snap` is moved with it.
engine::MapDelta MoveEveryCell(
    engine::MapSnapshot& snap,
    const std::function<Eigen::Vector2d(int64_t)>& position) {
  engine::MapDelta d;
  d.id = snap.id;
  for (engine::SensorSnapshot& sensor : snap.sensors) {
    engine::SensorDelta& s = d.sensors.emplace_back();
    s.config = sensor.config;
    s.gcs.dimension = sensor.gcs.dimension;
    s.gcs.next_id = sensor.gcs.next_id;
    s.gcs.signals = sensor.gcs.signals;
    s.gcs.counter_scale = sensor.gcs.counter_scale;
    for (gcs::Node& n : sensor.gcs.nodes) {
      n.position = position(n.id.value());
      s.gcs.moved.emplace_back(n.id, n.position);
    }
  }
  d.places.next_id = snap.next_place_id;
  d.vehicles = snap.vehicles;
  d.frames = snap.frames;
  d.loop_closure = snap.loop_closure;
  return d;
}

// Issue 16 item 4: after a loop closure every cell has only moved. The
// delta writes the positions as chunks of kPositionChunkCells cells
// (gcs_positions), not a row update per cell, and the map reads back bit
// for bit, through a later delta that changes, removes, adds and moves
// cells, and a full checkpoint, which leaves the positions in the rows.
TEST_P(MapStoreTest, DeltaAfterAWholeMapMoveWritesPositionChunksBitForBit) {
  auto store = Open();
  CreateTestMap(*store);
  TestFrame f = MakeFrame(kMap, VehicleId("a"), 0);
  absl::StatusOr<int64_t> log_id =
      store->CommitFrame(kMap, f.frame, f.perceptions, f.result);
  ASSERT_TRUE(log_id.ok()) << log_id.status();
  engine::MapSnapshot snap = MakeSnapshot(*store->LoadMap(kMap));
  // In (a, b) order, as MapState::Export gives them and a load reads them.
  std::sort(snap.edges.begin(), snap.edges.end(),
            [](const map::PlaceEdge& x, const map::PlaceEdge& y) {
              return std::pair(x.a, x.b) < std::pair(y.a, y.b);
            });
  // Camera cells over chunks 0, 1 and 2: ids 6, 8, ..., 4K + 4.
  constexpr int64_t kK = kPositionChunkCells;
  gcs::GcsState& cam = snap.sensors[0].gcs;
  for (int64_t id = 6; id < 2 * kK + 6; id += 2) {
    cam.nodes.push_back(MakeNode(id, 128, 0.5f));
  }
  for (int64_t id = 2 * kK + 6; id < 2 * kK + 6 + 40; id += 2) {
    cam.nodes.push_back(MakeNode(id, 128, 0.5f));
  }
  cam.next_id = cam.nodes.back().id.value() + 1;
  ASSERT_TRUE(store->WriteCheckpoint(snap, *log_id).ok());
  EXPECT_EQ(QueryInt("SELECT count(*) FROM gcs_positions"), 0);
  // What a fresh store reads back is `snap`, bit for bit.
  auto expect_read_back = [&](const char* when) {
    SCOPED_TRACE(when);
    auto fresh = Open();
    absl::StatusOr<engine::StoredMap> m = fresh->LoadMap(kMap);
    ASSERT_TRUE(m.ok()) << m.status();
    ASSERT_TRUE(m->checkpoint.has_value());
    ExpectSameSnapshot(snap, *m->checkpoint);
  };

  // Every cell moved, to values with odd bits.
  const engine::MapDelta all_moved =
      MoveEveryCell(snap, [](int64_t id) -> Eigen::Vector2d {
        switch (id % 4) {
          case 0:
            return {-0.0, std::numeric_limits<double>::denorm_min()};
          case 1:
            return {1e300, -1e-310};
          case 2:
            return {-std::numeric_limits<double>::infinity(), 0.1 * id};
          default:
            return {std::nextafter(0.3 * id, 1e9), -0.7 * id};
        }
      });
  ASSERT_TRUE(store->WriteCheckpointDelta(all_moved, *log_id).ok());
  // Camera chunks 0, 1, 2 and the sonar's chunk 0; the rows keep the
  // positions of the full checkpoint.
  EXPECT_EQ(QueryInt("SELECT count(*) FROM gcs_positions"), 4);
  EXPECT_EQ(QueryInt("SELECT count(*) FROM gcs_positions WHERE sensor = "
                     "'cam'"),
            3);
  EXPECT_EQ(QueryInt("SELECT count(*) FROM gcs_nodes WHERE sensor = 'cam' "
                     "AND id = 6 AND x = 0.6000000000000001"),
            1);
  expect_read_back("after every cell moved");

  // Then: cell 2 retrained (a changed cell with an entry in its chunk),
  // cell 5 and every cell of chunk 1 removed, the cells of chunk 2 moved
  // again, and two new cells (their rows hold their positions).
  engine::MapDelta d;
  d.id = kMap;
  for (const engine::SensorSnapshot& sensor : snap.sensors) {
    engine::SensorDelta& s = d.sensors.emplace_back();
    s.config = sensor.config;
    s.gcs.dimension = sensor.gcs.dimension;
    s.gcs.next_id = sensor.gcs.next_id;
    s.gcs.signals = sensor.gcs.signals;
    s.gcs.counter_scale = sensor.gcs.counter_scale;
  }
  gcs::GcsChanges& change = d.sensors[0].gcs;
  std::vector<gcs::Node> kept;
  for (gcs::Node& n : cam.nodes) {
    const int64_t id = n.id.value();
    if (id == 2) {
      n.position = {12.5, -0.0};
      n.win_count += 10;
      n.neighbours = {NodeId(0), NodeId(1)};
      change.changed.push_back(n);
    } else if (id == 5 || (id >= kK && id < 2 * kK)) {
      change.removed.push_back(n.id);
      continue;
    } else if (id >= 2 * kK) {
      n.position = {-3.25 * id, 1e-320};
      change.moved.emplace_back(n.id, n.position);
    }
    kept.push_back(n);
  }
  // New cells: one in chunk 2 (which has a chunk, but no entry for it),
  // one in chunk 3 (which has none).
  for (const int64_t id : {2 * kK + 7, 3 * kK + 1}) {
    kept.push_back(MakeNode(id, 128, 2.0f));
    kept.back().position = {-0.0, -1e-321 * id};
  }
  std::sort(kept.begin(), kept.end(),
            [](const gcs::Node& x, const gcs::Node& y) { return x.id < y.id; });
  for (const gcs::Node& n : kept) {
    if (n.id.value() == 2 * kK + 7 || n.id.value() == 3 * kK + 1) {
      change.changed.push_back(n);
    }
  }
  std::sort(change.changed.begin(), change.changed.end(),
            [](const gcs::Node& x, const gcs::Node& y) { return x.id < y.id; });
  cam.nodes = kept;
  cam.next_id = change.next_id = 3 * kK + 2;
  d.places.next_id = snap.next_place_id;
  d.vehicles = snap.vehicles;
  d.frames = snap.frames;
  d.loop_closure = snap.loop_closure;
  ASSERT_TRUE(store->WriteCheckpointDelta(d, *log_id).ok());
  // Chunk 1 was emptied (deleted); chunk 3 was not made.
  EXPECT_EQ(QueryInt("SELECT count(*) FROM gcs_positions WHERE sensor = "
                     "'cam' AND chunk IN (0, 2)"),
            2);
  EXPECT_EQ(QueryInt("SELECT count(*) FROM gcs_positions"), 3);
  expect_read_back("after changes, removals and moves");

  // A full checkpoint writes the positions into the rows again.
  ASSERT_TRUE(store->WriteCheckpoint(snap, *log_id).ok());
  EXPECT_EQ(QueryInt("SELECT count(*) FROM gcs_positions"), 0);
  expect_read_back("after a full checkpoint");
}

// A chunk naming a cell that has no row is damage.
TEST_P(MapStoreTest, PositionOfAMissingCellIsDataLoss) {
  {
    auto store = Open();
    CreateTestMap(*store);
    TestFrame f = MakeFrame(kMap, VehicleId("a"), 0);
    absl::StatusOr<int64_t> log_id =
        store->CommitFrame(kMap, f.frame, f.perceptions, f.result);
    ASSERT_TRUE(log_id.ok()) << log_id.status();
    engine::MapSnapshot snap = MakeSnapshot(*store->LoadMap(kMap));
    ASSERT_TRUE(store->WriteCheckpoint(snap, *log_id).ok());
    ASSERT_TRUE(store
                    ->WriteCheckpointDelta(
                        MoveEveryCell(snap,
                                      [](int64_t id) -> Eigen::Vector2d {
                                        return {1.0 * id, 2.0};
                                      }),
                        *log_id)
                    .ok());
  }
  ASSERT_TRUE(
      location_.Exec("DELETE FROM gcs_nodes WHERE sensor = 'cam' AND id = 5")
          .ok());
  auto store = Open();
  absl::StatusOr<engine::StoredMap> m = store->LoadMap(kMap);
  ASSERT_FALSE(m.ok());
  EXPECT_TRUE(absl::IsDataLoss(m.status())) << m.status();
  EXPECT_NE(m.status().message().find("position of missing node 5"),
            absl::string_view::npos)
      << m.status();
}

// stored_map_fuzzer: a damaged gcs_state.dimension made the load size
// every prototype by it (1.7e9 floats) before any blob was looked at.
TEST_P(MapStoreTest, CheckpointWithAnotherGcsDimensionIsDataLoss) {
  {
    auto store = Open();
    CreateTestMap(*store);
    TestFrame f = MakeFrame(kMap, VehicleId("a"), 0);
    absl::StatusOr<int64_t> log_id =
        store->CommitFrame(kMap, f.frame, f.perceptions, f.result);
    ASSERT_TRUE(log_id.ok()) << log_id.status();
    ASSERT_TRUE(
        store->WriteCheckpoint(MakeSnapshot(*store->LoadMap(kMap)), *log_id)
            .ok());
  }
  for (int64_t dimension : {int64_t{1702509133}, int64_t{-3}, int64_t{5}}) {
    ASSERT_TRUE(location_
                    .Exec(absl::StrCat("UPDATE gcs_state SET dimension = ",
                                       dimension, " WHERE sensor = 'cam'"))
                    .ok());
    auto store = Open();
    absl::StatusOr<engine::StoredMap> m = store->LoadMap(kMap);
    ASSERT_FALSE(m.ok()) << dimension;
    EXPECT_TRUE(absl::IsDataLoss(m.status())) << m.status();
    EXPECT_NE(m.status().message().find("gcs_state of sensor cam: dimension"),
              absl::string_view::npos)
        << m.status();
  }
}

TEST_P(MapStoreTest, CheckpointOfUnknownSensorOrBackwardsIsRefused) {
  auto store = Open();
  CreateTestMap(*store);
  std::vector<int64_t> ids;
  for (int i = 0; i < 3; ++i) {
    TestFrame f = MakeFrame(kMap, VehicleId("a"), i);
    ids.push_back(*store->CommitFrame(kMap, f.frame, f.perceptions, f.result));
  }
  engine::MapSnapshot snap = MakeSnapshot(*store->LoadMap(kMap));
  ASSERT_TRUE(store->WriteCheckpoint(snap, ids[1]).ok());
  EXPECT_TRUE(absl::IsFailedPrecondition(store->WriteCheckpoint(snap, ids[0])));
  EXPECT_TRUE(
      absl::IsFailedPrecondition(store->WriteCheckpoint(snap, ids[2] + 1)));
  snap.sensors[1].config.id = SensorId("never-added");
  EXPECT_TRUE(absl::IsFailedPrecondition(store->WriteCheckpoint(snap, ids[2])));
  // The refused checkpoints changed nothing.
  absl::StatusOr<engine::StoredMap> m = store->LoadMap(kMap);
  ASSERT_TRUE(m.ok());
  EXPECT_EQ(m->checkpoint_log_id, ids[1]);
  EXPECT_EQ(m->replay.size(), 1u);
}

void ExpectSameResult(const engine::IngestResult& w,
                      const engine::IngestResult& g) {
  EXPECT_EQ(g.sequence, w.sequence);
  EXPECT_EQ(g.placed, w.placed);
  EXPECT_TRUE(SameBits(g.odometry_pose.heading, w.odometry_pose.heading));
  EXPECT_EQ(g.odometry_pose.x, w.odometry_pose.x);
  EXPECT_EQ(g.corrected_pose.x, w.corrected_pose.x);
  EXPECT_EQ(g.corrected_pose.y, w.corrected_pose.y);
  EXPECT_EQ(g.corrected_pose.heading, w.corrected_pose.heading);
  EXPECT_EQ(g.odometry_ok, w.odometry_ok);
  EXPECT_EQ(g.keypoints, w.keypoints);
  EXPECT_EQ(g.odometry_matches, w.odometry_matches);
  EXPECT_EQ(g.odometry_inliers, w.odometry_inliers);
  EXPECT_EQ(g.localized, w.localized);
  EXPECT_EQ(g.localization_matches, w.localization_matches);
  EXPECT_EQ(g.localization_support, w.localization_support);
  EXPECT_EQ(g.localization_confidence, w.localization_confidence);
  EXPECT_EQ(g.nodes_added, w.nodes_added);
  EXPECT_EQ(g.nodes_removed, w.nodes_removed);
  EXPECT_EQ(g.node_count, w.node_count);
  EXPECT_EQ(g.place, w.place);
  EXPECT_EQ(g.revisit, w.revisit);
}

TEST_P(MapStoreTest, FrameLogPayloadsReplayAndCheckpointDropsThem) {
  std::vector<TestFrame> frames;
  std::vector<int64_t> ids;
  {
    auto store = Open();
    CreateTestMap(*store);
    for (int i = 0; i < 6; ++i) {
      // Odd sequences carry fractional descriptors (float32 storage).
      frames.push_back(MakeFrame(kMap, VehicleId(i < 3 ? "a" : "b"), i, 20, 128,
                                 /*uint8_able=*/i % 2 == 0));
      // Two frames carry a global search's cells (two per descriptor row).
      if (i == 1 || i == 4) {
        engine::GlobalCandidates found;
        std::vector<NodeId>& cells = found.cells.emplace_back();
        for (int row = 0; row < 20; ++row) {
          cells.push_back(NodeId(100 * i + row));
          cells.push_back(NodeId(row % 3 == 0 ? -1 : 200 * i + row));
        }
        frames.back().frame.global_candidates = found;
      }
      absl::StatusOr<int64_t> id =
          store->CommitFrame(kMap, frames.back().frame,
                             frames.back().perceptions, frames.back().result);
      ASSERT_TRUE(id.ok()) << id.status();
      ids.push_back(*id);
    }
  }
  EXPECT_TRUE(std::is_sorted(ids.begin(), ids.end()));
  auto store = Open();
  absl::StatusOr<engine::StoredMap> m = store->LoadMap(kMap);
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_TRUE(m->history.empty());
  ASSERT_EQ(m->replay.size(), 6u);
  for (size_t i = 0; i < frames.size(); ++i) {
    const engine::LoggedFrame& got = m->replay[i];
    const engine::FrameInput& want = frames[i].frame;
    EXPECT_EQ(got.log_id, ids[i]);
    EXPECT_EQ(got.frame.map, kMap);
    EXPECT_EQ(got.frame.vehicle, want.vehicle);
    EXPECT_EQ(got.frame.sequence, want.sequence);
    EXPECT_EQ(got.frame.timestamp_us, want.timestamp_us);
    ASSERT_EQ(got.frame.pose_prior.has_value(), want.pose_prior.has_value());
    if (want.pose_prior) {
      EXPECT_EQ(got.frame.pose_prior->y, want.pose_prior->y);
    }
    ASSERT_EQ(got.frame.observations.size(), 1u);
    const engine::SensorObservation& obs = got.frame.observations[0];
    EXPECT_EQ(obs.sensor, SensorId("cam"));
    EXPECT_TRUE(obs.image.empty());
    EXPECT_EQ(obs.altitude_m, want.observations[0].altitude_m);
    const auto& p = frames[i].perceptions[0].features;
    ASSERT_EQ(obs.descriptors.rows(), p.descriptors.rows());
    EXPECT_EQ(std::memcmp(obs.descriptors.data(), p.descriptors.data(),
                          p.descriptors.size() * 4),
              0);
    EXPECT_EQ(obs.keypoints, p.keypoints);
    EXPECT_EQ(got.frame.global_candidates, want.global_candidates) << i;
    ExpectSameResult(frames[i].result, got.result);
  }
  // uint8 payloads are a quarter of float ones (20 x 128 descriptors).
  const int64_t small =
      QueryInt("SELECT length(payload) FROM frames WHERE sequence = 0");
  const int64_t big =
      QueryInt("SELECT length(payload) FROM frames WHERE sequence = 1");
  EXPECT_LT(small, 20 * 128 + 400);
  EXPECT_GT(big, 20 * 128 * 4);

  // Checkpoint through the 4th frame: its payloads go, results stay.
  engine::MapSnapshot snap = MakeSnapshot(*m);
  ASSERT_TRUE(store->WriteCheckpoint(snap, ids[3]).ok());
  EXPECT_EQ(QueryInt("SELECT count(*) FROM frames WHERE payload IS NULL"), 4);
  // And so do their global search's cells: replay no longer needs them.
  EXPECT_EQ(QueryInt("SELECT count(*) FROM frames WHERE global_candidates IS "
                     "NOT NULL"),
            1);
  m = store->LoadMap(kMap);
  ASSERT_TRUE(m.ok()) << m.status();
  ASSERT_EQ(m->history.size(), 4u);
  for (int i = 0; i < 4; ++i) {
    EXPECT_EQ(m->history[i].first, frames[i].frame.vehicle);
    ExpectSameResult(frames[i].result, m->history[i].second);
  }
  ASSERT_EQ(m->replay.size(), 2u);
  EXPECT_EQ(m->replay[0].log_id, ids[4]);
  EXPECT_EQ(m->replay[1].frame.sequence, 5);
  EXPECT_EQ(m->replay[0].frame.global_candidates,
            frames[4].frame.global_candidates);
  // Trajectories are plain SQL.
  EXPECT_EQ(QueryInt("SELECT count(*) FROM frames WHERE vehicle = 'b' "
                     "AND corrected_x IS NOT NULL"),
            3);
}

TEST_P(MapStoreTest, RetryOfALoggedFrameIsAlreadyExistsAndNotDuplicated) {
  auto store = Open();
  CreateTestMap(*store);
  TestFrame f = MakeFrame(kMap, VehicleId("a"), 7);
  ASSERT_TRUE(store->CommitFrame(kMap, f.frame, f.perceptions, f.result).ok());
  TestFrame again = MakeFrame(kMap, VehicleId("a"), 7, 5);  // other content
  absl::StatusOr<int64_t> retry =
      store->CommitFrame(kMap, again.frame, again.perceptions, again.result);
  EXPECT_TRUE(absl::IsAlreadyExists(retry.status())) << retry.status();
  // The same sequence of another vehicle is a different frame.
  TestFrame other = MakeFrame(kMap, VehicleId("b"), 7);
  EXPECT_TRUE(
      store->CommitFrame(kMap, other.frame, other.perceptions, other.result)
          .ok());
  absl::StatusOr<engine::StoredMap> m = store->LoadMap(kMap);
  ASSERT_TRUE(m.ok());
  ASSERT_EQ(m->replay.size(), 2u);
  EXPECT_EQ(m->replay[0].frame.observations[0].descriptors.rows(), 50);
  // Bad calls store nothing either.
  TestFrame wrong = MakeFrame(MapId("elsewhere"), VehicleId("a"), 8);
  EXPECT_TRUE(absl::IsInvalidArgument(
      store->CommitFrame(kMap, wrong.frame, wrong.perceptions, wrong.result)
          .status()));
  EXPECT_TRUE(
      absl::IsNotFound(store
                           ->CommitFrame(MapId("elsewhere"), wrong.frame,
                                         wrong.perceptions, wrong.result)
                           .status()));
  f.frame.sequence = 9;
  f.perceptions.clear();
  EXPECT_TRUE(absl::IsInvalidArgument(
      store->CommitFrame(kMap, f.frame, f.perceptions, f.result).status()));
  EXPECT_EQ(store->LoadMap(kMap)->replay.size(), 2u);
}

// Runs and digests (schema version 3): a sequence is unique per run, and
// both come back with the result (history) and with the frame (replay).
TEST_P(MapStoreTest, RunsAndDigestsAreLogged) {
  auto store = Open();
  CreateTestMap(*store);
  std::vector<int64_t> ids;
  for (int64_t run : {0, 1}) {
    TestFrame f = MakeFrame(kMap, VehicleId("a"), 0);
    f.frame.run = run;
    f.result.run = run;
    f.frame.content_digest = f.result.content_digest =
        0xF000000000000000ull + run;  // above INT64_MAX: all 64 bits kept
    absl::StatusOr<int64_t> id =
        store->CommitFrame(kMap, f.frame, f.perceptions, f.result);
    ASSERT_TRUE(id.ok()) << id.status();
    ids.push_back(*id);
    absl::StatusOr<int64_t> again =
        store->CommitFrame(kMap, f.frame, f.perceptions, f.result);
    EXPECT_TRUE(absl::IsAlreadyExists(again.status())) << again.status();
  }
  TestFrame old = MakeFrame(kMap, VehicleId("a"), 1);  // no digest
  ASSERT_TRUE(
      store->CommitFrame(kMap, old.frame, old.perceptions, old.result).ok());
  absl::StatusOr<engine::StoredMap> m = store->LoadMap(kMap);
  ASSERT_TRUE(m.ok()) << m.status();
  ASSERT_EQ(m->replay.size(), 3u);
  for (int64_t run : {0, 1}) {
    const engine::LoggedFrame& f = m->replay[run];
    EXPECT_EQ(f.frame.run, run);
    EXPECT_EQ(f.result.run, run);
    EXPECT_EQ(f.frame.content_digest, 0xF000000000000000ull + run);
    EXPECT_EQ(f.result.content_digest, f.frame.content_digest);
  }
  EXPECT_FALSE(m->replay[2].frame.content_digest.has_value());
  ASSERT_TRUE(store->WriteCheckpoint(MakeSnapshot(*m), ids[1]).ok());
  m = store->LoadMap(kMap);
  ASSERT_TRUE(m.ok()) << m.status();
  ASSERT_EQ(m->history.size(), 2u);
  EXPECT_EQ(m->history[1].second.run, 1);
  EXPECT_EQ(m->history[1].second.content_digest, 0xF000000000000001ull);
}

TEST(SqliteStoreTest, BackupDuringWritesIsConsistent) {
  TempDir dir;
  auto store = OpenStore(dir.File("s.db"));
  CreateTestMap(*store);
  ASSERT_TRUE(store->CreateMap(MapId("other"), {}).ok());
  for (int i = 0; i < 20; ++i) {
    TestFrame f = MakeFrame(kMap, VehicleId("a"), i, 100);
    ASSERT_TRUE(
        store->CommitFrame(kMap, f.frame, f.perceptions, f.result).ok());
  }
  std::atomic<bool> stop{false};
  std::atomic<int> committed{0};
  std::thread writer([&] {
    for (int i = 20; !stop.load(); ++i) {
      TestFrame f = MakeFrame(kMap, VehicleId("a"), i, 100);
      if (store->CommitFrame(kMap, f.frame, f.perceptions, f.result).ok()) {
        committed.fetch_add(1);
      }
    }
  });
  while (committed.load() < 5) std::this_thread::yield();
  const int before = 20 + committed.load();
  const absl::Status full = store->Backup(dir.File("full.db"));
  const absl::Status one = store->BackupMap(kMap, dir.File("one.db"));
  const int during = committed.load();
  while (committed.load() < during + 5) std::this_thread::yield();
  stop = true;
  writer.join();
  ASSERT_TRUE(full.ok()) << full;
  ASSERT_TRUE(one.ok()) << one;
  EXPECT_TRUE(absl::IsAlreadyExists(store->Backup(dir.File("full.db"))));
  EXPECT_TRUE(absl::IsNotFound(store->BackupMap(MapId("x"), dir.File("x.db"))));
  EXPECT_FALSE(std::filesystem::exists(dir.File("x.db")));

  for (const char* name : {"full.db", "one.db"}) {
    absl::StatusOr<Database> db = Database::Open(dir.File(name), {});
    ASSERT_TRUE(db.ok());
    EXPECT_EQ(*db->QueryTexts("PRAGMA integrity_check"),
              std::vector<std::string>{"ok"});
    EXPECT_TRUE(db->QueryTexts("PRAGMA foreign_key_check")->empty());
    const int64_t n = *db->QueryInt("SELECT count(*) FROM frames");
    EXPECT_GE(n, before) << name;
    // Consistent: the frames are a gap-free prefix of the sequence.
    EXPECT_EQ(*db->QueryInt("SELECT max(sequence) + 1 FROM frames"), n);
  }
  auto one_store = OpenStore(dir.File("one.db"));
  EXPECT_EQ(*one_store->ListMaps(), std::vector<MapId>{kMap});
  absl::StatusOr<engine::StoredMap> m = one_store->LoadMap(kMap);
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(m->sensors.size(), 2u);
  EXPECT_GE(m->replay.size(), static_cast<size_t>(before));
  auto full_store = OpenStore(dir.File("full.db"));
  EXPECT_EQ(full_store->ListMaps()->size(), 2u);
}

TEST_P(MapStoreTest, ConcurrentCallsForDifferentMaps) {
  auto store = Open();
  std::vector<std::thread> threads;
  for (int t = 0; t < 4; ++t) {
    threads.emplace_back([&, t] {
      const MapId map(absl::StrCat("m", t));
      ASSERT_TRUE(store->CreateMap(map, {}).ok());
      for (int i = 0; i < 25; ++i) {
        TestFrame f = MakeFrame(map, VehicleId("v"), i, 10);
        ASSERT_TRUE(
            store->CommitFrame(map, f.frame, f.perceptions, f.result).ok());
        if (i % 10 == 0) {
          ASSERT_TRUE(store->LoadMap(map).ok());
        }
      }
    });
  }
  for (std::thread& t : threads) t.join();
  for (int t = 0; t < 4; ++t) {
    EXPECT_EQ(store->LoadMap(MapId(absl::StrCat("m", t)))->replay.size(), 25u);
  }
}

}  // namespace
}  // namespace topomap::storage
