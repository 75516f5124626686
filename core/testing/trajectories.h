#ifndef TOPOMAP_CORE_TESTING_TRAJECTORIES_H_
#define TOPOMAP_CORE_TESTING_TRAJECTORIES_H_

#include <Eigen/Core>
#include <vector>

#include "core/common/pose2d.h"

namespace topomap::testing {

// Ground-truth vehicle paths for tests and benchmarks. In every helper the
// camera's image x axis points along the direction of travel (heading is the
// direction of motion, see core/common/pose2d.h).

// `loops` counter-clockwise (in the y-down world: increasing angle) circles
// of `radius_m` around `centre`, `frames_per_loop` poses per circle, starting
// at angle 0 (centre + (radius, 0)). The first paper's experiment passes over
// the same reference three times: LoopTrajectory(c, r, n, 3).
// Returns frames_per_loop * loops poses (empty if either is <= 0).
std::vector<Pose2d> LoopTrajectory(const Eigen::Vector2d& centre,
                                   double radius_m, int frames_per_loop,
                                   int loops);

// A survey ("lawnmower") pattern: `lanes` straight lanes of `lane_length_m`
// along world x, `lane_spacing_m` apart along +y, alternately heading 0 and
// pi, joined by straight legs along +y. Poses are `step_m` apart along the
// path; the first is `origin` with heading 0. Empty if any argument <= 0.
std::vector<Pose2d> LawnmowerTrajectory(const Eigen::Vector2d& origin,
                                        double lane_length_m,
                                        double lane_spacing_m, int lanes,
                                        double step_m);

// `loops` laps of a rounded rectangle centred on `centre`: `width_m` x
// `height_m` overall, corners of `corner_radius_m` (clamped to half the
// shorter side; 0 = sharp corners, half the side = a stadium or circle),
// flown counter-clockwise as LoopTrajectory (from the middle of the right
// side, heading +y), `frames_per_loop` poses per lap evenly spaced by arc
// length, every lap the same poses. The heading is the path's tangent, so
// on a corner consecutive poses turn by step / corner_radius_m radians.
// Empty if frames_per_loop or loops <= 0 or a side is not > 0.
std::vector<Pose2d> RoundedRectangleTrajectory(const Eigen::Vector2d& centre,
                                               double width_m, double height_m,
                                               double corner_radius_m,
                                               int frames_per_loop, int loops);

// Perimeter of that rounded rectangle, metres.
double RoundedRectanglePerimeter(double width_m, double height_m,
                                 double corner_radius_m);

// The largest heading change between consecutive poses, radians (wrapped to
// [0, pi]); 0 for fewer than two poses.
double MaxHeadingChange(const std::vector<Pose2d>& poses);

// Length of the polyline through the poses' positions, metres.
double PathLength(const std::vector<Pose2d>& poses);

}  // namespace topomap::testing

#endif  // TOPOMAP_CORE_TESTING_TRAJECTORIES_H_
