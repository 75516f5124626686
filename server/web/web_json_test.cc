#include "server/web/web_json.h"

#include <gtest/gtest.h>

#include <random>

#include "core/engine/map_engine.h"

namespace topomap::server::web {
namespace {

using nlohmann::json;

// A map with a descriptor sensor, flown by `vehicle` with exact pose priors
// 10 cm apart along x (a place every 0.25 m).
void Fly(engine::MapEngine& engine, const MapId& map,
         const std::string& vehicle, int frames, double y) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> value(0.0f, 255.0f);
  for (int i = 0; i < frames; ++i) {
    engine::FrameInput f;
    f.map = map;
    f.vehicle = VehicleId(vehicle);
    f.sequence = i;
    f.timestamp_us = 1000 * i;
    f.pose_prior = Pose2d{1.0 + 0.1 * i, y, 0.0};
    engine::SensorObservation o;
    o.sensor = SensorId("sonar");
    o.descriptors.resize(24, 16);
    for (int r = 0; r < 24; ++r) {
      for (int c = 0; c < 16; ++c) o.descriptors(r, c) = value(rng);
    }
    f.observations.push_back(std::move(o));
    ASSERT_TRUE(engine.Ingest(f).ok()) << i;
  }
}

class WebJsonTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ASSERT_TRUE(engine_.CreateMap(map_, engine::MapOptions()).ok());
    ASSERT_TRUE(engine_
                    .AddSensor(map_, engine::SensorConfig::Descriptors(
                                         SensorId("sonar"), 16, 1.0))
                    .ok());
  }
  json Graph(const GraphJsonOptions& o = {}) {
    json out;
    EXPECT_TRUE(
        engine_
            .Read(map_,
                  [&](const engine::MapState& s) { out = GraphJson(s, o); })
            .ok());
    return out;
  }
  engine::MapEngine engine_;
  const MapId map_{"reef"};
};

TEST_F(WebJsonTest, GraphHoldsThePlacesEdgesAndVehiclesOfTheMap) {
  Fly(engine_, map_, "auv1", 12, 1.0);
  Fly(engine_, map_, "auv2", 5, 2.0);
  auto info = engine_.Describe(map_);
  ASSERT_TRUE(info.ok());
  const json g = Graph();
  EXPECT_EQ(g["map"], "reef");
  EXPECT_EQ(g["frames"], 17);
  ASSERT_EQ(g["places"].size(), static_cast<size_t>(info->places));
  ASSERT_GE(info->places, 4);
  EXPECT_FALSE(g.contains("cells"));
  // Each place where the engine has it.
  ASSERT_TRUE(engine_
                  .Read(map_,
                        [&](const engine::MapState& s) {
                          for (const json& p : g["places"]) {
                            const map::Place* place = s.places().place(
                                PlaceId(p["id"].get<int64_t>()));
                            ASSERT_NE(place, nullptr) << p;
                            EXPECT_DOUBLE_EQ(p["x"], place->pose.x);
                            EXPECT_DOUBLE_EQ(p["y"], place->pose.y);
                            EXPECT_EQ(p["vehicle"], place->vehicle.value());
                          }
                        })
                  .ok());
  int odometry = 0;
  for (const json& e : g["edges"]) {
    if (e["kind"] == "odometry") ++odometry;
  }
  EXPECT_EQ(g["edges"].size(), static_cast<size_t>(info->place_edges));
  EXPECT_GE(odometry, info->places - 2);  // a chain per vehicle
  ASSERT_EQ(g["vehicles"].size(), 2u);
  const json& v = g["vehicles"][0];
  EXPECT_EQ(v["id"], "auv1");
  EXPECT_EQ(v["tracking"], "tracking");
  EXPECT_EQ(v["placed"], true);
  EXPECT_EQ(v["frames"], 12);
  EXPECT_EQ(v["sequence"], 11);
  EXPECT_NEAR(v["x"].get<double>(), 2.1, 1e-9);
  EXPECT_NEAR(v["y"].get<double>(), 1.0, 1e-9);
  ASSERT_EQ(v["track"].size(), 12u);
  EXPECT_NEAR(v["track"][0][0].get<double>(), 1.0, 1e-9);
  EXPECT_NEAR(v["track"][11][0].get<double>(), 2.1, 1e-9);
  EXPECT_EQ(g["vehicles"][1]["track"].size(), 5u);
}

TEST_F(WebJsonTest, LongTracksAreThinnedKeepingBothEnds) {
  Fly(engine_, map_, "auv1", 12, 1.0);
  GraphJsonOptions o;
  o.max_track_points = 4;
  const json track = Graph(o)["vehicles"][0]["track"];
  ASSERT_EQ(track.size(), 4u);
  EXPECT_NEAR(track[0][0].get<double>(), 1.0, 1e-9);
  EXPECT_NEAR(track[3][0].get<double>(), 2.1, 1e-9);
  for (size_t i = 1; i < track.size(); ++i) {
    EXPECT_GT(track[i][0].get<double>(), track[i - 1][0].get<double>());
  }
}

