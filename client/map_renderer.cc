#include "client/map_renderer.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <opencv2/imgproc.hpp>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace topomap::client {
namespace {

// World -> picture transform fitted to everything the graph contains.
struct Frame {
  double min_x = 0, min_y = 0, scale = 1;  // pixels per metre
  int width = 0, height = 0, margin = 0;
  cv::Point2d operator()(double x, double y) const {
    return {margin + (x - min_x) * scale, margin + (y - min_y) * scale};
  }
};

Frame Fit(const MapGraph& g, const RenderOptions& o) {
  double lo_x = std::numeric_limits<double>::infinity(), lo_y = lo_x;
  double hi_x = -lo_x, hi_y = -lo_x;
  auto add = [&](double x, double y) {
    lo_x = std::min(lo_x, x), hi_x = std::max(hi_x, x);
    lo_y = std::min(lo_y, y), hi_y = std::max(hi_y, y);
  };
  for (const auto& p : g.places) add(p.pose().x(), p.pose().y());
  for (const auto& n : g.nodes) add(n.position().x(), n.position().y());
  for (const auto& v : g.vehicles) {
    for (const auto& t : v.trajectory()) {
      add(t.corrected_pose().x(), t.corrected_pose().y());
    }
  }
  if (!std::isfinite(lo_x)) lo_x = lo_y = 0, hi_x = hi_y = 1;
  // Never divide by a zero extent (a single point).
  const double w = std::max(hi_x - lo_x, 1e-3), h = std::max(hi_y - lo_y, 1e-3);
  Frame f;
  f.margin = o.margin_px;
  const int inner = o.size_px - 2 * o.margin_px;
  f.scale = inner / std::max(w, h);
  f.width = static_cast<int>(std::ceil(w * f.scale)) + 2 * o.margin_px;
  f.height = static_cast<int>(std::ceil(h * f.scale)) + 2 * o.margin_px;
  f.min_x = lo_x, f.min_y = lo_y;
  return f;
}

// Distinct, saturated colours for vehicles (BGR).
cv::Scalar VehicleColour(size_t i) {
  static const cv::Scalar kColours[] = {
      {40, 40, 220}, {200, 120, 0}, {40, 170, 40}, {180, 40, 180},
      {0, 140, 255}, {160, 160, 0}, {90, 60, 140}, {0, 200, 200}};
  return kColours[i % (sizeof(kColours) / sizeof(kColours[0]))];
}

std::string SvgColour(const cv::Scalar& bgr) {
  return absl::StrFormat("#%02x%02x%02x", static_cast<int>(bgr[2]),
                         static_cast<int>(bgr[1]), static_cast<int>(bgr[0]));
}

// A "nice" scale bar length (1, 2 or 5 x 10^k metres) about a fifth of the
// picture wide.
double ScaleBarMetres(const Frame& f) {
  const double target = (f.width - 2 * f.margin) / f.scale / 5;
  const double p = std::pow(10, std::floor(std::log10(target)));
  for (double m : {5.0, 2.0, 1.0}) {
    if (m * p <= target) return m * p;
  }
  return p;
}

// Calls the drawing primitives in back-to-front order so PNG and SVG show
// the same picture.
struct Painter {
  virtual ~Painter() = default;
  virtual void Line(cv::Point2d a, cv::Point2d b, cv::Scalar c, int w) = 0;
  virtual void Dot(cv::Point2d p, double r, cv::Scalar c, bool filled) = 0;
  virtual void Text(cv::Point2d p, const std::string& s, cv::Scalar c) = 0;
};

void Draw(const MapGraph& g, const v1::PlanPathResponse* path, const Frame& f,
          bool cell_links, Painter& out) {
  std::map<std::pair<std::string, int64_t>, cv::Point2d> node_at;
  for (const auto& n : g.nodes) {
    node_at[{n.sensor_id(), n.node_id()}] =
        f(n.position().x(), n.position().y());
  }
  const cv::Scalar grey(170, 170, 170), dark(60, 60, 60);
  for (const auto& n : g.nodes) {
    if (!cell_links) break;
    const cv::Point2d a = node_at[{n.sensor_id(), n.node_id()}];
    for (int64_t m : n.neighbours()) {
      auto it = node_at.find({n.sensor_id(), m});
      if (it != node_at.end() && m > n.node_id()) {
        out.Line(a, it->second, {220, 220, 220}, 1);
      }
    }
  }
  for (const auto& n : g.nodes) {
    out.Dot(node_at[{n.sensor_id(), n.node_id()}], 1.5, grey, true);
  }
  for (size_t i = 0; i < g.vehicles.size(); ++i) {
    const auto& t = g.vehicles[i].trajectory();
    for (int k = 1; k < t.size(); ++k) {
      out.Line(f(t[k - 1].corrected_pose().x(), t[k - 1].corrected_pose().y()),
               f(t[k].corrected_pose().x(), t[k].corrected_pose().y()),
               VehicleColour(i), 2);
    }
  }
  std::map<int64_t, cv::Point2d> place_at;
  for (const auto& p : g.places) {
    place_at[p.place_id()] = f(p.pose().x(), p.pose().y());
  }
  for (const auto& e : g.edges) {
    auto a = place_at.find(e.a()), b = place_at.find(e.b());
    if (a == place_at.end() || b == place_at.end()) continue;
    // Revisits magenta, loop constraints orange, odometry dark.
    const cv::Scalar colour =
        e.kind() == v1::EDGE_KIND_REVISIT ? cv::Scalar(200, 0, 200)
        : e.kind() == v1::EDGE_KIND_LOOP  ? cv::Scalar(0, 140, 255)
                                          : dark;
    out.Line(a->second, b->second, colour, 1);
  }
  if (path != nullptr) {
    for (int k = 1; k < path->positions_size(); ++k) {
      out.Line(f(path->positions(k - 1).x(), path->positions(k - 1).y()),
               f(path->positions(k).x(), path->positions(k).y()), {0, 215, 255},
               5);
    }
  }
  for (const auto& [id, p] : place_at) out.Dot(p, 4, dark, false);
  for (size_t i = 0; i < g.vehicles.size(); ++i) {
    const auto& v = g.vehicles[i].vehicle();
    const cv::Point2d p = f(v.pose().x(), v.pose().y());
    out.Dot(p, 5, VehicleColour(i), true);
    out.Text(p + cv::Point2d(7, -7), v.vehicle_id(), VehicleColour(i));
  }
  const double bar_m = ScaleBarMetres(f);
  const cv::Point2d b0(f.margin, f.height - f.margin / 2.0);
  const cv::Point2d b1 = b0 + cv::Point2d(bar_m * f.scale, 0);
  out.Line(b0, b1, {0, 0, 0}, 3);
  out.Text(b1 + cv::Point2d(6, 4), absl::StrCat(bar_m, " m"), {0, 0, 0});
}

struct PngPainter : Painter {
  explicit PngPainter(cv::Mat* m) : img(m) {}
  cv::Mat* img;
  void Line(cv::Point2d a, cv::Point2d b, cv::Scalar c, int w) override {
    cv::line(*img, a, b, c, w, cv::LINE_AA);
  }
  void Dot(cv::Point2d p, double r, cv::Scalar c, bool filled) override {
    cv::circle(*img, p, std::max(1, static_cast<int>(std::lround(r))), c,
               filled ? cv::FILLED : 1, cv::LINE_AA);
  }
  void Text(cv::Point2d p, const std::string& s, cv::Scalar c) override {
    cv::putText(*img, s, p, cv::FONT_HERSHEY_SIMPLEX, 0.45, c, 1, cv::LINE_AA);
  }
};

struct SvgPainter : Painter {
  std::string body;
  void Line(cv::Point2d a, cv::Point2d b, cv::Scalar c, int w) override {
    absl::StrAppendFormat(
        &body,
        "<line x1=\"%.1f\" y1=\"%.1f\" x2=\"%.1f\" y2=\"%.1f\" "
        "stroke=\"%s\" stroke-width=\"%d\"/>\n",
        a.x, a.y, b.x, b.y, SvgColour(c), w);
  }
  void Dot(cv::Point2d p, double r, cv::Scalar c, bool filled) override {
    absl::StrAppendFormat(
        &body, "<circle cx=\"%.1f\" cy=\"%.1f\" r=\"%.1f\" %s/>\n", p.x, p.y, r,
        filled ? absl::StrCat("fill=\"", SvgColour(c), "\"")
               : absl::StrCat("fill=\"none\" stroke=\"", SvgColour(c), "\""));
  }
  void Text(cv::Point2d p, const std::string& s, cv::Scalar c) override {
    std::string esc;
    for (char ch : s) {
      if (ch == '<')
        esc += "&lt;";
      else if (ch == '>')
        esc += "&gt;";
      else if (ch == '&')
        esc += "&amp;";
      else
        esc += ch;
    }
    absl::StrAppendFormat(
        &body,
        "<text x=\"%.1f\" y=\"%.1f\" fill=\"%s\" "
        "font-family=\"sans-serif\" font-size=\"13\">%s</text>\n",
        p.x, p.y, SvgColour(c), esc);
  }
};

}  // namespace

