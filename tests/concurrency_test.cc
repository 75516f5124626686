// Eight vehicles stream 200 frames each into one map at once while a
// console watches and another plans. Descriptor frames with pose priors
// (not JPEGs, whose SIFT would take minutes on two cores) keep this to a
// few seconds.
#include <gtest/gtest.h>

#include <atomic>
#include <map>
#include <set>
#include <thread>

#include "tests/server_process.h"
#include "tests/test_scene.h"

namespace topomap::tests {
namespace {

constexpr int kVehicles = 8;
constexpr int kFrames = 200;

TEST(ConcurrencyTest, EightVehiclesOneMapWatchedAndPlanned) {
  auto started = ServerProcess::Start();
  ASSERT_TRUE(started.ok()) << started.status();
  std::unique_ptr<ServerProcess> server = *std::move(started);
  auto maps = v1::MapService::NewStub(server->channel());
  v1::CreateMapResponse created;
  ASSERT_TRUE(
      maps->CreateMap(Ctx().get(), TestScene::NewMap("reef"), &created).ok());

  // The console: every change until the map is deleted.
  auto inspect = v1::InspectionService::NewStub(server->NewChannel());
  grpc::ClientContext watch_ctx;
  v1::WatchMapRequest w;
  w.set_map_id("reef");
  auto watch = inspect->WatchMap(&watch_ctx, w);
  watch->WaitForInitialMetadata();
  std::vector<v1::MapChange> seen;
  std::thread console([&] {
    v1::MapChange c;
    while (watch->Read(&c) && !c.map_deleted()) seen.push_back(c);
  });

  // The planner: paths along a vehicle's lane while mapping.
  std::atomic<bool> mapping_done{false};
  std::atomic<int> plans_ok{0};
  std::thread planner([&] {
    auto nav = v1::NavigationService::NewStub(server->NewChannel());
    // Until mapping is done and at least one plan succeeded: on a loaded
    // machine the vehicles may finish before the first place exists for
    // the planner, and the test waits on that event rather than on time.
    for (int tries = 0; (!mapping_done || plans_ok == 0) && tries < 3000;
         ++tries) {
      v1::PlanPathRequest p;
      p.set_map_id("reef");
      // Along the first vehicle's own lane: the lanes are 0.3 m apart and
      // the sonar's random signatures localise nowhere, so only odometry
      // edges join places, and a path between lanes does not exist.
      p.mutable_from()->set_vehicle_id("auv0");
      p.mutable_to()->mutable_position()->set_x(2.0);
      p.mutable_to()->mutable_position()->set_y(0.5);
      v1::PlanPathResponse r;
      if (nav->PlanPath(Ctx().get(), p, &r).ok() && r.place_ids_size() > 0) {
        ++plans_ok;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
  });

  // Vehicles: lanes 0.3 m apart, 5 cm steps, each its own stream.
  std::vector<std::vector<v1::IngestAck>> acks(kVehicles);
  std::vector<grpc::Status> finished(kVehicles);
  std::vector<std::thread> vehicles;
  for (int v = 0; v < kVehicles; ++v) {
    vehicles.emplace_back([&, v] {
      auto mapping = v1::MappingService::NewStub(server->NewChannel());
      grpc::ClientContext ctx;
      auto stream = mapping->IngestStream(&ctx);
      std::mt19937 rng(100 + v);
      std::thread reader([&] {
        v1::IngestAck a;
        while (stream->Read(&a)) acks[v].push_back(a);
      });
      for (int i = 0; i < kFrames; ++i) {
        stream->Write(TestScene::SonarFrame(
            "reef", "auv" + std::to_string(v), i,
            Pose2d{0.5 + 0.05 * i, 0.5 + 0.3 * v, 0.0}, rng));
      }
      stream->WritesDone();
      reader.join();
      finished[v] = stream->Finish();
    });
  }
  for (auto& t : vehicles) t.join();
  mapping_done = true;
  planner.join();

  // Every frame acknowledged exactly once, in order, successfully.
  int place_acks = 0;
  std::set<int64_t> places_from_acks;
  for (int v = 0; v < kVehicles; ++v) {
    EXPECT_TRUE(finished[v].ok()) << finished[v].error_message();
    ASSERT_EQ(acks[v].size(), static_cast<size_t>(kFrames)) << "vehicle " << v;
    for (int i = 0; i < kFrames; ++i) {
      EXPECT_EQ(acks[v][i].sequence(), i);
      EXPECT_EQ(acks[v][i].code(), 0) << acks[v][i].message();
      EXPECT_FALSE(acks[v][i].result().duplicate());
      if (acks[v][i].result().place_id() != 0) {
        ++place_acks;
        places_from_acks.insert(acks[v][i].result().place_id());
      }
    }
  }
  EXPECT_EQ(places_from_acks.size(), static_cast<size_t>(place_acks));
  EXPECT_GT(plans_ok.load(), 0);

  // The graph afterwards: consistent counts, edges between known places.
  v1::DescribeMapRequest d;
  d.set_map_id("reef");
  v1::MapDescription desc;
  ASSERT_TRUE(maps->DescribeMap(Ctx().get(), d, &desc).ok());
  EXPECT_EQ(desc.frames(), kVehicles * kFrames);
  EXPECT_EQ(desc.places(), place_acks);
  EXPECT_EQ(desc.vehicles_size(), kVehicles);
  grpc::ClientContext graph_ctx;
  v1::GetMapGraphRequest g;
  g.set_map_id("reef");
  auto graph = inspect->GetMapGraph(&graph_ctx, g);
  std::set<int64_t> place_ids;
  std::vector<v1::PlaceEdgeMsg> edges;
  int nodes = 0;
  v1::MapGraphPage page;
  while (graph->Read(&page)) {
    for (const auto& p : page.places()) place_ids.insert(p.place_id());
    for (const auto& e : page.edges()) edges.push_back(e);
    nodes += page.nodes_size();
  }
  ASSERT_TRUE(graph->Finish().ok());
  EXPECT_EQ(place_ids, places_from_acks);
  EXPECT_EQ(static_cast<int>(edges.size()), desc.place_edges());
  EXPECT_EQ(nodes, desc.nodes());
  for (const auto& e : edges) {
    EXPECT_TRUE(place_ids.count(e.a()) && place_ids.count(e.b()));
    EXPECT_GT(e.weight(), 0.0);
  }

  // The watch saw every frame once, each vehicle's in order, and every
  // place and edge.
  v1::DeleteMapRequest del;
  del.set_map_id("reef");
  v1::DeleteMapResponse deleted;
  ASSERT_TRUE(maps->DeleteMap(Ctx().get(), del, &deleted).ok());
  console.join();
  EXPECT_TRUE(watch->Finish().ok());
  ASSERT_EQ(seen.size(), static_cast<size_t>(kVehicles * kFrames));
  std::map<std::string, int64_t> next;
  std::set<int64_t> watched_places;
  size_t watched_edges = 0;
  for (const auto& c : seen) {
    EXPECT_EQ(c.sequence(), next[c.vehicle_id()]++);
    if (c.has_place_added()) watched_places.insert(c.place_added().place_id());
    watched_edges += c.edges_added_size();
  }
  EXPECT_EQ(watched_places, places_from_acks);
  EXPECT_EQ(watched_edges, edges.size());
  EXPECT_EQ(server->Stop(), 0);
}

}  // namespace
}  // namespace topomap::tests
