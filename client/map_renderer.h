#ifndef TOPOMAP_CLIENT_MAP_RENDERER_H_
#define TOPOMAP_CLIENT_MAP_RENDERER_H_

#include <opencv2/core.hpp>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "client/topomap_client.h"

namespace topomap::client {

struct RenderOptions {
  // Longer side of the picture, pixels, in [200, 8000].
  int size_px = 1000;
  // Empty margin around the map, pixels, in [0, size_px / 4].
  int margin_px = 40;
  // Also draw the GCS neighbour links. They join cells that are alike in
  // descriptor space, which may lie far apart on the floor, so on a real
  // map they cover the picture; off by default.
  bool cell_links = false;

  absl::Status Validate() const;
};

// A picture of a map: GCS nodes as small grey dots (with their neighbour
// links when asked), places as circles joined by their edges (odometry thin,
// revisits dashed-looking magenta), each vehicle's corrected trajectory in its
// own colour, an optional planned path highlighted in thick yellow, and a scale
// bar in metres. World x is right and y is down (core/common/pose2d.h), which
// is also image orientation, so no axis is flipped.
//
// Stateless; thread-safe.
class MapRenderer {
 public:
  explicit MapRenderer(RenderOptions options) : options_(options) {}

  // BGR CV_8UC3. InvalidArgument for bad options; an empty graph gives a
  // blank picture with only the scale bar. `path` may be null.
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
