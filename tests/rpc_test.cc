// Every rpc of topomap.v1 against the real topomapd, results checked.
#include <gtest/gtest.h>

#include <cmath>
#include <thread>

#include "tests/server_process.h"
#include "tests/test_scene.h"

namespace topomap::tests {
namespace {

class RpcTest : public ::testing::Test {
 protected:
  void SetUp() override {
    auto s = ServerProcess::Start();
    ASSERT_TRUE(s.ok()) << s.status();
    server_ = *std::move(s);
    maps_ = v1::MapService::NewStub(server_->channel());
    mapping_ = v1::MappingService::NewStub(server_->channel());
    nav_ = v1::NavigationService::NewStub(server_->channel());
    inspect_ = v1::InspectionService::NewStub(server_->channel());
    backup_ = v1::BackupService::NewStub(server_->channel());
  }
  void TearDown() override {
    if (server_) {
      EXPECT_EQ(server_->Stop(), 0) << server_->Log();
    }
  }

  // 12 camera frames along +x from (1.5, 1.5), 6 cm apart: three places.
  void BuildMap(const std::string& map) {
    v1::CreateMapResponse created;
    ASSERT_TRUE(
        maps_->CreateMap(Ctx().get(), TestScene::NewMap(map), &created).ok());
    const TestScene& scene = TestScene::Get();
    for (int i = 0; i < 12; ++i) {
      v1::IngestFrameResponse r;
      grpc::Status s = mapping_->IngestFrame(
          Ctx().get(),
          scene.ImageFrame(map, "auv1", i, Pose2d{1.5 + 0.06 * i, 1.5, 0.0}),
          &r);
      ASSERT_TRUE(s.ok()) << s.error_message();
      ASSERT_EQ(r.result().sequence(), i);
      ASSERT_TRUE(r.result().placed());
    }
  }

