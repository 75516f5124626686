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

// World -> picture transform fitted to everything the graph contains. The
// axes' box is [box_x, box_x + box_w] x [box_y, box_y + box_h]; the map sits
// inside it with `margin` pixels around.
struct Frame {
  double min_x = 0, min_y = 0, max_y = 0, scale = 1;  // pixels per metre
  int width = 0, height = 0, margin = 0;              // the whole picture
  int box_x = 0, box_y = 0, box_w = 0, box_h = 0;
  bool y_up = false;  // ENU: north up
  cv::Point2d operator()(double x, double y) const {
    return {box_x + margin + (x - min_x) * scale,
            box_y + margin + (y_up ? max_y - y : y - min_y) * scale};
  }
  // The world coordinates at the box's edges.
  double WorldX(double px) const {
    return min_x + (px - box_x - margin) / scale;
  }
  double WorldY(double py) const {
    const double d = (py - box_y - margin) / scale;
    return y_up ? max_y - d : min_y + d;
  }
};

Frame Fit(const MapGraph& g, const v1::PlanPathResponse* path,
          const RenderOptions& o) {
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
  if (path != nullptr) {
    for (const auto& p : path->positions()) add(p.x(), p.y());
  }
  if (!std::isfinite(lo_x)) lo_x = lo_y = 0, hi_x = hi_y = 1;
  // Never divide by a zero extent (a single point).
  const double w = std::max(hi_x - lo_x, 1e-3), h = std::max(hi_y - lo_y, 1e-3);
  Frame f;
  f.margin = o.margin_px;
  const int inner = o.size_px - 2 * o.margin_px;
  f.scale = inner / std::max(w, h);
  f.box_w = static_cast<int>(std::ceil(w * f.scale)) + 2 * o.margin_px;
  f.box_h = static_cast<int>(std::ceil(h * f.scale)) + 2 * o.margin_px;
  f.box_x = MapRenderer::kLeftBandPx;
  f.box_y = MapRenderer::kTopBandPx;
  f.width = f.box_x + f.box_w + MapRenderer::kLegendBandPx;
  // The legend may be taller than a flat map.
  f.height = f.box_y + std::max(f.box_h, 300) + MapRenderer::kBottomBandPx;
  f.min_x = lo_x, f.min_y = lo_y, f.max_y = lo_y + h;
  f.y_up = o.world_frame == v1::WORLD_FRAME_ENU;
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

// A "nice" tick step: the smallest 1, 2 or 5 x 10^k metres that gives at
// most eight ticks over `extent_m`.
double TickMetres(double extent_m) {
  const double target = extent_m / 8;
  const double p = std::pow(10, std::floor(std::log10(target)));
  for (double m : {1.0, 2.0, 5.0}) {
    if (m * p >= target) return m * p;
  }
  return 10 * p;
}

// A tick label: as few digits as the step needs, no "-0".
std::string TickLabel(double v, double step) {
  const int digits =
      std::max(0, static_cast<int>(std::ceil(-std::log10(step) - 1e-9)));
  std::string s = absl::StrFormat("%.*f", digits, v);
  if (s.find_first_not_of("-0.") == std::string::npos && s[0] == '-') {
    s.erase(0, 1);
  }
  return s;
}

enum class Align { kLeft, kCentre, kRight };

// The colours of each kind (BGR), shared by the drawing and the legend.
const cv::Scalar kCellGrey(170, 170, 170);
const cv::Scalar kBound(200, 160, 120);  // a place's position bound
const cv::Scalar kDark(60, 60, 60);
const cv::Scalar kRevisit(200, 0, 200);
const cv::Scalar kLoop(0, 140, 255);
const cv::Scalar kPath(0, 215, 255);
const cv::Scalar kStart(40, 160, 40);
const cv::Scalar kGoal(30, 30, 210);
const cv::Scalar kBlack(0, 0, 0);

// Calls the drawing primitives in back-to-front order so PNG and SVG show
// the same picture.
struct Painter {
  virtual ~Painter() = default;
  virtual void Line(cv::Point2d a, cv::Point2d b, cv::Scalar c, int w,
                    bool dashed = false) = 0;
  virtual void Dot(cv::Point2d p, double r, cv::Scalar c, bool filled) = 0;
  virtual void Text(cv::Point2d p, const std::string& s, cv::Scalar c,
                    Align align = Align::kLeft, bool large = false) = 0;
};

void DrawAxes(const Frame& f, Painter& out) {
  const double x0 = f.box_x, y0 = f.box_y;
  const double x1 = f.box_x + f.box_w, y1 = f.box_y + f.box_h;
  out.Line({x0, y0}, {x1, y0}, kBlack, 1);
  out.Line({x0, y1}, {x1, y1}, kBlack, 1);
  out.Line({x0, y0}, {x0, y1}, kBlack, 1);
  out.Line({x1, y0}, {x1, y1}, kBlack, 1);
  // In ENU the top edge has the larger y.
  const double lo_y = std::min(f.WorldY(y0), f.WorldY(y1));
  const double hi_y = std::max(f.WorldY(y0), f.WorldY(y1));
  const double step =
      TickMetres(std::max(f.WorldX(x1) - f.WorldX(x0), hi_y - lo_y));
  for (double v = std::ceil(f.WorldX(x0) / step) * step; v <= f.WorldX(x1);
       v += step) {
    const double px = f(v, 0).x;
    out.Line({px, y1}, {px, y1 + 5}, kBlack, 1);
    out.Text({px, y1 + 18}, TickLabel(v, step), kBlack, Align::kCentre);
  }
  for (double v = std::ceil(lo_y / step) * step; v <= hi_y; v += step) {
    const double py = f(0, v).y;
    out.Line({x0 - 5, py}, {x0, py}, kBlack, 1);
    out.Text({x0 - 8, py + 4}, TickLabel(v, step), kBlack, Align::kRight);
  }
  // The x axis's name says which world frame the map is in (the left band
  // has room for "y (m)" only).
  out.Text({(x0 + x1) / 2, y1 + 36},
           f.y_up ? "x east, y north (m)" : "x right, y down (m)", kBlack,
           Align::kCentre);
  out.Text({x0 - 8, y0 - 8}, "y (m)", kBlack, Align::kRight);
}

void DrawLegend(const MapGraph& g, const v1::PlanPathResponse* path,
                const Frame& f, Painter& out) {
  const double x = f.box_x + f.box_w + 16;
  double y = f.box_y + 12;
  auto entry = [&](const std::string& label, auto&& sample) {
    sample(cv::Point2d(x, y), cv::Point2d(x + 28, y));
    out.Text({x + 36, y + 4}, label, kBlack);
    y += 20;
  };
  auto line = [&](cv::Scalar c, int w, bool dashed = false) {
    return [&out, c, w, dashed](cv::Point2d a, cv::Point2d b) {
      out.Line(a, b, c, w, dashed);
    };
  };
  entry("GCS cell", [&](cv::Point2d a, cv::Point2d b) {
    out.Dot((a + b) / 2, 2, kCellGrey, true);
  });
  entry("place", [&](cv::Point2d a, cv::Point2d b) {
    out.Dot((a + b) / 2, 4, kDark, false);
  });
  if (std::any_of(g.places.begin(), g.places.end(), [&](const auto& p) {
        return p.position_sigma_m() * f.scale > 4;
      })) {
    entry("place position bound (1 sigma)", [&](cv::Point2d a, cv::Point2d b) {
      out.Dot((a + b) / 2, 8, kBound, false);
    });
  }
  entry("odometry edge", line(kDark, 1));
  entry("revisit edge", line(kRevisit, 3));
  entry("loop constraint", line(kLoop, 3, true));
  for (size_t i = 0; i < g.vehicles.size(); ++i) {
    entry("track " + g.vehicles[i].vehicle().vehicle_id(),
          line(VehicleColour(i), 2));
  }
  if (path != nullptr) {
    entry("planned path", line(kPath, 5));
    entry("start", [&](cv::Point2d a, cv::Point2d b) {
      out.Dot((a + b) / 2, 6, kStart, true);
    });
    entry("goal", [&](cv::Point2d a, cv::Point2d b) {
      out.Dot((a + b) / 2, 6, kGoal, true);
    });
  }
}

void Draw(const MapGraph& g, const v1::PlanPathResponse* path, const Frame& f,
          const RenderOptions& o, Painter& out) {
  std::map<std::pair<std::string, int64_t>, cv::Point2d> node_at;
  for (const auto& n : g.nodes) {
    node_at[{n.sensor_id(), n.node_id()}] =
        f(n.position().x(), n.position().y());
  }
  for (const auto& n : g.nodes) {
    if (!o.cell_links) break;
    const cv::Point2d a = node_at[{n.sensor_id(), n.node_id()}];
    for (int64_t m : n.neighbours()) {
      auto it = node_at.find({n.sensor_id(), m});
      if (it != node_at.end() && m > n.node_id()) {
        out.Line(a, it->second, {220, 220, 220}, 1);
      }
    }
  }
  for (const auto& n : g.nodes) {
    out.Dot(node_at[{n.sensor_id(), n.node_id()}], 1.5, kCellGrey, true);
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
  // Odometry edges under the path, revisits and loops above it (they are
  // what a reader looks for, and few).
  auto edges = [&](bool odometry) {
    for (const auto& e : g.edges) {
      if ((e.kind() == v1::EDGE_KIND_REVISIT ||
           e.kind() == v1::EDGE_KIND_LOOP) == odometry) {
        continue;
      }
      auto a = place_at.find(e.a()), b = place_at.find(e.b());
      if (a == place_at.end() || b == place_at.end()) continue;
      if (e.kind() == v1::EDGE_KIND_REVISIT) {
        out.Line(a->second, b->second, kRevisit, 3);
      } else if (e.kind() == v1::EDGE_KIND_LOOP) {
        out.Line(a->second, b->second, kLoop, 3, /*dashed=*/true);
      } else {
        out.Line(a->second, b->second, kDark, 1);
      }
    }
  };
  edges(/*odometry=*/true);
  if (path != nullptr) {
    for (int k = 1; k < path->positions_size(); ++k) {
      out.Line(f(path->positions(k - 1).x(), path->positions(k - 1).y()),
               f(path->positions(k).x(), path->positions(k).y()), kPath, 5);
    }
  }
  edges(/*odometry=*/false);
  // Each place's position bound, where it is wider than the place's mark.
  for (const auto& p : g.places) {
    const double r = p.position_sigma_m() * f.scale;
    if (r > 4) out.Dot(place_at[p.place_id()], r, kBound, false);
  }
  for (const auto& [id, p] : place_at) out.Dot(p, 4, kDark, false);
  for (size_t i = 0; i < g.vehicles.size(); ++i) {
    const auto& v = g.vehicles[i].vehicle();
    const cv::Point2d p = f(v.pose().x(), v.pose().y());
    out.Dot(p, 5, VehicleColour(i), true);
    out.Text(p + cv::Point2d(7, -7), v.vehicle_id(), VehicleColour(i));
  }
  if (path != nullptr && path->positions_size() > 0) {
    const auto& s = path->positions(0);
    const auto& e = path->positions(path->positions_size() - 1);
    const cv::Point2d ps = f(s.x(), s.y()), pe = f(e.x(), e.y());
    out.Dot(ps, 7, kStart, true);
    out.Text(ps + cv::Point2d(-9, 20), "start", kStart, Align::kLeft);
    out.Dot(pe, 7, kGoal, true);
    out.Text(pe + cv::Point2d(-9, 20), "goal", kGoal, Align::kLeft);
  }
  DrawAxes(f, out);
  DrawLegend(g, path, f, out);
  if (!o.title.empty()) {
    out.Text({static_cast<double>(f.box_x), f.box_y - 12.0}, o.title, kBlack,
             Align::kLeft, /*large=*/true);
  }
}

struct PngPainter : Painter {
  explicit PngPainter(cv::Mat* m) : img(m) {}
  cv::Mat* img;
  void Line(cv::Point2d a, cv::Point2d b, cv::Scalar c, int w,
            bool dashed) override {
    if (!dashed) {
      cv::line(*img, a, b, c, w, cv::LINE_AA);
      return;
    }
    // 10 px on, 6 px off, as the SVG's dash array; OpenCV's round caps
    // add half the width at each end.
    const double len = cv::norm(b - a);
    for (double t = 0; t < len; t += 16) {
      const double u = std::min(len, t + std::max(1, 10 - w));
      cv::line(*img, a + (b - a) * (t / len), a + (b - a) * (u / len), c, w,
               cv::LINE_AA);
    }
  }
  void Dot(cv::Point2d p, double r, cv::Scalar c, bool filled) override {
    cv::circle(*img, p, std::max(1, static_cast<int>(std::lround(r))), c,
               filled ? cv::FILLED : 1, cv::LINE_AA);
  }
  void Text(cv::Point2d p, const std::string& s, cv::Scalar c, Align align,
            bool large) override {
    const double scale = large ? 0.6 : 0.42;
    int baseline = 0;
    const cv::Size size = cv::getTextSize(s, cv::FONT_HERSHEY_SIMPLEX, scale,
                                          large ? 2 : 1, &baseline);
    if (align == Align::kRight) p.x -= size.width;
    if (align == Align::kCentre) p.x -= size.width / 2.0;
    cv::putText(*img, s, p, cv::FONT_HERSHEY_SIMPLEX, scale, c, large ? 2 : 1,
                cv::LINE_AA);
  }
};

struct SvgPainter : Painter {
  std::string body;
  void Line(cv::Point2d a, cv::Point2d b, cv::Scalar c, int w,
            bool dashed) override {
    absl::StrAppendFormat(
        &body,
        "<line x1=\"%.1f\" y1=\"%.1f\" x2=\"%.1f\" y2=\"%.1f\" "
        "stroke=\"%s\" stroke-width=\"%d\"%s/>\n",
        a.x, a.y, b.x, b.y, SvgColour(c), w,
        dashed ? " stroke-dasharray=\"10 6\"" : "");
  }
  void Dot(cv::Point2d p, double r, cv::Scalar c, bool filled) override {
    absl::StrAppendFormat(
        &body, "<circle cx=\"%.1f\" cy=\"%.1f\" r=\"%.1f\" %s/>\n", p.x, p.y, r,
        filled ? absl::StrCat("fill=\"", SvgColour(c), "\"")
               : absl::StrCat("fill=\"none\" stroke=\"", SvgColour(c), "\""));
  }
  void Text(cv::Point2d p, const std::string& s, cv::Scalar c, Align align,
            bool large) override {
    std::string esc;
    for (char ch : s) {
      if (ch == '<')
        esc += "&lt;";
      else if (ch == '>')
        esc += "&gt;";
      else if (ch == '&')
        esc += "&amp;";
      else if (ch == '"')
        esc += "&quot;";
      else
        esc += ch;
    }
    const char* anchor = align == Align::kRight    ? " text-anchor=\"end\""
                         : align == Align::kCentre ? " text-anchor=\"middle\""
                                                   : "";
    absl::StrAppendFormat(
        &body,
        "<text x=\"%.1f\" y=\"%.1f\" fill=\"%s\"%s "
        "font-family=\"sans-serif\" font-size=\"%d\"%s>%s</text>\n",
        p.x, p.y, SvgColour(c), anchor, large ? 18 : 13,
        large ? " font-weight=\"bold\"" : "", esc);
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
  const Frame f = Fit(graph, path, options_);
  cv::Mat img(f.height, f.width, CV_8UC3, cv::Scalar(255, 255, 255));
  PngPainter p(&img);
  Draw(graph, path, f, options_, p);
  return img;
}

absl::StatusOr<std::string> MapRenderer::RenderSvg(
    const MapGraph& graph, const v1::PlanPathResponse* path) const {
  if (absl::Status s = options_.Validate(); !s.ok()) return s;
  const Frame f = Fit(graph, path, options_);
  SvgPainter p;
  Draw(graph, path, f, options_, p);
  return absl::StrFormat(
      "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"%d\" height=\"%d\" "
      "viewBox=\"0 0 %d %d\">\n<rect width=\"100%%\" height=\"100%%\" "
      "fill=\"white\"/>\n%s</svg>\n",
      f.width, f.height, f.width, f.height, p.body);
}

}  // namespace topomap::client