TEST_F(WebJsonTest, CellsOnlyWhenAsked) {
  Fly(engine_, map_, "auv1", 6, 1.0);
  GraphJsonOptions o;
  o.cells = true;
  const json g = Graph(o);
  auto info = engine_.Describe(map_);
  ASSERT_TRUE(info.ok());
  ASSERT_TRUE(g.contains("cells"));
  EXPECT_EQ(g["cells"].size(), static_cast<size_t>(info->nodes));
  ASSERT_GT(info->nodes, 0);
  EXPECT_EQ(g["cells"][0]["sensor"], "sonar");
  EXPECT_TRUE(g["cells"][0]["neighbours"].is_array());
}

TEST_F(WebJsonTest, MapListHasEachMapsCountsAndTheUnavailableOnes) {
  Fly(engine_, map_, "auv1", 6, 1.0);
  auto info = engine_.Describe(map_);
  ASSERT_TRUE(info.ok());
  const json j = MapListJson(
      {*info}, {{MapId("broken"), absl::DataLossError("bad checkpoint")}});
  ASSERT_EQ(j["maps"].size(), 1u);
  EXPECT_EQ(j["maps"][0]["id"], "reef");
  EXPECT_EQ(j["maps"][0]["frames"], 6);
  EXPECT_EQ(j["maps"][0]["places"], info->places);
  EXPECT_EQ(j["maps"][0]["vehicles"], 1);
  ASSERT_EQ(j["unavailable"].size(), 1u);
  EXPECT_EQ(j["unavailable"][0]["id"], "broken");
  EXPECT_EQ(j["unavailable"][0]["reason"], "DATA_LOSS: bad checkpoint");
}

TEST(WebJsonChangeTest, ChangeCarriesPoseStatePlaceAndEdges) {
  v1::MapChange c;
  c.set_map_id("reef");
  c.set_vehicle_id("auv1");
  c.set_run(2);
  c.set_sequence(41);
  c.set_placed(true);
  c.mutable_vehicle_pose()->set_x(1.5);
  c.mutable_vehicle_pose()->set_y(-0.5);
  c.mutable_vehicle_pose()->set_heading(0.25);
  c.set_tracking_state(v1::TRACKING_STATE_COASTING);
  c.add_nodes_added()->set_node_id(3);
  c.mutable_place_added()->set_place_id(9);
  c.mutable_place_added()->mutable_pose()->set_x(1.4);
  c.mutable_place_added()->set_vehicle_id("auv1");
  v1::PlaceEdgeMsg* e = c.add_edges_added();
  e->set_a(8);
  e->set_b(9);
  e->set_kind(v1::EDGE_KIND_REVISIT);
  const json j = ChangeJson(c);
  EXPECT_EQ(j["vehicle"], "auv1");
  EXPECT_EQ(j["run"], 2);
  EXPECT_EQ(j["sequence"], 41);
  EXPECT_EQ(j["placed"], true);
  EXPECT_EQ(j["pose"]["x"], 1.5);
  EXPECT_EQ(j["pose"]["y"], -0.5);
  EXPECT_EQ(j["pose"]["heading"], 0.25);
  EXPECT_EQ(j["tracking"], "coasting");
  EXPECT_EQ(j["nodes_added"], 1);
  EXPECT_EQ(j["nodes_removed"], 0);
  EXPECT_EQ(j["place"]["id"], 9);
  EXPECT_EQ(j["place"]["x"], 1.4);
  ASSERT_EQ(j["edges"].size(), 1u);
  EXPECT_EQ(j["edges"][0], (json{{"a", 8}, {"b", 9}, {"kind", "revisit"}}));
  EXPECT_EQ(j["map_optimized"], false);

  v1::MapChange plain;
  plain.set_vehicle_id("auv1");
  EXPECT_FALSE(ChangeJson(plain).contains("place"));
  v1::MapChange gap;
  gap.set_gap(true);
  EXPECT_EQ(ChangeJson(gap), (json{{"gap", true}}));
  v1::MapChange gone;
  gone.set_map_deleted(true);
  EXPECT_EQ(ChangeJson(gone), (json{{"map_deleted", true}}));
}

TEST(WebJsonChangeTest, NamesAreTheEnginesAndQuotesAreEscaped) {
  v1::MapChange c;
  c.set_vehicle_id("a\"uv");
  c.set_tracking_state(v1::TRACKING_STATE_RELOCALIZED);
  const json j = ChangeJson(c);
  EXPECT_EQ(j["tracking"], "relocalised");
  EXPECT_EQ(json::parse(j.dump())["vehicle"], "a\"uv");
}

