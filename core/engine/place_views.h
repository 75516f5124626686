#ifndef TOPOMAP_CORE_ENGINE_PLACE_VIEWS_H_
#define TOPOMAP_CORE_ENGINE_PLACE_VIEWS_H_

#include "absl/status/statusor.h"
#include "core/common/camera_model.h"
#include "core/common/ids.h"
#include "core/common/pose2d.h"
#include "core/features/dense_registration.h"
#include "core/map/place_graph.h"

namespace topomap::engine {

// What the odometry camera saw at a place: the dense texture of the frame
// that laid the place down (features::MakeDenseTexture) and the ground
// scale it was seen at. Where the floor gives SIFT only noise (sand, silt,
// murky water) the map's cells there match nothing on a later pass, but a
// frame flying over the place again registers to its view: the place is
// then the map the vehicle localises against. Plain value; part of the
// map's snapshot.
struct PlaceView {
  features::DenseTexture texture;
  double metres_per_pixel = 0.0;  // the texture frame's, > 0
};

// A frame registered to a place's view.
struct PlaceMatch {
  PlaceId place;
  Pose2d pose;         // the frame's pose on the map
  double scale = 1.0;  // the frame's metres per pixel over the view's
  double correlation = 0.0;
};

// Registers a frame (`texture`, seen at `metres_per_pixel`, predicted at
// `predicted`) to `view` of `place` (features::RegisterDenseNear, guessed
// from the predicted heading change and the scales' ratio), and places it:
// Compose(place.pose, the registered motion), read at the view's ground
// scale (features::MotionFromHomography). NotFound when the textures do
// not register; InvalidArgument for an empty texture or a scale <= 0.
// Pure function of its arguments.
absl::StatusOr<PlaceMatch> MatchPlaceView(const map::Place& place,
                                          const PlaceView& view,
                                          const features::DenseTexture& texture,
                                          double metres_per_pixel,
                                          const Pose2d& predicted,
                                          const CameraModel& camera);

}  // namespace topomap::engine

#endif  // TOPOMAP_CORE_ENGINE_PLACE_VIEWS_H_
