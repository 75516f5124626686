#include "client/map_export.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>
#include <sstream>

namespace topomap::client {
namespace {

v1::VehicleTrack Track() {
  v1::VehicleTrack t;
  t.mutable_vehicle()->set_vehicle_id("auv1");
  for (int i = 0; i < 3; ++i) {
    v1::TrajectoryPoint* p = t.add_trajectory();
    p->set_sequence(10 + i);
    p->set_timestamp_us(1305031102175304 + 33333 * i);
    p->set_run(1);
    p->set_placed(i > 0);
    p->mutable_corrected_pose()->set_x(1.0 + i);
    p->mutable_corrected_pose()->set_y(-2.0);
    p->mutable_corrected_pose()->set_heading(i == 2 ? M_PI / 2 : 0.0);
    p->mutable_odometry_pose()->set_x(1.5 + i);
  }
  return t;
}

TEST(MapExportTest, CsvHasEveryFrame) {
  const std::string csv = TrajectoryCsv(Track());
  std::istringstream in(csv);
  std::string line;
  std::getline(in, line);
  EXPECT_EQ(line,
            "sequence,placed,x,y,heading,odometry_x,odometry_y,odometry_"
            "heading,timestamp_us,run");
  std::getline(in, line);
  EXPECT_EQ(line,
            "10,0,1.000000,-2.000000,0.000000,1.500000,0.000000,0.000000,"
            "1305031102175304,1");
  int rows = 1;
  while (std::getline(in, line)) ++rows;
  EXPECT_EQ(rows, 3);
}

TEST(MapExportTest, KittiHasThePlacedFramesAsMatrices) {
  const std::string kitti = TrajectoryKitti(Track());
  std::istringstream in(kitti);
  std::vector<std::vector<double>> rows;
  std::string line;
  while (std::getline(in, line)) {
    std::istringstream l(line);
    std::vector<double> v;
    double x;
    while (l >> x) v.push_back(x);
    rows.push_back(v);
  }
  ASSERT_EQ(rows.size(), 2u);  // sequence 10 is not placed
  ASSERT_EQ(rows[0].size(), 12u);
  // Identity rotation, t = (2, -2, 0).
  EXPECT_EQ(rows[0],
            (std::vector<double>{1, -0., 0, 2, 0, 1, 0, -2, 0, 0, 1, 0}));
  // 90 degrees about z: R = [[0,-1],[1,0]].
  EXPECT_NEAR(rows[1][0], 0.0, 1e-9);
  EXPECT_NEAR(rows[1][1], -1.0, 1e-9);
  EXPECT_NEAR(rows[1][4], 1.0, 1e-9);
  EXPECT_NEAR(rows[1][3], 3.0, 1e-9);
}

TEST(MapExportTest, KittiTimesAreSecondsSinceTheFirstPlacedFrame) {
  const std::string times = TrajectoryKittiTimes(Track());
  std::istringstream in(times);
  std::vector<double> t;
  double x;
  while (in >> x) t.push_back(x);
  // Line for line with TrajectoryKitti: sequence 10 is not placed.
  ASSERT_EQ(t.size(), 2u);
  EXPECT_EQ(t[0], 0.0);
  EXPECT_DOUBLE_EQ(t[1], 0.033333);
  const std::string kitti = TrajectoryKitti(Track());
  EXPECT_EQ(std::count(times.begin(), times.end(), '\n'),
            std::count(kitti.begin(), kitti.end(), '\n'));
  EXPECT_EQ(times.substr(0, 19), "0.000000000000e+00\n");
}

TEST(MapExportTest, TumHasThePlacedFramesWithTheirTimes) {
  const std::string tum = TrajectoryTum(Track());
  std::istringstream in(tum);
  std::string line;
  std::getline(in, line);
  EXPECT_EQ(line, "# timestamp tx ty tz qx qy qz qw");
  std::vector<std::string> lines;
  while (std::getline(in, line)) lines.push_back(line);
  ASSERT_EQ(lines.size(), 2u);  // sequence 10 is not placed
  // The time exactly as sent; identity rotation.
  EXPECT_EQ(lines[0], "1305031102.208637 2 -2 0 0 0 0 1");
  std::istringstream l(lines[1]);
  std::string t;
  double v[7];
  l >> t;
  for (double& x : v) l >> x;
  EXPECT_EQ(t, "1305031102.241970");
  EXPECT_EQ(v[0], 3.0);
  EXPECT_EQ(v[2], 0.0);
  // 90 degrees about z.
  EXPECT_NEAR(v[5], std::sqrt(0.5), 1e-9);
  EXPECT_NEAR(v[6], std::sqrt(0.5), 1e-9);
}

// Two runs of one vehicle: run 1's three frames, then run 2's two
// (sequences from 0 again).
v1::VehicleTrack TwoRuns() {
  v1::VehicleTrack t = Track();
  for (int i = 0; i < 2; ++i) {
    v1::TrajectoryPoint* p = t.add_trajectory();
    p->set_sequence(i);
    p->set_timestamp_us(1305031202000000 + 100000 * i);
    p->set_run(2);
    p->set_placed(true);
    p->mutable_corrected_pose()->set_x(5.0 + i);
  }
  return t;
}

TEST(MapExportTest, TumMarksWhereEachRunStarts) {
  std::istringstream in(TrajectoryTum(TwoRuns()));
  std::vector<std::string> lines;
  std::string line;
  while (std::getline(in, line)) lines.push_back(line);
  ASSERT_EQ(lines.size(), 7u);
  EXPECT_EQ(lines[1], "# run 1");
  EXPECT_EQ(lines[2], "1305031102.208637 2 -2 0 0 0 0 1");
  EXPECT_EQ(lines[4], "# run 2");
  EXPECT_EQ(lines[5], "1305031202.000000 5 0 0 0 0 0 1");
  // One run: no run lines (the TumHasThePlacedFramesWithTheirTimes lines).
  EXPECT_EQ(TrajectoryTum(Track()).find("# run"), std::string::npos);
}

TEST(MapExportTest, TrackOfRunKeepsOneRun) {
  absl::StatusOr<v1::VehicleTrack> two = TrackOfRun(TwoRuns(), 2);
  ASSERT_TRUE(two.ok()) << two.status();
  EXPECT_EQ(two->vehicle().vehicle_id(), "auv1");
  ASSERT_EQ(two->trajectory_size(), 2);
  EXPECT_EQ(two->trajectory(0).sequence(), 0);
  EXPECT_EQ(two->trajectory(1).run(), 2);
  // KITTI lines carry no run: one run's lines are its frames only.
  const std::string kitti = TrajectoryKitti(*two);
  EXPECT_EQ(std::count(kitti.begin(), kitti.end(), '\n'), 2);
  absl::StatusOr<v1::VehicleTrack> none = TrackOfRun(TwoRuns(), 3);
  EXPECT_EQ(none.status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(none.status().message(),
            "--run: vehicle auv1 has no run 3 (it has 1, 2)");
}

TEST(MapExportTest, GeoJsonPlacesAndEdges) {
  MapGraph g;
  for (int i = 1; i <= 2; ++i) {
    v1::PlaceMsg& p = g.places.emplace_back();
    p.set_place_id(i);
    p.set_vehicle_id("auv1");
    p.mutable_pose()->set_x(i * 0.5);
    p.mutable_pose()->set_y(0.25);
    p.set_timestamp_us(1000 * i);
  }
  g.places[1].set_position_sigma_m(0.25);
  v1::PlaceEdgeMsg& e = g.edges.emplace_back();
  e.set_a(1);
  e.set_b(2);
  e.set_weight(0.5);
  e.set_kind(v1::EDGE_KIND_REVISIT);
  const nlohmann::json j = nlohmann::json::parse(MapGeoJson("re\"ef", g));
  EXPECT_EQ(j["type"], "FeatureCollection");
  EXPECT_EQ(j["topomap"]["map_id"], "re\"ef");
  ASSERT_EQ(j["features"].size(), 3u);
  EXPECT_EQ(j["features"][0]["geometry"]["type"], "Point");
  EXPECT_EQ(j["features"][0]["geometry"]["coordinates"][0], 0.5);
  EXPECT_EQ(j["features"][1]["properties"]["timestamp_us"], 2000);
  // A place's position bound where the server knows it.
  EXPECT_FALSE(j["features"][0]["properties"].contains("position_sigma_m"));
  EXPECT_EQ(j["features"][1]["properties"]["position_sigma_m"], 0.25);
  const auto& edge = j["features"][2];
  EXPECT_EQ(edge["geometry"]["type"], "LineString");
  EXPECT_EQ(edge["geometry"]["coordinates"][1][0], 1.0);
  EXPECT_EQ(edge["properties"]["edge_kind"], "revisit");
  EXPECT_EQ(edge["properties"]["weight_m"], 0.5);
}

TEST(MapExportTest, UnknownVehicleNamesTheOthers) {
  MapGraph g;
  g.vehicles.push_back(Track());
  EXPECT_TRUE(FindTrack(g, "reef", "auv1").ok());
  const auto missing = FindTrack(g, "reef", "auv9");
  EXPECT_EQ(missing.status().code(), absl::StatusCode::kNotFound);
  EXPECT_NE(missing.status().message().find("(it has auv1)"), std::string::npos)
      << missing.status();
}

}  // namespace
}  // namespace topomap::client
