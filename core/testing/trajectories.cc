#include "core/testing/trajectories.h"

#include <algorithm>
#include <cmath>

namespace topomap::testing {
namespace {

double ClampedCornerRadius(double width_m, double height_m, double r) {
  return std::clamp(r, 0.0, 0.5 * std::min(width_m, height_m));
}

}  // namespace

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

double RoundedRectanglePerimeter(double width_m, double height_m,
                                 double corner_radius_m) {
  const double r = ClampedCornerRadius(width_m, height_m, corner_radius_m);
  return 2.0 * (width_m - 2 * r) + 2.0 * (height_m - 2 * r) + 2.0 * M_PI * r;
}

std::vector<Pose2d> RoundedRectangleTrajectory(const Eigen::Vector2d& centre,
                                               double width_m, double height_m,
                                               double corner_radius_m,
                                               int frames_per_loop, int loops) {
  std::vector<Pose2d> poses;
  if (frames_per_loop <= 0 || loops <= 0 || !(width_m > 0.0) ||
      !(height_m > 0.0)) {
    return poses;
  }
  const double r = ClampedCornerRadius(width_m, height_m, corner_radius_m);
  const double a = width_m - 2 * r, b = height_m - 2 * r;  // straight parts
  const double quarter = 0.5 * M_PI * r;
  // Side k (0: right, 1: bottom, 2: left, 3: top in the y-down world) is
  // flown at heading pi/2 + k pi/2, then the corner turns by pi/2 about the
  // corner centre. The lap starts half-way along the right side.
  const double side[4] = {b, a, b, a};
  const Eigen::Vector2d corner[4] = {centre + Eigen::Vector2d(a / 2, b / 2),
                                     centre + Eigen::Vector2d(-a / 2, b / 2),
                                     centre + Eigen::Vector2d(-a / 2, -b / 2),
                                     centre + Eigen::Vector2d(a / 2, -b / 2)};
  const double perimeter = RoundedRectanglePerimeter(width_m, height_m, r);
  auto at = [&](double s) -> Pose2d {
    s = std::fmod(s + b / 2, perimeter);  // from the right side's start
    for (int k = 0; k < 4; ++k) {
      const double heading = M_PI / 2 + k * M_PI / 2;
      const double phi0 = k * M_PI / 2;  // corner k's start angle
      const Eigen::Vector2d dir(std::cos(heading), std::sin(heading));
      // The side ends where corner k begins.
      const Eigen::Vector2d end =
          corner[k] + r * Eigen::Vector2d(std::cos(phi0), std::sin(phi0));
      if (s < side[k]) {
        const Eigen::Vector2d p = end - dir * (side[k] - s);
        return {p.x(), p.y(), WrapAngle(heading)};
      }
      s -= side[k];
      if (s < quarter) {
        const double phi = phi0 + s / r;
        const Eigen::Vector2d p =
            corner[k] + r * Eigen::Vector2d(std::cos(phi), std::sin(phi));
        return {p.x(), p.y(), WrapAngle(phi + M_PI / 2)};
      }
      s -= quarter;
    }
    // Rounding at the very end of the lap: its start.
    return {centre.x() + width_m / 2, centre.y(), M_PI / 2};
  };
  poses.reserve(static_cast<size_t>(frames_per_loop) * loops);
  for (int i = 0; i < frames_per_loop * loops; ++i) {
    poses.push_back(at(perimeter * (i % frames_per_loop) / frames_per_loop));
  }
  return poses;
}

double MaxHeadingChange(const std::vector<Pose2d>& poses) {
  double most = 0.0;
  for (size_t i = 1; i < poses.size(); ++i) {
    most = std::max(
        most, std::abs(WrapAngle(poses[i].heading - poses[i - 1].heading)));
  }
  return most;
}

double PathLength(const std::vector<Pose2d>& poses) {
  double length = 0.0;
  for (size_t i = 1; i < poses.size(); ++i) {
    length += Distance(poses[i - 1], poses[i]);
  }
  return length;
}

}  // namespace topomap::testing