TEST(WebJsonPathTest, PathListsPlacesAndPositions) {
  planning::PathResult p;
  p.places = {PlaceId(1), PlaceId(4)};
  p.positions = {{0.0, 1.0}, {2.0, 3.0}};
  p.cost = 2.5;
  p.nodes_expanded = 7;
  p.algorithm = planning::Algorithm::kDijkstra;
  const json j = PathJson(p, engine::ApiFrame::kImage);
  EXPECT_EQ(j["places"], (json{1, 4}));
  EXPECT_EQ(j["positions"], (json{{0.0, 1.0}, {2.0, 3.0}}));
  EXPECT_EQ(j["cost"], 2.5);
  EXPECT_EQ(j["nodes_expanded"], 7);
  EXPECT_EQ(j["algorithm"], "Dijkstra");
}

// An ENU map's graph and paths come in ENU, as the gRPC API gives them:
// the same map as an image-frame one, y and headings negated.
TEST(WebJsonFrameTest, EnuMapIsGivenInEnu) {
  engine::MapEngine engine;
  engine::MapOptions enu;
  enu.api_frame = engine::ApiFrame::kEnu;
  for (const auto& [id, options] :
       {std::pair{MapId("img"), engine::MapOptions()},
        std::pair{MapId("enu"), enu}}) {
    ASSERT_TRUE(engine.CreateMap(id, options).ok());
    ASSERT_TRUE(engine
                    .AddSensor(id, engine::SensorConfig::Descriptors(
                                       SensorId("sonar"), 16, 1.0))
                    .ok());
    Fly(engine, id, "auv1", 8, 1.5);
  }
  json img, en;
  ASSERT_TRUE(engine
                  .Read(MapId("img"),
                        [&](const engine::MapState& s) {
                          img = GraphJson(s, {.cells = true});
                        })
                  .ok());
  ASSERT_TRUE(engine
                  .Read(MapId("enu"),
                        [&](const engine::MapState& s) {
                          en = GraphJson(s, {.cells = true});
                        })
                  .ok());
  EXPECT_EQ(img["frame"], "image");
  EXPECT_EQ(en["frame"], "enu");
  ASSERT_EQ(img["places"].size(), en["places"].size());
  ASSERT_GE(img["places"].size(), 2u);
  for (size_t i = 0; i < img["places"].size(); ++i) {
    const json& a = img["places"][i];
    const json& b = en["places"][i];
    EXPECT_EQ(a["id"], b["id"]);
    EXPECT_DOUBLE_EQ(a["x"], b["x"]);
    EXPECT_DOUBLE_EQ(a["y"].get<double>(), -b["y"].get<double>());
    EXPECT_GT(std::abs(a["y"].get<double>()), 1.0);  // priors at y = 1.5
  }
  ASSERT_EQ(img["vehicles"].size(), 1u);
  const json& va = img["vehicles"][0];
  const json& vb = en["vehicles"][0];
  EXPECT_DOUBLE_EQ(va["x"], vb["x"]);
  EXPECT_DOUBLE_EQ(va["y"].get<double>(), -vb["y"].get<double>());
  ASSERT_EQ(va["track"].size(), vb["track"].size());
  EXPECT_DOUBLE_EQ(va["track"][1][1].get<double>(),
                   -vb["track"][1][1].get<double>());
  ASSERT_EQ(img["cells"].size(), en["cells"].size());
  ASSERT_GT(img["cells"].size(), 0u);
  EXPECT_DOUBLE_EQ(img["cells"][0]["y"].get<double>(),
                   -en["cells"][0]["y"].get<double>());
  planning::PathResult p;
  p.positions = {{2.0, 3.0}};
  EXPECT_EQ(PathJson(p, engine::ApiFrame::kEnu)["positions"],
            (json{{2.0, -3.0}}));
}

TEST(WebJsonErrorTest, StatusCodesMapToHttp) {
  EXPECT_EQ(HttpStatus(absl::StatusCode::kInvalidArgument), 400);
  EXPECT_EQ(HttpStatus(absl::StatusCode::kUnauthenticated), 401);
  EXPECT_EQ(HttpStatus(absl::StatusCode::kPermissionDenied), 403);
  EXPECT_EQ(HttpStatus(absl::StatusCode::kNotFound), 404);
  EXPECT_EQ(HttpStatus(absl::StatusCode::kFailedPrecondition), 409);
  EXPECT_EQ(HttpStatus(absl::StatusCode::kResourceExhausted), 429);
  EXPECT_EQ(HttpStatus(absl::StatusCode::kUnavailable), 503);
  EXPECT_EQ(HttpStatus(absl::StatusCode::kInternal), 500);
  EXPECT_EQ(ErrorJson(absl::NotFoundError("map reef")),
            (json{{"error", "map reef"}, {"code", "NOT_FOUND"}}));
}

}  // namespace
}  // namespace topomap::server::web
