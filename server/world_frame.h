#ifndef TOPOMAP_SERVER_WORLD_FRAME_H_
#define TOPOMAP_SERVER_WORLD_FRAME_H_

#include <Eigen/Core>

#include "absl/status/statusor.h"
#include "core/common/pose2d.h"
#include "core/engine/engine_types.h"
#include "topomap/v1/topomap.pb.h"

namespace topomap::server {

// The one place where a pose crosses between the engine's frame
// (core/common/pose2d.h: x right, y down, heading from +x towards +y) and a
// map's API world frame (topomap.proto WorldFrame, MapOptions.world_frame).
//
//   image frame: the engine's frame unchanged.
//   ENU (REP-103): x_enu = x, y_enu = -y, yaw_enu = -heading, wrapped into
//   (-pi, pi]: the image's columns point east, its rows run from north to
//   south, and a turn clockwise on the image is a turn clockwise seen from
//   above (negative yaw).
//
// The ENU map is a reflection of the plane, so each direction is its own
// inverse; ToWorld (engine -> API, outbound) and FromWorld (API -> engine,
// inbound) name the direction so that a call site says which way it goes.
// Standard deviations of the API are isotropic (one sigma in metres) and
// so are the same in both frames. Every call site of server/ converts
// through these: none does its own arithmetic.
//
// Pure functions; thread-safe.
Pose2d ToWorld(engine::ApiFrame frame, const Pose2d& pose);
Pose2d FromWorld(engine::ApiFrame frame, const Pose2d& pose);
Eigen::Vector2d ToWorld(engine::ApiFrame frame, const Eigen::Vector2d& p);
Eigen::Vector2d FromWorld(engine::ApiFrame frame, const Eigen::Vector2d& p);
// A bare heading (LocalizeRequest.heading_prior), radians, wrapped.
double HeadingToWorld(engine::ApiFrame frame, double heading);
double HeadingFromWorld(engine::ApiFrame frame, double heading);

// MapOptions.world_frame: UNSPECIFIED and IMAGE are the image frame;
// InvalidArgument "options.world_frame: ..." for a value this build does
// not know.
absl::StatusOr<engine::ApiFrame> ApiFrameFromProto(v1::WorldFrame frame);
// Never UNSPECIFIED: the frame in force.
v1::WorldFrame ApiFrameToProto(engine::ApiFrame frame);
// "image" or "enu" (the console's and the web page's name for it).
const char* ApiFrameName(engine::ApiFrame frame);

}  // namespace topomap::server

#endif  // TOPOMAP_SERVER_WORLD_FRAME_H_
