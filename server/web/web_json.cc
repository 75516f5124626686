#include "server/web/web_json.h"

#include <string>

#include "absl/strings/str_cat.h"
#include "server/world_frame.h"

namespace topomap::server::web {
namespace {

using nlohmann::json;

json PoseJson(double x, double y, double heading) {
  return json{{"x", x}, {"y", y}, {"heading", heading}};
}

// An engine pose, in the map's API frame.
json PoseJson(engine::ApiFrame frame, const Pose2d& pose) {
  const Pose2d w = ToWorld(frame, pose);
  return PoseJson(w.x, w.y, w.heading);
}

json PointJson(engine::ApiFrame frame, const Eigen::Vector2d& p) {
  const Eigen::Vector2d w = ToWorld(frame, p);
  return json::array({w.x(), w.y()});
}

const char* EdgeKindName(map::EdgeKind kind) {
  return kind == map::EdgeKind::kRevisit ? "revisit" : "odometry";
}

const char* EdgeKindName(v1::EdgeKind kind) {
  switch (kind) {
    case v1::EDGE_KIND_REVISIT:
      return "revisit";
    case v1::EDGE_KIND_LOOP:
      return "loop";
    default:
      return "odometry";
  }
}

engine::TrackingState FromProto(v1::TrackingState s) {
  switch (s) {
    case v1::TRACKING_STATE_COASTING:
      return engine::TrackingState::kCoasting;
    case v1::TRACKING_STATE_LOST:
      return engine::TrackingState::kLost;
    case v1::TRACKING_STATE_RELOCALIZED:
      return engine::TrackingState::kRelocalized;
    default:
      return engine::TrackingState::kTracking;
  }
}

// The placed frames' corrected positions, thinned to at most `max_points`
// evenly over the trajectory; the newest is always the last.
json TrackJson(const std::vector<engine::IngestResult>& frames,
               engine::ApiFrame frame, size_t max_points) {
  std::vector<const engine::IngestResult*> placed;
  placed.reserve(frames.size());
  for (const engine::IngestResult& r : frames) {
    if (r.placed) placed.push_back(&r);
  }
  json track = json::array();
  if (placed.empty()) return track;
  const size_t n = placed.size();
  const size_t keep = std::min(n, std::max<size_t>(2, max_points));
  for (size_t k = 0; k < keep; ++k) {
    // k = 0 -> 0 and k = keep - 1 -> n - 1, evenly between.
    const size_t i = keep == 1 ? 0 : k * (n - 1) / (keep - 1);
    track.push_back(PointJson(frame, placed[i]->corrected_pose.translation()));
  }
  return track;
}

}  // namespace

json MapListJson(
    const std::vector<engine::MapInfo>& maps,
    const std::vector<std::pair<MapId, absl::Status>>& unavailable) {
  json out{{"maps", json::array()}, {"unavailable", json::array()}};
  for (const engine::MapInfo& m : maps) {
    out["maps"].push_back({{"id", m.id.value()},
                           {"frames", m.frames},
                           {"places", m.places},
                           {"cells", m.nodes},
                           {"vehicles", m.vehicles.size()},
                           {"frame", ApiFrameName(m.options.api_frame)}});
  }
  for (const auto& [id, why] : unavailable) {
    out["unavailable"].push_back(
        {{"id", id.value()},
         {"reason", absl::StrCat(absl::StatusCodeToString(why.code()), ": ",
                                 why.message())}});
  }
  return out;
}

json GraphJson(const engine::MapState& state, const GraphJsonOptions& options) {
  const engine::ApiFrame frame = state.options().api_frame;
  json out{{"map", state.id().value()},
           {"frames", state.frames()},
           {"frame", ApiFrameName(frame)}};
  const map::PlaceGraph& g = state.places();
  json places = json::array();
  for (int slot = 0; slot < g.size(); ++slot) {
    const map::Place& p = *g.place(g.IdAt(slot));
    json j = PoseJson(frame, p.pose);
    j["id"] = p.id.value();
    j["vehicle"] = p.vehicle.value();
    places.push_back(std::move(j));
  }
  out["places"] = std::move(places);
  json edges = json::array();
  for (const map::PlaceEdge& e : g.edges()) {
    edges.push_back({{"a", e.a.value()},
                     {"b", e.b.value()},
                     {"kind", EdgeKindName(e.kind)}});
  }
  // The pose graph's loop constraints, as GetMapGraph serves them.
  for (const auto& c : state.loops().state().constraints) {
    if (c.kind != optimization::ConstraintKind::kLoop) continue;
    if (g.place(c.from) == nullptr || g.place(c.to) == nullptr) continue;
    edges.push_back(
        {{"a", c.from.value()}, {"b", c.to.value()}, {"kind", "loop"}});
  }
  out["edges"] = std::move(edges);
  json vehicles = json::array();
  for (const auto& [id, v] : state.vehicles()) {
    const engine::VehicleInfo info = v.Info();
    json j = PoseJson(frame, info.pose);
    j["id"] = id.value();
    j["tracking"] = engine::TrackingStateName(info.tracking);
    j["placed"] = info.placed;
    j["sigma"] = info.position_sigma_m;
    j["frames"] = info.frames;
    j["run"] = info.last_run;
    j["sequence"] = info.last_sequence;
    j["track"] = TrackJson(v.frames, frame, options.max_track_points);
    vehicles.push_back(std::move(j));
  }
  out["vehicles"] = std::move(vehicles);
  if (options.cells) {
    json cells = json::array();
    for (const auto& sensor : state.sensors()) {
      const std::string sensor_id = sensor->config.id.value();
      sensor->gcs.ForEachNode([&](const gcs::Node& n) {
        json nb = json::array();
        for (NodeId id : n.neighbours) nb.push_back(id.value());
        const Eigen::Vector2d w = ToWorld(frame, n.position.cast<double>());
        cells.push_back({{"sensor", sensor_id},
                         {"id", n.id.value()},
                         {"x", w.x()},
                         {"y", w.y()},
                         {"neighbours", std::move(nb)}});
      });
    }
    out["cells"] = std::move(cells);
  }
  return out;
}

json ChangeJson(const v1::MapChange& change) {
  if (change.gap()) return json{{"gap", true}};
  if (change.map_deleted()) return json{{"map_deleted", true}};
  json out{
      {"vehicle", change.vehicle_id()},
      {"run", change.run()},
      {"sequence", change.sequence()},
      {"placed", change.placed()},
      {"pose", PoseJson(change.vehicle_pose().x(), change.vehicle_pose().y(),
                        change.vehicle_pose().heading())},
      {"tracking",
       engine::TrackingStateName(FromProto(change.tracking_state()))},
      {"nodes_added", change.nodes_added_size()},
      {"nodes_removed", change.nodes_removed_size()},
      {"map_optimized", change.map_optimized()}};
  if (change.has_place_added()) {
    const v1::PlaceMsg& p = change.place_added();
    json j = PoseJson(p.pose().x(), p.pose().y(), p.pose().heading());
    j["id"] = p.place_id();
    j["vehicle"] = p.vehicle_id();
    out["place"] = std::move(j);
  }
  json edges = json::array();
  for (const v1::PlaceEdgeMsg& e : change.edges_added()) {
    edges.push_back(
        {{"a", e.a()}, {"b", e.b()}, {"kind", EdgeKindName(e.kind())}});
  }
  out["edges"] = std::move(edges);
  return out;
}

json PathJson(const planning::PathResult& path, engine::ApiFrame frame) {
  json places = json::array();
  for (PlaceId id : path.places) places.push_back(id.value());
  json positions = json::array();
  for (const Eigen::Vector2d& p : path.positions) {
    positions.push_back(PointJson(frame, p));
  }
  return json{
      {"places", std::move(places)},
      {"positions", std::move(positions)},
      {"cost", path.cost},
      {"nodes_expanded", path.nodes_expanded},
      {"seconds", path.seconds},
      {"algorithm", std::string(planning::AlgorithmName(path.algorithm))}};
}

int HttpStatus(absl::StatusCode code) {
  switch (code) {
    case absl::StatusCode::kOk:
      return 200;
    case absl::StatusCode::kInvalidArgument:
    case absl::StatusCode::kOutOfRange:
      return 400;
    case absl::StatusCode::kUnauthenticated:
      return 401;
    case absl::StatusCode::kPermissionDenied:
      return 403;
    case absl::StatusCode::kNotFound:
      return 404;
    case absl::StatusCode::kFailedPrecondition:
    case absl::StatusCode::kAlreadyExists:
      return 409;
    case absl::StatusCode::kResourceExhausted:
      return 429;
    case absl::StatusCode::kUnavailable:
      return 503;
    case absl::StatusCode::kDeadlineExceeded:
      return 504;
    default:
      return 500;
  }
}

json ErrorJson(const absl::Status& status) {
  return json{{"error", std::string(status.message())},
              {"code", absl::StatusCodeToString(status.code())}};
}

}  // namespace topomap::server::web
