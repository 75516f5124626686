#include "client/map_renderer.h"

#include <gtest/gtest.h>

#include <cmath>
#include <opencv2/imgproc.hpp>
#include <set>

#include "absl/strings/str_cat.h"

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
  // Extent 4 m x 3 m: the longer side of the axes' box gets size_px; the
  // bands for labels, title and legend come around it.
  constexpr int kLeft = MapRenderer::kLeftBandPx,
                kTop = MapRenderer::kTopBandPx;
  EXPECT_EQ(img->cols, kLeft + 600 + MapRenderer::kLegendBandPx);
  EXPECT_EQ(img->rows, kTop + 40 * 2 + 390 + MapRenderer::kBottomBandPx);
  // Vehicle a's track is on y = 0 (top margin row), b's on y = 3 m.
  const cv::Vec3b a = img->at<cv::Vec3b>(kTop + 40, kLeft + 200);
  const cv::Vec3b b = img->at<cv::Vec3b>(kTop + 40 + 390, kLeft + 200);
  EXPECT_EQ(a, cv::Vec3b(40, 40, 220));
  EXPECT_EQ(b, cv::Vec3b(200, 120, 0));
  EXPECT_GT(Colours(*img).size(), 5u);
}

// The same map in ENU (y negated, as the server gives it) is drawn the same
// way up: north at the top, and the axes say so.
TEST(MapRendererTest, EnuIsDrawnNorthUp) {
  MapGraph g = TwoVehicleGraph();
  auto flip = [](v1::Pose2d* p) { p->set_y(-p->y()); };
  for (auto& p : g.places) flip(p.mutable_pose());
  for (auto& n : g.nodes) n.mutable_position()->set_y(-n.position().y());
  for (auto& v : g.vehicles) {
    for (auto& t : *v.mutable_trajectory()) flip(t.mutable_corrected_pose());
    flip(v.mutable_vehicle()->mutable_pose());
  }
  RenderOptions o;
  o.size_px = 600;
  o.world_frame = v1::WORLD_FRAME_ENU;
  auto img = MapRenderer(o).RenderPng(g, nullptr);
  ASSERT_TRUE(img.ok()) << img.status();
  constexpr int kLeft = MapRenderer::kLeftBandPx,
                kTop = MapRenderer::kTopBandPx;
  // Vehicle a (y = 0) is still on the top margin row, b (3 m south, y = -3)
  // at the bottom, exactly as in the image frame.
  EXPECT_EQ(img->at<cv::Vec3b>(kTop + 40, kLeft + 200), cv::Vec3b(40, 40, 220));
  EXPECT_EQ(img->at<cv::Vec3b>(kTop + 40 + 390, kLeft + 200),
            cv::Vec3b(200, 120, 0));
  auto svg = MapRenderer(o).RenderSvg(g, nullptr);
  ASSERT_TRUE(svg.ok());
  EXPECT_NE(svg->find(">x east, y north (m)<"), std::string::npos);
  EXPECT_EQ(svg->find("y down"), std::string::npos);
  // y ticks from 0 down to -3 beside the box.
  EXPECT_NE(svg->find("text-anchor=\"end\" font-family=\"sans-serif\" "
                      "font-size=\"13\">-3</text>"),
            std::string::npos);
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
  // Midway between places 1 and 2: (0.5, 0.25) m -> pixel (40+65, 40+32.5)
  // in the axes' box.
  constexpr int kLeft = MapRenderer::kLeftBandPx,
                kTop = MapRenderer::kTopBandPx;
  EXPECT_EQ(img->at<cv::Vec3b>(kTop + 72, kLeft + 105), cv::Vec3b(0, 215, 255));
  // The start (place 1 at 0, 0) green, the goal (place 3 at 2, 1) red.
  EXPECT_EQ(img->at<cv::Vec3b>(kTop + 40, kLeft + 40), cv::Vec3b(40, 160, 40));
  EXPECT_EQ(img->at<cv::Vec3b>(kTop + 40 + 130, kLeft + 40 + 260),
            cv::Vec3b(30, 30, 210));
  auto svg = MapRenderer(o).RenderSvg(TwoVehicleGraph(), &path);
  ASSERT_TRUE(svg.ok());
  EXPECT_NE(svg->find("<svg"), std::string::npos);
  EXPECT_NE(svg->find("stroke=\"#ffd700\" stroke-width=\"5\""),
            std::string::npos);
  EXPECT_NE(svg->find(">a</text>"), std::string::npos);
  EXPECT_NE(svg->find(">start</text>"), std::string::npos);
  EXPECT_NE(svg->find(">goal</text>"), std::string::npos);
  EXPECT_NE(svg->find(">planned path</text>"), std::string::npos);
}

