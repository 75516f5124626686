#ifndef TOPOMAP_CLIENT_MAP_RENDERER_H_
#define TOPOMAP_CLIENT_MAP_RENDERER_H_

#include <opencv2/core.hpp>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "client/topomap_client.h"

namespace topomap::client {

struct RenderOptions {
  // Longer side of the map's drawing area (the axes' box), pixels, in
  // [200, 8000]. The picture adds bands for the title, the axes' labels
  // and the legend (kLeftBandPx, kTopBandPx, kBottomBandPx, kLegendBandPx).
  int size_px = 1000;
  // Empty margin inside the axes' box around the map, pixels, in
  // [0, size_px / 4].
  int margin_px = 40;
  // Printed above the map; empty: no title.
  std::string title;
  // Also draw the GCS neighbour links. They join cells that are alike in
  // descriptor space, which may lie far apart on the floor, so on a real
  // map they cover the picture; off by default.
  bool cell_links = false;
  // The map's world frame (DescribeMap's options.world_frame), which the
  // graph's poses are in: the image frame (UNSPECIFIED too) is drawn with y
  // down, as the camera sees it; ENU with y (north) up.
  v1::WorldFrame world_frame = v1::WORLD_FRAME_IMAGE;

  absl::Status Validate() const;
};

// A picture of a map: GCS nodes as small grey dots (with their neighbour
// links when asked), places as circles joined by their edges (odometry thin
// and dark, revisits thick magenta, loop constraints thick dashed orange,
// drawn above the path and the tracks), each vehicle's corrected trajectory
// in its own colour with its name at its pose, an optional planned path in
// thick yellow with a green start and a red goal marker, the title above,
// axes in metres (ticks every 1, 2 or 5 x 10^k m, labelled) around the map,
// and a legend of every kind drawn on the right. In the image frame x is
// right and y is down, which is also the picture's orientation: y grows
// down the left axis (the x axis is named "x right, y down (m)"). In ENU
// (REP-103) north is up: y grows up the left axis ("x east, y north (m)"),
// so the same map is drawn the same way up in both frames.
//
// Stateless; thread-safe.
class MapRenderer {
 public:
  // The bands around the axes' box, pixels.
  static constexpr int kLeftBandPx = 64;     // y tick labels
  static constexpr int kTopBandPx = 36;      // title
  static constexpr int kBottomBandPx = 44;   // x tick labels, axis name
  static constexpr int kLegendBandPx = 190;  // legend

  explicit MapRenderer(RenderOptions options) : options_(options) {}

  // BGR CV_8UC3. InvalidArgument for bad options; an empty graph gives
  // axes around 1 m x 1 m, the title and the legend. `path` may be null.
  absl::StatusOr<cv::Mat> RenderPng(const MapGraph& graph,
                                    const v1::PlanPathResponse* path) const;
  // The same drawing as SVG text.
  absl::StatusOr<std::string> RenderSvg(const MapGraph& graph,
                                        const v1::PlanPathResponse* path) const;

 private:
  RenderOptions options_;
};

}  // namespace topomap::client

#endif  // TOPOMAP_CLIENT_MAP_RENDERER_H_