absl::Status RenderOptions::Validate() const {
  if (size_px < 200 || size_px > 8000) {
    return absl::InvalidArgumentError("size_px: must be in [200, 8000]");
  }
  if (margin_px < 0 || margin_px > size_px / 4) {
    return absl::InvalidArgumentError("margin_px: must be in [0, size_px/4]");
  }
  return absl::OkStatus();
}

absl::StatusOr<cv::Mat> MapRenderer::RenderPng(
    const MapGraph& graph, const v1::PlanPathResponse* path) const {
  if (absl::Status s = options_.Validate(); !s.ok()) return s;
  const Frame f = Fit(graph, options_);
  cv::Mat img(f.height, f.width, CV_8UC3, cv::Scalar(255, 255, 255));
  PngPainter p(&img);
  Draw(graph, path, f, options_.cell_links, p);
  return img;
}

absl::StatusOr<std::string> MapRenderer::RenderSvg(
    const MapGraph& graph, const v1::PlanPathResponse* path) const {
  if (absl::Status s = options_.Validate(); !s.ok()) return s;
  const Frame f = Fit(graph, options_);
  SvgPainter p;
  Draw(graph, path, f, options_.cell_links, p);
  return absl::StrFormat(
      "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"%d\" height=\"%d\" "
      "viewBox=\"0 0 %d %d\">\n<rect width=\"100%%\" height=\"100%%\" "
      "fill=\"white\"/>\n%s</svg>\n",
      f.width, f.height, f.width, f.height, p.body);
}

}  // namespace topomap::client