// A place whose position bound is wider than its mark gets a ring of that
// radius, and the legend says what it is; narrow bounds draw nothing.
TEST(MapRendererTest, DrawsWidePlaceBoundsAsRings) {
  RenderOptions o;
  o.size_px = 600;
  MapGraph g = TwoVehicleGraph();
  auto plain = MapRenderer(o).RenderSvg(g, nullptr);
  ASSERT_TRUE(plain.ok());
  EXPECT_EQ(plain->find("position bound"), std::string::npos);
  g.places[0].set_position_sigma_m(0.0);   // a root: nothing
  g.places[1].set_position_sigma_m(0.01);  // 1.3 px: under the mark
  g.places[2].set_position_sigma_m(0.5);   // 65 px at 130 px a metre
  auto svg = MapRenderer(o).RenderSvg(g, nullptr);
  ASSERT_TRUE(svg.ok());
  EXPECT_NE(svg->find(">place position bound (1 sigma)<"), std::string::npos);
  // Place 3 at (2, 1) m: pixel (40 + 260, 40 + 130) in the axes' box.
  EXPECT_NE(
      svg->find(absl::StrCat("<circle cx=\"", MapRenderer::kLeftBandPx + 300,
                             ".0\" cy=\"", MapRenderer::kTopBandPx + 170,
                             ".0\" r=\"65.0\" fill=\"none\" "
                             "stroke=\"#78a0c8\"/>")),
      std::string::npos)
      << *svg;
  // One ring on the map and one in the legend.
  size_t rings = 0;
  for (size_t at = svg->find("stroke=\"#78a0c8\""); at != std::string::npos;
       at = svg->find("stroke=\"#78a0c8\"", at + 1)) {
    ++rings;
  }
  EXPECT_EQ(rings, 2u);
}

TEST(MapRendererTest, TitleLegendAndAxesInMetres) {
  RenderOptions o;
  o.size_px = 600;
  o.title = "map \"reef\" <1>";
  auto svg = MapRenderer(o).RenderSvg(TwoVehicleGraph(), nullptr);
  ASSERT_TRUE(svg.ok());
  EXPECT_NE(svg->find("font-weight=\"bold\">map &quot;reef&quot; &lt;1&gt;"
                      "</text>"),
            std::string::npos);
  for (const char* label : {">GCS cell<", ">place<", ">odometry edge<",
                            ">revisit edge<", ">loop constraint<", ">track a<",
                            ">track b<", ">x right, y down (m)<", ">y (m)<"}) {
    EXPECT_NE(svg->find(label), std::string::npos) << label;
  }
  EXPECT_EQ(svg->find(">planned path<"), std::string::npos);  // no path
  // 4 m x 3 m with 40 px margins (-0.31 to 4.31 m): ticks every 1 m, x
  // from 0 to 4 under the box, y from 0 to 3 beside it (right-aligned).
  EXPECT_EQ(svg->find(">-1</text>"), std::string::npos);
  for (const char* tick : {"0", "1", "2", "3", "4"}) {
    EXPECT_NE(svg->find(absl::StrCat("text-anchor=\"middle\" "
                                     "font-family=\"sans-serif\" "
                                     "font-size=\"13\">",
                                     tick, "</text>")),
              std::string::npos)
        << tick;
  }
  EXPECT_NE(svg->find("text-anchor=\"end\" font-family=\"sans-serif\" "
                      "font-size=\"13\">3</text>"),
            std::string::npos);
  // The x tick of 0 m sits under place 1 (x = 0), on the box's bottom edge.
  auto img = MapRenderer(o).RenderPng(TwoVehicleGraph(), nullptr);
  ASSERT_TRUE(img.ok());
  const int bottom = MapRenderer::kTopBandPx + 470;
  const int x0 = MapRenderer::kLeftBandPx + 40;
  const cv::Vec3b tick = img->at<cv::Vec3b>(bottom + 3, x0);
  EXPECT_LT(tick[0] + tick[1] + tick[2], 3 * 60) << tick;  // black, smoothed
  EXPECT_EQ(img->at<cv::Vec3b>(bottom + 3, x0 + 50), cv::Vec3b(255, 255, 255));
}

