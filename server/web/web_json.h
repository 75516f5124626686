#ifndef TOPOMAP_SERVER_WEB_WEB_JSON_H_
#define TOPOMAP_SERVER_WEB_WEB_JSON_H_

#include <cstddef>
#include <nlohmann/json.hpp>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "core/engine/engine_types.h"
#include "core/engine/map_state.h"
#include "core/planning/planner.h"
#include "topomap/v1/topomap.pb.h"

namespace topomap::server::web {

// The JSON the operator page reads (server/web/app.js), made from the
// engine's own types, and from the watch stream's v1::MapChange for the
// live updates. Poses in the map's API world frame (MapOptions.world_frame,
// server/world_frame.h), as the gRPC API gives them: metres, radians;
// the image frame (x right, y down, heading from +x towards +y) or ENU (x
// east, y north, yaw counter-clockwise). The graph and the map list say
// which ("frame": "image" or "enu"). The shapes are written out in
// docs/SERVER.md ("Operator page").
//
// Pure functions of their arguments; thread-safe.

struct GraphJsonOptions {
  // Add every sensor's GCS cells ("cells": position and neighbours).
  bool cells = false;
  // Each vehicle's track holds at most this many corrected poses (>= 2):
  // a longer trajectory is thinned evenly, its first and newest pose kept.
  size_t max_track_points = 4000;
};

// {"maps": [{"id", "frames", "places", "cells", "vehicles", "frame"}],
//  "unavailable": [{"id", "reason"}]}, in the order given.
nlohmann::json MapListJson(
    const std::vector<engine::MapInfo>& maps,
    const std::vector<std::pair<MapId, absl::Status>>& unavailable);

// One map as the page draws it: {"map", "frames", "frame", "places": [{"id",
// "x", "y", "heading", "vehicle"}], "edges": [{"a", "b", "kind"}] (kind
// "odometry", "revisit" or "loop": the pose graph's loop constraints),
// "vehicles": [{"id", "x", "y", "heading", "tracking"
// (engine::TrackingStateName), "placed", "sigma", "frames", "run", "sequence",
// "track": [[x, y], ...]}], and "cells" with options.cells}. Call under the
// engine's read lock (MapEngine::Read).
nlohmann::json GraphJson(const engine::MapState& state,
                         const GraphJsonOptions& options);

// One change of the watch stream (already in the map's API frame, as
// ChangeToProto made it): {"vehicle", "run", "sequence", "placed",
// "pose": {"x", "y", "heading"}, "tracking", "place" (absent when the frame
// added none), "edges", "nodes_added", "nodes_removed", "map_optimized"},
// or {"gap": true} / {"map_deleted": true} for those markers.
nlohmann::json ChangeJson(const v1::MapChange& change);

// A planned path: {"places": [ids], "positions": [[x, y], ...], "cost",
// "nodes_expanded", "seconds", "algorithm"}.
nlohmann::json PathJson(const planning::PathResult& path,
                        engine::ApiFrame frame);

// {"error": message, "code": "NOT_FOUND"} and the HTTP status for it
// (InvalidArgument and OutOfRange 400, Unauthenticated 401,
// PermissionDenied 403, NotFound 404, FailedPrecondition and AlreadyExists
// 409, ResourceExhausted 429, Unavailable 503, DeadlineExceeded 504, the
// rest 500).
nlohmann::json ErrorJson(const absl::Status& status);
int HttpStatus(absl::StatusCode code);

}  // namespace topomap::server::web

#endif  // TOPOMAP_SERVER_WEB_WEB_JSON_H_
