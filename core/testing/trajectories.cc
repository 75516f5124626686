#include "core/testing/trajectories.h"

#include <cmath>

namespace topomap::testing {

std::vector<Pose2d> LoopTrajectory(const Eigen::Vector2d& centre,
                                   double radius_m, int frames_per_loop,
                                   int loops) {
  std::vector<Pose2d> poses;
  if (frames_per_loop <= 0 || loops <= 0 || !(radius_m > 0.0)) return poses;
  poses.reserve(static_cast<size_t>(frames_per_loop) * loops);
  for (int i = 0; i < frames_per_loop * loops; ++i) {
    const double a = 2.0 * M_PI * i / frames_per_loop;
    // The tangent of (cos a, sin a) is (-sin a, cos a): angle a + pi/2.
    poses.push_back({centre.x() + radius_m * std::cos(a),
                     centre.y() + radius_m * std::sin(a),
                     WrapAngle(a + M_PI / 2.0)});
  }
  return poses;
}

std::vector<Pose2d> LawnmowerTrajectory(const Eigen::Vector2d& origin,
                                        double lane_length_m,
                                        double lane_spacing_m, int lanes,
                                        double step_m) {
  std::vector<Pose2d> poses;
  if (!(lane_length_m > 0.0) || !(lane_spacing_m > 0.0) || lanes <= 0 ||
      !(step_m > 0.0)) {
    return poses;
  }
  Eigen::Vector2d p = origin;
  // Walks one straight leg of `length` in direction `heading`, emitting a
  // pose every step_m, excluding the leg's end (the next leg starts there).
  auto leg = [&](double length, double heading) {
    const Eigen::Vector2d dir(std::cos(heading), std::sin(heading));
    const int steps = static_cast<int>(std::lround(length / step_m));
    for (int i = 0; i < steps; ++i) {
      poses.push_back({p.x(), p.y(), WrapAngle(heading)});
      p += dir * (length / steps);
    }
  };
  for (int lane = 0; lane < lanes; ++lane) {
    leg(lane_length_m, lane % 2 == 0 ? 0.0 : M_PI);
    if (lane + 1 < lanes) leg(lane_spacing_m, M_PI / 2.0);
  }
  poses.push_back({p.x(), p.y(), lanes % 2 == 1 ? 0.0 : M_PI});
  return poses;
}

double PathLength(const std::vector<Pose2d>& poses) {
  double length = 0.0;
  for (size_t i = 1; i < poses.size(); ++i) {
    length += Distance(poses[i - 1], poses[i]);
  }
  return length;
}

}  // namespace topomap::testing
