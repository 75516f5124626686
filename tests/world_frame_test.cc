// MapOptions.world_frame against the real topomapd: one map in the image
// frame, one in ENU (REP-103), the same camera frames ingested into both
// with the same pose priors, each expressed in its map's frame. Every
// answer (IngestResult, the watch stream, Localize, a path to a position,
// GetMapGraph, a TUM export, DescribeMap, after a restart too) must be the
// same pose in the other frame: ENU x = x, y = -y, heading = -heading.
#include <gtest/gtest.h>

#include <cmath>
#include <sstream>
#include <string>
#include <vector>

#include "client/map_export.h"
#include "tests/server_process.h"
#include "tests/test_scene.h"

namespace topomap::tests {
namespace {

constexpr int kFrames = 14;
// Both maps see the same frames and, once converted, the same priors: the
// engine's answers are the same bit for bit; the tolerance only absorbs a
// wrap of the heading at +-pi.
constexpr double kEps = 1e-9;

// The true pose of frame i in the image frame (the synthetic seabed's):
// a gentle curve, so that positions and headings are all non-zero.
Pose2d TruePose(int i) {
  return Pose2d{1.5 + 0.06 * i, 1.4 + 0.02 * i, 0.25 + 0.01 * i};
}

Pose2d ToEnu(const Pose2d& p) { return {p.x, -p.y, WrapAngle(-p.heading)}; }

double AngleDiff(double a, double b) { return std::remainder(a - b, 2 * M_PI); }

// `enu` is `image` expressed in ENU.
void ExpectMirrored(const v1::Pose2d& image, const v1::Pose2d& enu,
                    const std::string& what) {
  EXPECT_NEAR(enu.x(), image.x(), kEps) << what;
  EXPECT_NEAR(enu.y(), -image.y(), kEps) << what;
  EXPECT_NEAR(AngleDiff(enu.heading(), -image.heading()), 0.0, kEps) << what;
  EXPECT_GT(enu.heading(), -M_PI - 1e-12) << what;  // wrapped: (-pi, pi]
  EXPECT_LE(enu.heading(), M_PI + 1e-12) << what;
}

void ExpectMirrored(const v1::Point2d& image, const v1::Point2d& enu,
                    const std::string& what) {
  EXPECT_NEAR(enu.x(), image.x(), kEps) << what;
  EXPECT_NEAR(enu.y(), -image.y(), kEps) << what;
}

class WorldFrameTest : public ::testing::Test {
 protected:
  void SetUp() override {
    auto s = ServerProcess::Start();
    ASSERT_TRUE(s.ok()) << s.status();
    server_ = *std::move(s);
    Connect();
  }
  void TearDown() override {
    if (server_) {
      EXPECT_EQ(server_->Stop(), 0) << server_->Log();
    }
  }
  void Connect() {
    maps_ = v1::MapService::NewStub(server_->channel());
    mapping_ = v1::MappingService::NewStub(server_->channel());
    nav_ = v1::NavigationService::NewStub(server_->channel());
    inspect_ = v1::InspectionService::NewStub(server_->channel());
  }

  v1::MapDescription Describe(const std::string& map) {
    v1::DescribeMapRequest d;
    d.set_map_id(map);
    v1::MapDescription desc;
    grpc::Status s = maps_->DescribeMap(Ctx().get(), d, &desc);
    EXPECT_TRUE(s.ok()) << s.error_message();
    return desc;
  }

  client::MapGraph Graph(const std::string& map) {
    v1::GetMapGraphRequest g;
    g.set_map_id(map);
    g.set_include_trajectories(true);
    auto ctx = Ctx();
    auto reader = inspect_->GetMapGraph(ctx.get(), g);
    client::MapGraph out;
    v1::MapGraphPage page;
    while (reader->Read(&page)) {
      for (auto& p : page.places()) out.places.push_back(p);
      for (auto& e : page.edges()) out.edges.push_back(e);
      for (auto& n : page.nodes()) out.nodes.push_back(n);
      for (auto& v : page.vehicles()) out.vehicles.push_back(v);
    }
    grpc::Status s = reader->Finish();
    EXPECT_TRUE(s.ok()) << s.error_message();
    return out;
  }

