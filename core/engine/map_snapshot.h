#ifndef TOPOMAP_CORE_ENGINE_MAP_SNAPSHOT_H_
#define TOPOMAP_CORE_ENGINE_MAP_SNAPSHOT_H_

#include <optional>
#include <utility>
#include <vector>

#include "core/engine/engine_types.h"
#include "core/engine/loop_closer.h"
#include "core/engine/place_views.h"
#include "core/engine/tracking.h"
#include "core/features/frame_features.h"
#include "core/gcs/gcs_types.h"
#include "core/map/place_graph.h"

namespace topomap::engine {

// Everything of a vehicle that the next frame depends on. Its trajectory
// (one IngestResult per frame) is not here: it lives in the frame log.
struct VehicleSnapshot {
  VehicleId id;
  bool placed = false;
  Pose2d pose;
  double position_variance = 0.0;
  double heading_variance = 0.0;
  TrackingMemory tracking;
  int64_t last_run = 0;
  int64_t last_sequence = -1;  // in last_run
  std::optional<PlaceId> last_place;
  std::vector<PlaceId> recent_places;  // oldest first
  // Visual odometry, present once the vehicle sent a camera frame.
  bool has_odometry = false;
  SensorId odometry_sensor;  // the camera that drives it
  Pose2d odometry_pose;
  std::optional<features::FrameFeatures> odometry_reference;
  // The keyframe the ground scale is measured against, when it is not the
  // reference, and its scale (metres per pixel; 0 in maps stored before
  // keyframes: the reference is the keyframe).
  std::optional<features::FrameFeatures> odometry_keyframe;
  double odometry_keyframe_metres_per_pixel = 0.0;
  std::vector<int> odometry_inliers;
  int odometry_failures = 0;
};

struct SensorSnapshot {
  SensorConfig config;
  gcs::GcsState gcs;
};

// A map exactly as it is in memory: restoring it with MapState::FromSnapshot
// and applying the same next frames gives the same results and state as
// never having stopped.
struct MapSnapshot {
  MapId id;
  MapOptions options;
  std::vector<SensorSnapshot> sensors;  // in the order they were added
  std::vector<map::Place> places;       // ascending id, with node links
  std::vector<map::PlaceEdge> edges;
  int64_t next_place_id = 1;
  // What the odometry camera saw at each place that has a view, ascending
  // place id.
  std::vector<std::pair<PlaceId, PlaceView>> place_views;
  std::vector<VehicleSnapshot> vehicles;  // ascending id
  int64_t frames = 0;                     // frames applied so far
  // The pose graph's constraints and trigger (its stats' solve_seconds is
  // always 0 here: wall time is not state).
  LoopClosureState loop_closure;
};

// What changed in a map since its last checkpoint (MapState::TakeCheckpoint):
// written over that checkpoint's rows, it gives the rows of
// MapSnapshot of now (docs/STORAGE.md, "Incremental checkpoints").
struct SensorDelta {
  SensorConfig config;
  gcs::GcsChanges gcs;
};
struct MapDelta {
  MapId id;
  std::vector<SensorDelta> sensors;  // every sensor, in the order added
  map::PlaceGraphChanges places;     // its next_id is the next place id
  // The views of the places added since (PlaceGraphChanges::relinked);
  // a view never changes once its place exists.
  std::vector<std::pair<PlaceId, PlaceView>> new_views;
  // The small whole-map records, whole.
  std::vector<VehicleSnapshot> vehicles;  // ascending id
  int64_t frames = 0;
  LoopClosureState loop_closure;
  // Cells in `sensors` (changed + removed; moved() those only moved): for
  // measuring.
  int64_t moved() const {
    int64_t n = 0;
    for (const SensorDelta& s : sensors) n += s.gcs.moved.size();
    return n;
  }
  int64_t cells() const {
    int64_t n = 0;
    for (const SensorDelta& s : sensors) {
      n += static_cast<int64_t>(s.gcs.changed.size() + s.gcs.removed.size());
    }
    return n;
  }
};

// One checkpoint as MapState::TakeCheckpoint made it: the whole map
// (`full`), or the change since the previous checkpoint (`delta`).
struct MapCheckpoint {
  std::optional<MapSnapshot> full;
  MapDelta delta;  // when !full
};

}  // namespace topomap::engine

#endif  // TOPOMAP_CORE_ENGINE_MAP_SNAPSHOT_H_
