#include "core/engine/place_views.h"

#include "absl/strings/str_cat.h"
#include "core/features/homography_motion.h"

namespace topomap::engine {

absl::StatusOr<PlaceMatch> MatchPlaceView(const map::Place& place,
                                          const PlaceView& view,
                                          const features::DenseTexture& texture,
                                          double metres_per_pixel,
                                          const Pose2d& predicted,
                                          const CameraModel& camera) {
  if (!(view.metres_per_pixel > 0.0) || !(metres_per_pixel > 0.0)) {
    return absl::InvalidArgumentError(
        absl::StrCat("ground scales must be positive, got ",
                     view.metres_per_pixel, " and ", metres_per_pixel));
  }
  const Pose2d guess = Between(place.pose, predicted);
  absl::StatusOr<features::DenseMotion> dense =
      features::RegisterDenseNear(view.texture, texture, guess.heading,
                                  metres_per_pixel / view.metres_per_pixel);
  if (!dense.ok()) return dense.status();
  CameraModel at_view = camera;
  at_view.metres_per_pixel = view.metres_per_pixel;
  const features::PlanarMotion motion =
      features::MotionFromHomography(dense->homography, at_view);
  PlaceMatch match;
  match.place = place.id;
  match.pose = Compose(place.pose, motion.delta);
  match.scale = motion.scale;
  match.correlation = dense->correlation;
  return match;
}

}  // namespace topomap::engine
