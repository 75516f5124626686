#include "client/map_export.h"

#include <cmath>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <set>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "client/timestamps_file.h"

namespace topomap::client {

std::string TrajectoryCsv(const v1::VehicleTrack& track) {
  std::string out =
      "sequence,placed,x,y,heading,odometry_x,odometry_y,odometry_heading,"
      "timestamp_us,run\n";
  for (const v1::TrajectoryPoint& p : track.trajectory()) {
    const v1::Pose2d& c = p.corrected_pose();
    const v1::Pose2d& o = p.odometry_pose();
    absl::StrAppendFormat(&out, "%d,%d,%.6f,%.6f,%.6f,%.6f,%.6f,%.6f,%d,%d\n",
                          p.sequence(), p.placed() ? 1 : 0, c.x(), c.y(),
                          c.heading(), o.x(), o.y(), o.heading(),
                          p.timestamp_us(), p.run());
  }
  return out;
}

std::string TrajectoryTum(const v1::VehicleTrack& track) {
  std::string out = "# timestamp tx ty tz qx qy qz qw\n";
  std::set<int64_t> runs;
  for (const v1::TrajectoryPoint& p : track.trajectory()) {
    if (p.placed()) runs.insert(p.run());
  }
  // Points are in (run, sequence) order.
  std::optional<int64_t> run;
  for (const v1::TrajectoryPoint& p : track.trajectory()) {
    if (!p.placed()) continue;
    if (runs.size() > 1 && run != p.run()) {
      run = p.run();
      absl::StrAppend(&out, "# run ", *run, "\n");
    }
    const v1::Pose2d& c = p.corrected_pose();
    absl::StrAppendFormat(&out, "%s %.9g %.9g 0 0 0 %.9g %.9g\n",
                          MicrosToSeconds(p.timestamp_us()), c.x(), c.y(),
                          std::sin(c.heading() / 2), std::cos(c.heading() / 2));
  }
  return out;
}

std::string TrajectoryKitti(const v1::VehicleTrack& track) {
  std::string out;
  for (const v1::TrajectoryPoint& p : track.trajectory()) {
    if (!p.placed()) continue;
    const v1::Pose2d& c = p.corrected_pose();
    const double cs = std::cos(c.heading()), sn = std::sin(c.heading());
    absl::StrAppendFormat(&out, "%.9g %.9g 0 %.9g %.9g %.9g 0 %.9g 0 0 1 0\n",
                          cs, -sn, c.x(), sn, cs, c.y());
  }
  return out;
}

std::string TrajectoryKittiTimes(const v1::VehicleTrack& track) {
  std::string out;
  bool first = true;
  int64_t start = 0;
  for (const v1::TrajectoryPoint& p : track.trajectory()) {
    if (!p.placed()) continue;
    if (first) start = p.timestamp_us(), first = false;
    absl::StrAppendFormat(&out, "%.12e\n",
                          static_cast<double>(p.timestamp_us() - start) * 1e-6);
  }
  return out;
}

std::string MapGeoJson(const std::string& map_id, const MapGraph& graph,
                       v1::WorldFrame frame) {
  using nlohmann::json;
  std::map<int64_t, const v1::PlaceMsg*> by_id;
  json features = json::array();
  for (const v1::PlaceMsg& p : graph.places) {
    by_id[p.place_id()] = &p;
    features.push_back(
        {{"type", "Feature"},
         {"geometry",
          {{"type", "Point"}, {"coordinates", {p.pose().x(), p.pose().y()}}}},
         {"properties",
          {{"kind", "place"},
           {"place_id", p.place_id()},
           {"vehicle_id", p.vehicle_id()},
           {"heading", p.pose().heading()},
           {"timestamp_us", p.timestamp_us()}}}});
    if (p.has_position_sigma_m()) {
      features.back()["properties"]["position_sigma_m"] = p.position_sigma_m();
    }
  }
  for (const v1::PlaceEdgeMsg& e : graph.edges) {
    auto a = by_id.find(e.a()), b = by_id.find(e.b());
    if (a == by_id.end() || b == by_id.end()) continue;  // not in the graph
    const v1::Pose2d& pa = a->second->pose();
    const v1::Pose2d& pb = b->second->pose();
    features.push_back(
        {{"type", "Feature"},
         {"geometry",
          {{"type", "LineString"},
           {"coordinates", {{pa.x(), pa.y()}, {pb.x(), pb.y()}}}}},
         {"properties",
          {{"kind", "edge"},
           {"a", e.a()},
           {"b", e.b()},
           {"weight_m", e.weight()},
           {"edge_kind", e.kind() == v1::EDGE_KIND_REVISIT ? "revisit"
                         : e.kind() == v1::EDGE_KIND_LOOP  ? "loop"
                                                           : "odometry"}}}});
  }
  json doc = {{"type", "FeatureCollection"},
              {"topomap",
               {{"map_id", map_id},
                {"frame", frame == v1::WORLD_FRAME_ENU
                              ? "map world frame: ENU, x east, y north"
                              : "map world frame: x right, y down"},
                {"units", "metres"}}},
              {"features", std::move(features)}};
  return doc.dump() + "\n";
}

absl::StatusOr<v1::VehicleTrack> TrackOfRun(const v1::VehicleTrack& track,
                                            int64_t run) {
  v1::VehicleTrack out;
  *out.mutable_vehicle() = track.vehicle();
  std::set<int64_t> runs;
  for (const v1::TrajectoryPoint& p : track.trajectory()) {
    runs.insert(p.run());
    if (p.run() == run) *out.add_trajectory() = p;
  }
  if (out.trajectory_size() > 0) return out;
  return absl::NotFoundError(absl::StrCat(
      "--run: vehicle ", track.vehicle().vehicle_id(), " has no run ", run,
      runs.empty()
          ? " (it has no frames)"
          : absl::StrCat(" (it has ", absl::StrJoin(runs, ", "), ")")));
}

absl::StatusOr<const v1::VehicleTrack*> FindTrack(const MapGraph& graph,
                                                  const std::string& map_id,
                                                  const std::string& vehicle) {
  std::vector<std::string> names;
  for (const v1::VehicleTrack& t : graph.vehicles) {
    if (t.vehicle().vehicle_id() == vehicle) return &t;
    names.push_back(t.vehicle().vehicle_id());
  }
  return absl::NotFoundError(absl::StrCat(
      "--vehicle: map ", map_id, " has no vehicle ", vehicle,
      names.empty()
          ? " (it has none)"
          : absl::StrCat(" (it has ", absl::StrJoin(names, ", "), ")")));
}

}  // namespace topomap::client