  std::unique_ptr<ServerProcess> server_;
  std::unique_ptr<v1::MapService::Stub> maps_;
  std::unique_ptr<v1::MappingService::Stub> mapping_;
  std::unique_ptr<v1::NavigationService::Stub> nav_;
  std::unique_ptr<v1::InspectionService::Stub> inspect_;
  std::unique_ptr<v1::BackupService::Stub> backup_;
};

TEST_F(RpcTest, MapsAndSensors) {
  v1::CreateMapResponse created;
  ASSERT_TRUE(
      maps_->CreateMap(Ctx().get(), TestScene::NewMap("reef"), &created).ok());
  EXPECT_EQ(created.map().map_id(), "reef");
  ASSERT_EQ(created.map().sensors_size(), 2);
  EXPECT_EQ(created.map().sensors(1).spec().descriptor_dimension(),
            TestScene::kSonarDim);
  EXPECT_EQ(created.map().nodes(), 0);

  v1::CreateMapResponse again;
  EXPECT_EQ(maps_->CreateMap(Ctx().get(), TestScene::NewMap("reef"), &again)
                .error_code(),
            grpc::StatusCode::ALREADY_EXISTS);

  v1::AddSensorRequest add;
  add.set_map_id("reef");
  add.mutable_sensor()->set_sensor_id("laser");
  add.mutable_sensor()->set_kind(v1::SENSOR_KIND_DESCRIPTORS);
  add.mutable_sensor()->set_descriptor_dimension(8);
  add.mutable_sensor()->set_trust(0.3);
  v1::AddSensorResponse added;
  ASSERT_TRUE(maps_->AddSensor(Ctx().get(), add, &added).ok());
  EXPECT_EQ(maps_->AddSensor(Ctx().get(), add, &added).error_code(),
            grpc::StatusCode::ALREADY_EXISTS);

  ASSERT_TRUE(
      maps_->CreateMap(Ctx().get(), TestScene::NewMap("wreck"), &created).ok());
  v1::ListMapsResponse list;
  ASSERT_TRUE(maps_->ListMaps(Ctx().get(), {}, &list).ok());
  ASSERT_EQ(list.map_ids_size(), 2);
  EXPECT_EQ(list.map_ids(0), "reef");
  EXPECT_EQ(list.map_ids(1), "wreck");

  v1::DescribeMapRequest d;
  d.set_map_id("reef");
  v1::MapDescription desc;
  ASSERT_TRUE(maps_->DescribeMap(Ctx().get(), d, &desc).ok());
  ASSERT_EQ(desc.sensors_size(), 3);
  EXPECT_EQ(desc.sensors(2).spec().sensor_id(), "laser");
  EXPECT_DOUBLE_EQ(desc.sensors(2).spec().trust(), 0.3);

  v1::DeleteMapRequest del;
  del.set_map_id("wreck");
  v1::DeleteMapResponse deleted;
  ASSERT_TRUE(maps_->DeleteMap(Ctx().get(), del, &deleted).ok());
  EXPECT_EQ(maps_->DeleteMap(Ctx().get(), del, &deleted).error_code(),
            grpc::StatusCode::NOT_FOUND);
  ASSERT_TRUE(maps_->ListMaps(Ctx().get(), {}, &list).ok());
  EXPECT_EQ(list.map_ids_size(), 1);
}

TEST_F(RpcTest, IngestLocalizePlanAndInspect) {
  ASSERT_NO_FATAL_FAILURE(BuildMap("reef"));
  v1::DescribeMapRequest d;
  d.set_map_id("reef");
  v1::MapDescription desc;
  ASSERT_TRUE(maps_->DescribeMap(Ctx().get(), d, &desc).ok());
  EXPECT_EQ(desc.frames(), 12);
  EXPECT_GT(desc.nodes(), 50);
  EXPECT_GE(desc.places(), 2);
  EXPECT_EQ(desc.place_edges(), desc.places() - 1);  // one vehicle, a line
  ASSERT_EQ(desc.vehicles_size(), 1);
  EXPECT_EQ(desc.vehicles(0).last_sequence(), 11);
  // The first vehicle on an empty map defines the map frame (its first
  // pose is the origin); the odometry follows the true path, 0.66 m along
  // x, to a few cm.
  EXPECT_NEAR(desc.vehicles(0).pose().x(), 0.66, 0.05);
  EXPECT_NEAR(desc.vehicles(0).pose().y(), 0.0, 0.05);

  // Localise an unseen view in the middle of the mapped strip.
  const TestScene& scene = TestScene::Get();
  v1::LocalizeRequest loc;
  loc.set_map_id("reef");
  *loc.add_observations() =
      scene.CameraObservation(Pose2d{1.5 + 0.33, 1.52, 0.0});
  v1::LocalizeResponse where;
  grpc::Status s = nav_->Localize(Ctx().get(), loc, &where);
  ASSERT_TRUE(s.ok()) << s.error_message();
  EXPECT_NEAR(where.pose().x(), 0.33, 0.05);
  EXPECT_NEAR(where.pose().y(), 0.02, 0.05);
  EXPECT_GT(where.confidence(), 0.0);
  EXPECT_GT(where.supporting_matches(), 5);
  EXPECT_GT(where.nearest_place_id(), 0);
  // Localising changed nothing.
  v1::MapDescription after;
  ASSERT_TRUE(maps_->DescribeMap(Ctx().get(), d, &after).ok());
  EXPECT_EQ(after.nodes(), desc.nodes());
  EXPECT_EQ(after.frames(), desc.frames());

  // Paths: place to place with both algorithms, the same cost.
  v1::PlanPathRequest plan;
  plan.set_map_id("reef");
  plan.mutable_from()->set_place_id(1);
  plan.mutable_to()->set_place_id(desc.places());
  plan.set_algorithm(v1::PLAN_ALGORITHM_DIJKSTRA);
  v1::PlanPathResponse dij, astar;
  ASSERT_TRUE(nav_->PlanPath(Ctx().get(), plan, &dij).ok());
  plan.set_algorithm(v1::PLAN_ALGORITHM_ASTAR);
  ASSERT_TRUE(nav_->PlanPath(Ctx().get(), plan, &astar).ok());
  EXPECT_EQ(dij.place_ids_size(), desc.places());
  EXPECT_EQ(dij.place_ids(0), 1);
  EXPECT_NEAR(dij.cost(), astar.cost(), 1e-9);
  EXPECT_GT(dij.cost(), 0.25);
  EXPECT_LE(astar.nodes_expanded(), dij.nodes_expanded());
  EXPECT_EQ(dij.algorithm(), v1::PLAN_ALGORITHM_DIJKSTRA);
  EXPECT_EQ(dij.positions_size(), dij.place_ids_size());
  // From the vehicle's pose to a position, and to a visual goal.
  plan.mutable_from()->set_vehicle_id("auv1");
  plan.mutable_to()->mutable_position()->set_x(0.0);
  plan.mutable_to()->mutable_position()->set_y(0.0);
  v1::PlanPathResponse back;
  ASSERT_TRUE(nav_->PlanPath(Ctx().get(), plan, &back).ok());
  EXPECT_EQ(back.place_ids(back.place_ids_size() - 1), 1);
  EXPECT_NEAR(back.cost(), dij.cost(), 1e-9);
  plan.mutable_from()->set_place_id(desc.places());
  *plan.mutable_to()->mutable_visual()->add_observations() =
      scene.CameraObservation(Pose2d{1.52, 1.5, 0.0});
  v1::PlanPathResponse visual;
  s = nav_->PlanPath(Ctx().get(), plan, &visual);
  ASSERT_TRUE(s.ok()) << s.error_message();
  EXPECT_EQ(visual.place_ids(visual.place_ids_size() - 1), 1);

  // The graph in small pages: every place, edge and node exactly once.
  v1::GetMapGraphRequest g;
  g.set_map_id("reef");
  g.set_page_size(7);
  g.set_include_trajectories(true);
  auto graph_ctx = Ctx();  // must outlive the reader
  auto reader = inspect_->GetMapGraph(graph_ctx.get(), g);
  v1::MapGraphPage page;
  int pages = 0, places = 0, edges = 0, nodes = 0, points = 0;
  bool last = false;
  while (reader->Read(&page)) {
    EXPECT_EQ(page.page(), pages++);
    places += page.places_size();
    edges += page.edges_size();
    nodes += page.nodes_size();
    for (const auto& v : page.vehicles()) points += v.trajectory_size();
    last = page.last();
  }
  ASSERT_TRUE(reader->Finish().ok());
  EXPECT_TRUE(last);
  EXPECT_EQ(places, desc.places());
  EXPECT_EQ(edges, desc.place_edges());
  EXPECT_EQ(nodes, desc.nodes());
  EXPECT_EQ(points, 12);
  EXPECT_GT(pages, (places + edges + nodes) / 7);
}

TEST_F(RpcTest, StreamAcksEveryFrameInOrderAndWatchSeesThem) {
  v1::CreateMapResponse created;
  ASSERT_TRUE(
      maps_->CreateMap(Ctx().get(), TestScene::NewMap("reef"), &created).ok());
  // A console watching.
  auto watch_ctx = Ctx();
  v1::WatchMapRequest w;
  w.set_map_id("reef");
  auto watch = inspect_->WatchMap(watch_ctx.get(), w);
  watch->WaitForInitialMetadata();  // subscribed from here on

  std::mt19937 rng(7);
  auto ctx = Ctx();
  auto stream = mapping_->IngestStream(ctx.get());
  constexpr int kFrames = 20;
  for (int i = 0; i < kFrames; ++i) {
    ASSERT_TRUE(stream->Write(TestScene::SonarFrame(
        "reef", "auv1", i, Pose2d{1.0 + 0.1 * i, 1.0, 0.0}, rng)));
  }
  // A bad frame in the middle of the stream gets an error ack only.
  v1::IngestFrameRequest bad =
      TestScene::SonarFrame("reef", "", kFrames, Pose2d{0, 0, 0}, rng);
  ASSERT_TRUE(stream->Write(bad));
  ASSERT_TRUE(stream->WritesDone());
  v1::IngestAck ack;
  int acks = 0, places = 0;
  while (stream->Read(&ack)) {
    if (acks < kFrames) {
      EXPECT_EQ(ack.sequence(), acks);
      EXPECT_EQ(ack.code(), 0) << ack.message();
      if (ack.result().place_id() != 0) ++places;
    } else {
      EXPECT_EQ(ack.code(), grpc::StatusCode::INVALID_ARGUMENT);
      EXPECT_NE(ack.message().find("vehicle_id"), std::string::npos);
    }
    ++acks;
  }
  ASSERT_TRUE(stream->Finish().ok());
  EXPECT_EQ(acks, kFrames + 1);
  EXPECT_GE(places, 5);

  // The watch stream has every frame, in order, with its place.
  v1::MapChange change;
  int seen_places = 0;
  for (int i = 0; i < kFrames; ++i) {
    ASSERT_TRUE(watch->Read(&change));
    EXPECT_EQ(change.sequence(), i);
    EXPECT_EQ(change.vehicle_id(), "auv1");
    EXPECT_NEAR(change.vehicle_pose().x(), 1.0 + 0.1 * i, 1e-6);
    if (change.has_place_added()) ++seen_places;
  }
  EXPECT_EQ(seen_places, places);
  // Deleting the map ends the watch with a map_deleted change.
  v1::DeleteMapRequest del;
  del.set_map_id("reef");
  v1::DeleteMapResponse deleted;
  ASSERT_TRUE(maps_->DeleteMap(Ctx().get(), del, &deleted).ok());
  ASSERT_TRUE(watch->Read(&change));
  EXPECT_TRUE(change.map_deleted());
  EXPECT_FALSE(watch->Read(&change));
  EXPECT_TRUE(watch->Finish().ok());
}

TEST_F(RpcTest, Backup) {
  ASSERT_NO_FATAL_FAILURE(BuildMap("reef"));
  // Server-side backups are off without --backup-dir (hardening_test's
  // BackupTest covers them); DownloadBackup works.
  v1::BackupMapRequest b;
  b.set_map_id("reef");
  b.set_name("reef-backup.db");
  v1::BackupMapResponse written;
  grpc::Status s = backup_->BackupMap(Ctx().get(), b, &written);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_NE(s.error_message().find("--backup-dir"), std::string::npos);
#if TOPOMAP_TESTS_HAVE_STORAGE
  v1::DownloadBackupRequest dl;
  dl.set_map_id("reef");
  dl.set_chunk_bytes(4096);
  auto dl_ctx = Ctx();
  auto reader = backup_->DownloadBackup(dl_ctx.get(), dl);
  v1::BackupChunk chunk;
  int64_t got = 0, total = -1;
  bool last = false;
  while (reader->Read(&chunk)) {
    EXPECT_EQ(chunk.offset(), got);
    got += chunk.data().size();
    total = chunk.total_bytes();
    last = chunk.last();
  }
  ASSERT_TRUE(reader->Finish().ok());
  EXPECT_TRUE(last);
  EXPECT_EQ(got, total);
  EXPECT_GT(got, 4096);
#endif
}

}  // namespace
}  // namespace topomap::tests
