#include "server/world_frame.h"

#include "absl/strings/str_cat.h"

namespace topomap::server {
namespace {

bool IsEnu(engine::ApiFrame frame) { return frame == engine::ApiFrame::kEnu; }

// The ENU reflection, y -> -y and heading -> -heading; its own inverse.
// 0.0 - v, not -v: a 0 stays +0 (no "-0" in JSON and exports).
double Negate(double v) { return 0.0 - v; }
Pose2d Reflect(const Pose2d& p) {
  return {p.x, Negate(p.y), WrapAngle(Negate(p.heading))};
}

}  // namespace

Pose2d ToWorld(engine::ApiFrame frame, const Pose2d& pose) {
  return IsEnu(frame) ? Reflect(pose) : pose;
}

Pose2d FromWorld(engine::ApiFrame frame, const Pose2d& pose) {
  return IsEnu(frame) ? Reflect(pose) : pose;
}

Eigen::Vector2d ToWorld(engine::ApiFrame frame, const Eigen::Vector2d& p) {
  return IsEnu(frame) ? Eigen::Vector2d(p.x(), Negate(p.y())) : p;
}

Eigen::Vector2d FromWorld(engine::ApiFrame frame, const Eigen::Vector2d& p) {
  return IsEnu(frame) ? Eigen::Vector2d(p.x(), Negate(p.y())) : p;
}

double HeadingToWorld(engine::ApiFrame frame, double heading) {
  return IsEnu(frame) ? WrapAngle(Negate(heading)) : heading;
}

double HeadingFromWorld(engine::ApiFrame frame, double heading) {
  return IsEnu(frame) ? WrapAngle(Negate(heading)) : heading;
}

absl::StatusOr<engine::ApiFrame> ApiFrameFromProto(v1::WorldFrame frame) {
  switch (frame) {
    case v1::WORLD_FRAME_UNSPECIFIED:
    case v1::WORLD_FRAME_IMAGE:
      return engine::ApiFrame::kImage;
    case v1::WORLD_FRAME_ENU:
      return engine::ApiFrame::kEnu;
    default:
      return absl::InvalidArgumentError(absl::StrCat(
          "options.world_frame: unknown value ", static_cast<int>(frame),
          "; WORLD_FRAME_IMAGE or WORLD_FRAME_ENU"));
  }
}

v1::WorldFrame ApiFrameToProto(engine::ApiFrame frame) {
  return IsEnu(frame) ? v1::WORLD_FRAME_ENU : v1::WORLD_FRAME_IMAGE;
}

const char* ApiFrameName(engine::ApiFrame frame) {
  return IsEnu(frame) ? "enu" : "image";
}

}  // namespace topomap::server
