// MapState <-> MapSnapshot: the exact in-memory state of a map as values,
// for checkpoints. Kept apart from the algorithms in map_state.cc.
#include <cmath>

#include "absl/strings/str_cat.h"
#include "core/common/status_macros.h"
#include "core/engine/map_state.h"

namespace topomap::engine {

MapSnapshot MapState::Export() const {
  MapSnapshot snap;
  snap.id = id_;
  snap.options = options_;
  for (const auto& s : sensors_) {
    snap.sensors.push_back({s->config, s->gcs.ExportState()});
  }
  for (int slot = 0; slot < places_.size(); ++slot) {
    snap.places.push_back(*places_.place(places_.IdAt(slot)));
  }
  std::sort(
      snap.places.begin(), snap.places.end(),
      [](const map::Place& a, const map::Place& b) { return a.id < b.id; });
  snap.edges = places_.edges();
  std::sort(snap.edges.begin(), snap.edges.end(),
            [](const map::PlaceEdge& a, const map::PlaceEdge& b) {
              return std::pair(a.a, a.b) < std::pair(b.a, b.b);
            });
  snap.next_place_id = places_.next_id();
  for (const auto& [id, view] : place_views_) {
    snap.place_views.emplace_back(id, view);
  }
  snap.vehicles = ExportVehicles();
  snap.frames = frames_;
  snap.loop_closure = loops_.state();
  snap.loop_closure.stats.solve_seconds = 0.0;
  return snap;
}

std::vector<VehicleSnapshot> MapState::ExportVehicles() const {
  std::vector<VehicleSnapshot> out;
  for (const auto& [id, v] : vehicles_) {
    VehicleSnapshot vs;
    vs.id = id;
    vs.placed = v.placed;
    vs.pose = v.pose;
    vs.position_variance = v.position_variance;
    vs.heading_variance = v.heading_variance;
    vs.tracking = v.tracking;
    // The odometry owns the tracked ground scale; the snapshot carries it.
    if (v.odometry) {
      vs.tracking.metres_per_pixel = v.odometry->metres_per_pixel();
    }
    vs.last_run = v.last_run;
    vs.last_sequence = v.last_sequence;
    vs.last_place = v.last_place;
    vs.recent_places.assign(v.recent_places.begin(), v.recent_places.end());
    if (v.odometry) {
      vs.has_odometry = true;
      vs.odometry_sensor = v.odometry_sensor;
      vs.odometry_pose = v.odometry->pose();
      vs.odometry_reference = v.odometry->reference();
      vs.odometry_keyframe = v.odometry->keyframe();
      vs.odometry_keyframe_metres_per_pixel =
          v.odometry->keyframe_metres_per_pixel();
      vs.odometry_inliers = v.odometry->inlier_history();
      vs.odometry_failures = v.odometry->failures();
    }
    out.push_back(std::move(vs));
  }
  return out;
}

MapCheckpoint MapState::TakeCheckpoint(bool full, double max_delta_share) {
  int64_t cells = 0;
  int64_t pending = 0;
  for (const auto& s : sensors_) {
    cells += s->gcs.size();
    pending += s->gcs.changes_pending();
  }
  MapCheckpoint out;
  if (full || static_cast<double>(pending) >
                  max_delta_share * static_cast<double>(cells)) {
    out.full = Export();
    for (const auto& s : sensors_) s->gcs.TakeChanges();
    places_.ClearChanges();
    return out;
  }
  MapDelta& d = out.delta;
  d.id = id_;
  for (const auto& s : sensors_) {
    d.sensors.push_back({s->config, s->gcs.TakeChanges()});
  }
  d.places = places_.TakeChanges();
  for (const PlaceId& id : d.places.relinked) {
    if (auto it = place_views_.find(id); it != place_views_.end()) {
      d.new_views.emplace_back(id, it->second);
    }
  }
  d.vehicles = ExportVehicles();
  d.frames = frames_;
  d.loop_closure = loops_.state();
  d.loop_closure.stats.solve_seconds = 0.0;
  return out;
}

absl::StatusOr<std::unique_ptr<MapState>> MapState::FromSnapshot(
    const MapSnapshot& snap) {
  // Counters that only ever count up by one: far beyond any map's (2^62),
  // or negative, is a damaged checkpoint, refused before ++ overflows
  // (stored_map_fuzzer wrote INT64_MAX into the frame count).
  constexpr int64_t kMaxCount = int64_t{1} << 62;
  if (snap.frames < 0 || snap.frames > kMaxCount || snap.next_place_id < 0 ||
      snap.next_place_id > kMaxCount) {
    return absl::FailedPreconditionError(absl::StrCat(
        "snapshot of map '", snap.id.value(), "': frame count ", snap.frames,
        " or next place id ", snap.next_place_id, " outside [0, 2^62]"));
  }
  TOPOMAP_ASSIGN_OR_RETURN(std::unique_ptr<MapState> state,
                           Create(snap.id, snap.options));
  for (const SensorSnapshot& s : snap.sensors) {
    TOPOMAP_RETURN_IF_ERROR(state->AddSensor(s.config));
    // The spatial index is derived state: rebuilt from the cells' positions
    // (FromState), in the buckets AddSensor chose.
    const double bucket = state->sensors_.back()->gcs.index_bucket();
    TOPOMAP_ASSIGN_OR_RETURN(
        state->sensors_.back()->gcs,
        gcs::GrowingCellStructures::FromState(s.config.gcs, s.gcs));
    state->sensors_.back()->gcs.SetIndexBucket(bucket);
  }
  for (const map::Place& p : snap.places) {
    TOPOMAP_RETURN_IF_ERROR(state->places_.RestorePlace(p));
  }
  for (const map::PlaceEdge& e : snap.edges) {
    TOPOMAP_RETURN_IF_ERROR(state->places_.AddEdge(e.a, e.b, e.kind));
  }
  state->places_.set_next_id(snap.next_place_id);
  for (const auto& [id, view] : snap.place_views) {
    if (state->places_.place(id) == nullptr || view.texture.empty() ||
        !(view.metres_per_pixel > 0.0) ||
        !std::isfinite(view.metres_per_pixel)) {
      return absl::FailedPreconditionError(absl::StrCat(
          "snapshot of map '", snap.id.value(), "': the view of place ",
          id.value(), " has no place, no texture or no ground scale"));
    }
    state->place_views_.emplace(id, view);
  }
  for (const VehicleSnapshot& vs : snap.vehicles) {
    VehicleState& v = state->vehicles_[vs.id];
    v.id = vs.id;
    v.placed = vs.placed;
    v.pose = vs.pose;
    v.position_variance = vs.position_variance;
    v.heading_variance = vs.heading_variance;
    v.tracking = vs.tracking;
    v.last_run = vs.last_run;
    v.last_sequence = vs.last_sequence;
    v.last_place = vs.last_place;
    v.recent_places.assign(vs.recent_places.begin(), vs.recent_places.end());
    if (vs.has_odometry) {
      const SensorMap* camera = state->sensor(vs.odometry_sensor);
      if (camera == nullptr || camera->config.kind != SensorKind::kCamera) {
        return absl::FailedPreconditionError(
            absl::StrCat("snapshot of map '", snap.id.value(), "': vehicle '",
                         vs.id.value(), "' has odometry from unknown camera '",
                         vs.odometry_sensor.value(), "'"));
      }
      v.odometry = std::make_unique<features::VisualOdometry>(
          camera->config.camera, snap.options.odometry, vs.odometry_pose);
      v.odometry->Restore(vs.odometry_pose, vs.odometry_reference,
                          vs.odometry_keyframe, vs.odometry_inliers,
                          vs.odometry_failures, vs.tracking.metres_per_pixel,
                          vs.odometry_keyframe_metres_per_pixel);
      v.odometry_sensor = vs.odometry_sensor;
    }
  }
  state->frames_ = snap.frames;
  for (const auto& c : snap.loop_closure.constraints) {
    if (state->places_.place(c.from) == nullptr ||
        state->places_.place(c.to) == nullptr) {
      return absl::FailedPreconditionError(absl::StrCat(
          "snapshot of map '", snap.id.value(), "': a constraint joins place ",
          c.from.value(), " and ", c.to.value(), ", which it does not have"));
    }
  }
  std::vector<SensorId> sensor_ids;
  for (const auto& s : state->sensors_) sensor_ids.push_back(s->config.id);
  state->loops_.RestoreAnchors(
      state->places_, sensor_ids, [&](size_t sensor, NodeId node) {
        return state->sensors_[sensor]->gcs.node(node) != nullptr;
      });
  // After the anchors: a pending solve prepares the cells' moves with them.
  state->loops_.Restore(snap.loop_closure, state->places_,
                        state->ExportCellPositions());
  // The snapshot is what the store holds: the next checkpoint is relative
  // to it (FromState left each network with nothing marked).
  state->places_.ClearChanges();
  return state;
}

void MapState::RestoreFrameResult(const VehicleId& vehicle,
                                  const IngestResult& result) {
  VehicleState& v = vehicles_[vehicle];
  v.id = vehicle;
  v.frames.push_back(result);
}

}  // namespace topomap::engine
