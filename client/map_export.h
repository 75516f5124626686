#ifndef TOPOMAP_CLIENT_MAP_EXPORT_H_
#define TOPOMAP_CLIENT_MAP_EXPORT_H_

#include <string>

#include "absl/status/statusor.h"
#include "client/topomap_client.h"

namespace topomap::client {

// Standard file formats of what GetMapGraph returns, for tools outside
// topomap (evo, QGIS, spreadsheets). Poses are in the map's world frame
// (MapOptions.world_frame, as the API gives them: metres; in the image
// frame x right, y down, heading from +x towards +y; in ENU x east, y
// north, heading counter-clockwise from east, so that a TUM or KITTI
// rotation about z is REP-103's yaw).
// Pure functions; thread-safe.

// One vehicle's trajectory as CSV: a header line, then one line per frame
// in (run, sequence) order,
//   sequence,placed,x,y,heading,odometry_x,odometry_y,odometry_heading,
//   timestamp_us,run
// (the corrected pose, then the odometry's prediction, then the frame's
// capture time as it was sent, microseconds). Frames of a vehicle not yet
// placed on the map are included with placed = 0.
std::string TrajectoryCsv(const v1::VehicleTrack& track);

// The placed frames of one vehicle's trajectory in the TUM RGB-D format
// (as evo and the TUM benchmark tools read it): per frame one line
//   timestamp tx ty tz qx qy qz qw
// with the capture time in seconds (six decimals, exact), the corrected
// pose's position (tz = 0) and its heading as a rotation about z, the
// unit quaternion (0, 0, sin(heading / 2), cos(heading / 2)). A first
// line starting with '#' names the columns. When the track's placed frames
// are of more than one run (Frame.run), a comment line `# run N` starts
// each run's frames (evo and the TUM tools skip '#' lines); TrackOfRun
// keeps one run.
std::string TrajectoryTum(const v1::VehicleTrack& track);

// The placed frames of one vehicle's trajectory in the KITTI odometry
// format: per frame one line of 12 numbers, the row-major 3 x 4 matrix
// [R | t] of the corrected pose as a rotation by `heading` about z and a
// translation (x, y, 0). KITTI poses have no timestamps: line i is the
// i-th placed frame (TrajectoryTum and TrajectoryCsv carry the times).
// Nor runs: the runs of the track follow each other (TrackOfRun keeps one).
std::string TrajectoryKitti(const v1::VehicleTrack& track);

// The KITTI odometry format's times.txt for TrajectoryKitti's lines: per
// placed frame one line, its capture time in seconds since the first
// placed frame's ("%e", as KITTI writes them; exact to the microsecond
// for sequences under about 11 days).
std::string TrajectoryKittiTimes(const v1::VehicleTrack& track);

// The map's places (Point features: place_id, vehicle_id, heading,
// timestamp_us) and place edges (LineString features: a, b, weight_m,
// edge_kind "odometry" or "revisit") as one GeoJSON FeatureCollection.
// Coordinates are map metres, not WGS84 longitude/latitude: the collection
// says so in its "topomap" member (frame, units, map id); `frame` is the
// map's world frame, which the graph's poses are in.
std::string MapGeoJson(const std::string& map_id, const MapGraph& graph,
                       v1::WorldFrame frame = v1::WORLD_FRAME_IMAGE);

// `track` with only the frames of run `run` (its vehicle description
// unchanged); NotFound naming the runs the track has when `run` is none
// of them.
absl::StatusOr<v1::VehicleTrack> TrackOfRun(const v1::VehicleTrack& track,
                                            int64_t run);

// The track of `vehicle` in `graph`; NotFound naming the vehicles there.
absl::StatusOr<const v1::VehicleTrack*> FindTrack(const MapGraph& graph,
                                                  const std::string& map_id,
                                                  const std::string& vehicle);

}  // namespace topomap::client

#endif  // TOPOMAP_CLIENT_MAP_EXPORT_H_
