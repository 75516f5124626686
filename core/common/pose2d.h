#ifndef TOPOMAP_CORE_COMMON_POSE2D_H_
#define TOPOMAP_CORE_COMMON_POSE2D_H_

#include <Eigen/Core>
#include <cmath>

namespace topomap {

// The planar pose of a down-looking camera over the sea floor.
//
// Conventions, used everywhere in topomap:
//  * The world frame is a plane in metres. Its axes coincide with the image
//    axes (x to the right, y down the rows) of a camera at heading 0.
//  * `heading` (radians) rotates the camera's image axes into the world:
//    a pixel p of a frame taken at pose (t, heading) with scale s metres per
//    pixel and principal point c sees the world point
//        W = t + s * R(heading) * (p - c),   R(a) = [cos a, -sin a; sin a, cos
//        a]
//    so `t` is the world point under the image centre.
struct Pose2d {
  double x = 0.0;
  double y = 0.0;
  double heading = 0.0;  // radians, wrapped to (-pi, pi]

  Eigen::Vector2d translation() const { return {x, y}; }
  Eigen::Matrix2d rotation() const {
    const double c = std::cos(heading), s = std::sin(heading);
    Eigen::Matrix2d r;
    r << c, -s, s, c;
    return r;
  }
};

// Wraps an angle to (-pi, pi].
inline double WrapAngle(double a) {
  a = std::remainder(a, 2.0 * M_PI);
  return a <= -M_PI ? a + 2.0 * M_PI : a;
}

// `pose` followed by `delta` expressed in `pose`'s body frame.
inline Pose2d Compose(const Pose2d& pose, const Pose2d& delta) {
  const Eigen::Vector2d t =
      pose.translation() + pose.rotation() * delta.translation();
  return {t.x(), t.y(), WrapAngle(pose.heading + delta.heading)};
}

// The delta such that Compose(from, delta) == to.
inline Pose2d Between(const Pose2d& from, const Pose2d& to) {
  const Eigen::Vector2d t =
      from.rotation().transpose() * (to.translation() - from.translation());
  return {t.x(), t.y(), WrapAngle(to.heading - from.heading)};
}

inline double Distance(const Pose2d& a, const Pose2d& b) {
  return std::hypot(a.x - b.x, a.y - b.y);
}

}  // namespace topomap

#endif  // TOPOMAP_CORE_COMMON_POSE2D_H_