TEST(MapRendererTest, RevisitAndLoopEdgesAreDrawnAboveThePath) {
  MapGraph g = TwoVehicleGraph();
  // Place 6 at (3, 0.5) m, off the line of places 1-5 (y = x / 2).
  v1::PlaceMsg six;
  six.set_place_id(6);
  six.mutable_pose()->set_x(3.0);
  six.mutable_pose()->set_y(0.5);
  g.places.push_back(six);
  v1::PlaceEdgeMsg revisit, loop;
  revisit.set_a(1), revisit.set_b(3), revisit.set_kind(v1::EDGE_KIND_REVISIT);
  loop.set_a(2), loop.set_b(6), loop.set_kind(v1::EDGE_KIND_LOOP);
  g.edges.push_back(revisit);
  g.edges.push_back(loop);
  // A path over the revisit edge.
  v1::PlanPathResponse path;
  for (int i : {0, 2}) {
    v1::Point2d* p = path.add_positions();
    p->set_x(i * 1.0);
    p->set_y(0.5 * i);
    path.add_place_ids(i + 1);
  }
  RenderOptions o;
  o.size_px = 600;
  auto img = MapRenderer(o).RenderPng(g, &path);
  ASSERT_TRUE(img.ok());
  constexpr int kLeft = MapRenderer::kLeftBandPx,
                kTop = MapRenderer::kTopBandPx;
  // 130 px per metre. The revisit 1-3 at (0.5, 0.25) m, where the path and
  // the odometry edge 1-2 run too: the revisit is on top.
  EXPECT_EQ(img->at<cv::Vec3b>(kTop + 40 + 32, kLeft + 40 + 65),
            cv::Vec3b(200, 0, 200));
  // The loop 2-6, from (1, 0.5) to (3, 0.5) m: a dashed orange line, some
  // pixels along it orange and some gaps.
  int orange = 0, white = 0;
  for (int k = 10; k < 250; ++k) {
    const cv::Vec3b p =
        img->at<cv::Vec3b>(kTop + 40 + 65, kLeft + 40 + 130 + k);
    orange += p == cv::Vec3b(0, 140, 255);
    white += p == cv::Vec3b(255, 255, 255);
  }
  EXPECT_GT(orange, 100);
  EXPECT_GT(white, 30);  // a solid line has none
  auto svg = MapRenderer(o).RenderSvg(g, &path);
  ASSERT_TRUE(svg.ok());
  EXPECT_NE(svg->find("stroke=\"#ff8c00\" stroke-width=\"3\" "
                      "stroke-dasharray=\"10 6\""),
            std::string::npos);
  EXPECT_NE(svg->find("stroke=\"#c800c8\" stroke-width=\"3\"/>"),
            std::string::npos);
  // Drawn after (above) the path's segments.
  EXPECT_GT(svg->find("stroke=\"#c800c8\""), svg->find("stroke=\"#ffd700\""));
}

TEST(MapRendererTest, EmptyGraphAndBadOptions) {
  auto img = MapRenderer(RenderOptions()).RenderPng(MapGraph(), nullptr);
  ASSERT_TRUE(img.ok());
  EXPECT_EQ(img->cols,
            MapRenderer::kLeftBandPx + 1000 + MapRenderer::kLegendBandPx);
  RenderOptions bad;
  bad.size_px = 10;
  EXPECT_EQ(MapRenderer(bad).RenderPng(MapGraph(), nullptr).status().code(),
            absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace topomap::client