  v1::LocalizeResponse Localize(const std::string& map, double heading_prior) {
    v1::LocalizeRequest loc;
    loc.set_map_id(map);
    *loc.add_observations() = TestScene::Get().CameraObservation(
        Pose2d{1.5 + 0.33, 1.4 + 0.12, 0.31});
    loc.set_heading_prior(heading_prior);
    v1::LocalizeResponse where;
    grpc::Status s = nav_->Localize(Ctx().get(), loc, &where);
    EXPECT_TRUE(s.ok()) << map << ": " << s.error_message();
    return where;
  }

  std::unique_ptr<ServerProcess> stopped_;  // the first, after a restart
  std::unique_ptr<ServerProcess> server_;
  std::unique_ptr<v1::MapService::Stub> maps_;
  std::unique_ptr<v1::MappingService::Stub> mapping_;
  std::unique_ptr<v1::NavigationService::Stub> nav_;
  std::unique_ptr<v1::InspectionService::Stub> inspect_;
};

TEST_F(WorldFrameTest, EveryAnswerIsTheSamePoseInTheOtherFrame) {
  // The two maps; the image one leaves the option unset (the default).
  v1::CreateMapRequest image_req = TestScene::NewMap("img");
  v1::CreateMapRequest enu_req = TestScene::NewMap("enu");
  enu_req.mutable_options()->set_world_frame(v1::WORLD_FRAME_ENU);
  v1::CreateMapResponse created;
  ASSERT_TRUE(maps_->CreateMap(Ctx().get(), image_req, &created).ok());
  EXPECT_EQ(created.map().options().world_frame(), v1::WORLD_FRAME_IMAGE);
  ASSERT_TRUE(maps_->CreateMap(Ctx().get(), enu_req, &created).ok());
  EXPECT_EQ(created.map().options().world_frame(), v1::WORLD_FRAME_ENU);
  // An unknown frame is refused, naming the field.
  v1::CreateMapRequest bad = TestScene::NewMap("bad");
  bad.mutable_options()->set_world_frame(static_cast<v1::WorldFrame>(9));
  grpc::Status refused = maps_->CreateMap(Ctx().get(), bad, &created);
  EXPECT_EQ(refused.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(refused.error_message().find("options.world_frame"),
            std::string::npos)
      << refused.error_message();

  // Watchers of both maps, subscribed before the first frame.
  v1::WatchMapRequest w;
  w.set_map_id("img");
  auto watch_img_ctx = Ctx();
  auto watch_img = inspect_->WatchMap(watch_img_ctx.get(), w);
  w.set_map_id("enu");
  auto watch_enu_ctx = Ctx();
  auto watch_enu = inspect_->WatchMap(watch_enu_ctx.get(), w);
  watch_img->WaitForInitialMetadata();
  watch_enu->WaitForInitialMetadata();

  // The same frames, the same priors, each in its map's frame.
  const TestScene& scene = TestScene::Get();
  std::vector<v1::IngestResult> image_results, enu_results;
  for (int i = 0; i < kFrames; ++i) {
    const Pose2d truth = TruePose(i);
    for (const std::string map : {"img", "enu"}) {
      v1::IngestFrameRequest r = scene.ImageFrame(map, "auv1", i, truth);
      const Pose2d prior = map == "enu" ? ToEnu(truth) : truth;
      r.mutable_frame()->mutable_pose_prior()->set_x(prior.x);
      r.mutable_frame()->mutable_pose_prior()->set_y(prior.y);
      r.mutable_frame()->mutable_pose_prior()->set_heading(prior.heading);
      v1::IngestFrameResponse out;
      grpc::Status s = mapping_->IngestFrame(Ctx().get(), r, &out);
      ASSERT_TRUE(s.ok()) << map << " frame " << i << ": " << s.error_message();
      (map == "enu" ? enu_results : image_results).push_back(out.result());
    }
  }
  for (int i = 0; i < kFrames; ++i) {
    const std::string what = "frame " + std::to_string(i);
    const v1::IngestResult& a = image_results[i];
    const v1::IngestResult& b = enu_results[i];
    ASSERT_TRUE(a.placed()) << what;
    EXPECT_EQ(a.place_id(), b.place_id()) << what;
    ExpectMirrored(a.corrected_pose(), b.corrected_pose(), what);
    ExpectMirrored(a.odometry_pose(), b.odometry_pose(), what);
  }
  // The priors were taken in each map's frame: the image map's last pose
  // is the true one (to the localisation's few cm), and ENU's is that
  // pose mirrored, not the same numbers.
  const Pose2d last = TruePose(kFrames - 1);
  EXPECT_NEAR(image_results.back().corrected_pose().x(), last.x, 0.05);
  EXPECT_NEAR(image_results.back().corrected_pose().y(), last.y, 0.05);
  EXPECT_NEAR(image_results.back().corrected_pose().heading(), last.heading,
              0.05);
  EXPECT_NEAR(enu_results.back().corrected_pose().y(), -last.y, 0.05);
  EXPECT_NEAR(enu_results.back().corrected_pose().heading(), -last.heading,
              0.05);

  // The watch streams: each change's pose and new place.
  for (int i = 0; i < kFrames; ++i) {
    v1::MapChange a, b;
    ASSERT_TRUE(watch_img->Read(&a)) << i;
    ASSERT_TRUE(watch_enu->Read(&b)) << i;
    ASSERT_EQ(a.sequence(), i);
    ASSERT_EQ(b.sequence(), i);
    ExpectMirrored(a.vehicle_pose(), b.vehicle_pose(),
                   "change " + std::to_string(i));
    ASSERT_EQ(a.has_place_added(), b.has_place_added()) << i;
    if (a.has_place_added()) {
      ExpectMirrored(a.place_added().pose(), b.place_added().pose(),
                     "change's place " + std::to_string(i));
    }
  }
  watch_img_ctx->TryCancel();
  watch_enu_ctx->TryCancel();
  (void)watch_img->Finish();
  (void)watch_enu->Finish();

  // DescribeMap reports each map's frame, and its vehicle's pose in it.
  const v1::MapDescription image_desc = Describe("img");
  const v1::MapDescription enu_desc = Describe("enu");
  EXPECT_EQ(image_desc.options().world_frame(), v1::WORLD_FRAME_IMAGE);
  EXPECT_EQ(enu_desc.options().world_frame(), v1::WORLD_FRAME_ENU);
  EXPECT_EQ(image_desc.places(), enu_desc.places());
  ASSERT_GE(image_desc.places(), 3);
  ASSERT_EQ(image_desc.vehicles_size(), 1);
  ASSERT_EQ(enu_desc.vehicles_size(), 1);
  ExpectMirrored(image_desc.vehicles(0).pose(), enu_desc.vehicles(0).pose(),
                 "DescribeMap's vehicle");

  // Localize: the heading prior in each map's frame, the answer too.
  const v1::LocalizeResponse image_fix = Localize("img", 0.31);
  const v1::LocalizeResponse enu_fix = Localize("enu", -0.31);
  EXPECT_NEAR(image_fix.pose().x(), 1.83, 0.05);
  EXPECT_NEAR(image_fix.pose().y(), 1.52, 0.05);
  ExpectMirrored(image_fix.pose(), enu_fix.pose(), "Localize");
  EXPECT_EQ(image_fix.nearest_place_id(), enu_fix.nearest_place_id());
  EXPECT_EQ(image_fix.supporting_matches(), enu_fix.supporting_matches());

  // GetMapGraph: places, cells, trajectories.
  const client::MapGraph image_graph = Graph("img");
  const client::MapGraph enu_graph = Graph("enu");
  ASSERT_EQ(image_graph.places.size(), enu_graph.places.size());
  for (size_t i = 0; i < image_graph.places.size(); ++i) {
    EXPECT_EQ(image_graph.places[i].place_id(), enu_graph.places[i].place_id());
    ExpectMirrored(image_graph.places[i].pose(), enu_graph.places[i].pose(),
                   "place " + std::to_string(i));
  }
  ASSERT_EQ(image_graph.nodes.size(), enu_graph.nodes.size());
  ASSERT_GT(image_graph.nodes.size(), 50u);
  for (size_t i = 0; i < image_graph.nodes.size(); ++i) {
    ASSERT_EQ(image_graph.nodes[i].node_id(), enu_graph.nodes[i].node_id());
    ExpectMirrored(image_graph.nodes[i].position(),
                   enu_graph.nodes[i].position(), "cell");
  }
  ASSERT_EQ(image_graph.vehicles.size(), 1u);
  ASSERT_EQ(enu_graph.vehicles.size(), 1u);
  const v1::VehicleTrack& image_track = image_graph.vehicles[0];
  const v1::VehicleTrack& enu_track = enu_graph.vehicles[0];
  ASSERT_EQ(image_track.trajectory_size(), kFrames);
  ASSERT_EQ(enu_track.trajectory_size(), kFrames);
  for (int i = 0; i < kFrames; ++i) {
    ExpectMirrored(image_track.trajectory(i).corrected_pose(),
                   enu_track.trajectory(i).corrected_pose(), "trajectory");
  }

  // A path from the first place to a position 2 cm from the last place,
  // given in each map's frame: the same places, the positions mirrored.
  const v1::Pose2d& goal = image_graph.places.back().pose();
  v1::PlanPathRequest plan;
  plan.mutable_from()->set_place_id(image_graph.places.front().place_id());
  v1::PlanPathResponse image_path, enu_path;
  plan.set_map_id("img");
  plan.mutable_to()->mutable_position()->set_x(goal.x() + 0.02);
  plan.mutable_to()->mutable_position()->set_y(goal.y());
  ASSERT_TRUE(nav_->PlanPath(Ctx().get(), plan, &image_path).ok());
  plan.set_map_id("enu");
  plan.mutable_to()->mutable_position()->set_y(-goal.y());
  ASSERT_TRUE(nav_->PlanPath(Ctx().get(), plan, &enu_path).ok());
  ASSERT_GE(image_path.place_ids_size(), 3);
  ASSERT_EQ(image_path.place_ids_size(), enu_path.place_ids_size());
  for (int i = 0; i < image_path.place_ids_size(); ++i) {
    EXPECT_EQ(image_path.place_ids(i), enu_path.place_ids(i));
    ExpectMirrored(image_path.positions(i), enu_path.positions(i), "path");
  }
  EXPECT_NEAR(image_path.cost(), enu_path.cost(), kEps);
  EXPECT_EQ(image_path.place_ids(image_path.place_ids_size() - 1),
            image_graph.places.back().place_id());

  // The TUM export: ty and the rotation about z mirrored (qz = sin(h / 2)
  // changes sign, qw = cos(h / 2) does not).
  std::istringstream image_tum(client::TrajectoryTum(image_track));
  std::istringstream enu_tum(client::TrajectoryTum(enu_track));
  std::string a, b;
  int lines = 0;
  while (std::getline(image_tum, a) && std::getline(enu_tum, b)) {
    if (a.starts_with("#")) continue;
    double ta, xa, ya, za, qxa, qya, qza, qwa;
    double tb, xb, yb, zb, qxb, qyb, qzb, qwb;
    std::istringstream(a) >> ta >> xa >> ya >> za >> qxa >> qya >> qza >> qwa;
    std::istringstream(b) >> tb >> xb >> yb >> zb >> qxb >> qyb >> qzb >> qwb;
    EXPECT_EQ(ta, tb);
    EXPECT_NEAR(xb, xa, 1e-6);
    EXPECT_NEAR(yb, -ya, 1e-6);
    EXPECT_NEAR(qzb, -qza, 1e-6);
    EXPECT_NEAR(qwb, qwa, 1e-6);
    ++lines;
  }
  EXPECT_EQ(lines, kFrames);
  EXPECT_NE(client::MapGeoJson("enu", enu_graph, v1::WORLD_FRAME_ENU)
                .find("ENU, x east, y north"),
            std::string::npos);

  // The frame is stored with the map: after a restart the ENU map still
  // answers in ENU (its vehicle, a localisation).
  const std::string dir = server_->dir();
  ASSERT_EQ(server_->Stop(), 0) << server_->Log();
  stopped_ = std::move(server_);  // owns the folder: kept to the end
  ServerProcess::Options again;
  again.dir = dir;
  auto restarted = ServerProcess::Start(again);
  ASSERT_TRUE(restarted.ok()) << restarted.status();
  server_ = *std::move(restarted);
  Connect();
  const v1::MapDescription enu_again = Describe("enu");
  EXPECT_EQ(enu_again.options().world_frame(), v1::WORLD_FRAME_ENU);
  EXPECT_EQ(Describe("img").options().world_frame(), v1::WORLD_FRAME_IMAGE);
  ASSERT_EQ(enu_again.vehicles_size(), 1);
  ExpectMirrored(image_desc.vehicles(0).pose(), enu_again.vehicles(0).pose(),
                 "restarted DescribeMap's vehicle");
  ExpectMirrored(image_fix.pose(), Localize("enu", -0.31).pose(),
                 "restarted Localize");
}

}  // namespace
}  // namespace topomap::tests
