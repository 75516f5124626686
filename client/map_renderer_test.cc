#include "client/map_renderer.h"

#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>
#include <set>

namespace topomap::client {
namespace {

MapGraph TwoVehicleGraph() {
  MapGraph g;
  for (int i = 0; i < 5; ++i) {
    v1::PlaceMsg p;
    p.set_place_id(i + 1);
    p.mutable_pose()->set_x(i * 1.0);
    p.mutable_pose()->set_y(0.5 * i);
    g.places.push_back(p);
    if (i > 0) {
      v1::PlaceEdgeMsg e;
      e.set_a(i);
      e.set_b(i + 1);
      e.set_kind(v1::EDGE_KIND_ODOMETRY);
      g.edges.push_back(e);
    }
    v1::GcsNodeMsg n;
    n.set_sensor_id("cam");
    n.set_node_id(i + 1);
    n.mutable_position()->set_x(i * 1.0);
    n.mutable_position()->set_y(2.0);
    g.nodes.push_back(n);
  }
  for (int v = 0; v < 2; ++v) {
    v1::VehicleTrack t;
    t.mutable_vehicle()->set_vehicle_id(v == 0 ? "a" : "b");
    for (int k = 0; k < 10; ++k) {
      v1::TrajectoryPoint* p = t.add_trajectory();
      p->mutable_corrected_pose()->set_x(k * 0.4);
      p->mutable_corrected_pose()->set_y(v * 3.0);
    }
    *t.mutable_vehicle()->mutable_pose() = t.trajectory(9).corrected_pose();
    g.vehicles.push_back(t);
  }
  return g;
}

std::set<int> Colours(const cv::Mat& img) {
  std::set<int> c;
  for (int y = 0; y < img.rows; ++y) {
    for (int x = 0; x < img.cols; ++x) {
      const cv::Vec3b p = img.at<cv::Vec3b>(y, x);
      c.insert((p[0] << 16) | (p[1] << 8) | p[2]);
    }
  }
  return c;
}

TEST(MapRendererTest, FitsTheMapAndDrawsEachVehicleInItsColour) {
  RenderOptions o;
  o.size_px = 600;
  auto img = MapRenderer(o).RenderPng(TwoVehicleGraph(), nullptr);
  ASSERT_TRUE(img.ok()) << img.status();
  // Extent 4 m x 3 m: the longer side gets size_px.
  EXPECT_EQ(img->cols, 600);
  EXPECT_EQ(img->rows, 40 * 2 + 390);
  // Vehicle a's track is on y = 0 (top margin row), b's on y = 3 m.
  const cv::Vec3b a = img->at<cv::Vec3b>(40, 200);
  const cv::Vec3b b = img->at<cv::Vec3b>(40 + 390, 200);
  EXPECT_EQ(a, cv::Vec3b(40, 40, 220));
  EXPECT_EQ(b, cv::Vec3b(200, 120, 0));
  EXPECT_GT(Colours(*img).size(), 5u);
}

TEST(MapRendererTest, HighlightsThePath) {
  v1::PlanPathResponse path;
  for (int i = 0; i < 3; ++i) {
    v1::Point2d* p = path.add_positions();
    p->set_x(i * 1.0);
    p->set_y(0.5 * i);
    path.add_place_ids(i + 1);
  }
  RenderOptions o;
  o.size_px = 600;
  auto img = MapRenderer(o).RenderPng(TwoVehicleGraph(), &path);
  ASSERT_TRUE(img.ok());
  // Midway between places 1 and 2: (0.5, 0.25) m -> pixel (40+65, 40+32.5).
  EXPECT_EQ(img->at<cv::Vec3b>(72, 105), cv::Vec3b(0, 215, 255));
  auto svg = MapRenderer(o).RenderSvg(TwoVehicleGraph(), &path);
  ASSERT_TRUE(svg.ok());
  EXPECT_NE(svg->find("<svg"), std::string::npos);
  EXPECT_NE(svg->find("stroke=\"#ffd700\" stroke-width=\"5\""),
            std::string::npos);
  EXPECT_NE(svg->find(">a</text>"), std::string::npos);
  EXPECT_NE(svg->find(" m</text>"), std::string::npos);  // the scale bar
}

TEST(MapRendererTest, EmptyGraphAndBadOptions) {
  auto img = MapRenderer(RenderOptions()).RenderPng(MapGraph(), nullptr);
  ASSERT_TRUE(img.ok());
  EXPECT_EQ(img->cols, 1000);
  RenderOptions bad;
  bad.size_px = 10;
  EXPECT_EQ(MapRenderer(bad).RenderPng(MapGraph(), nullptr).status().code(),
            absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace topomap::client
