#ifndef TOPOMAP_EVAL_SCENE_SCENARIO_H_
#define TOPOMAP_EVAL_SCENE_SCENARIO_H_

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "core/common/camera_model.h"
#include "core/common/pose2d.h"
#include "core/testing/synthetic_seabed.h"
#include "eval/scene/water_conditions.h"

namespace topomap::eval {

// One vehicle's ground truth: a pose and an altitude per frame, and where
// each frame sits in the flight plan, so experiments can score a pass or a
// lane without re-deriving the plan from the poses.
struct VehicleTrack {
  std::string id;
  std::vector<Pose2d> poses;
  std::vector<double> altitudes_m;
  // Per frame: the pass (0-based: a circle of a loop path, one flight of
  // the survey), or -1 on the transit leg that brings a surveying vehicle
  // back to the first lane's start between passes.
  std::vector<int> pass;
  // Per frame: the survey lane (0-based) being flown, or -1 off the lanes
  // (the legs joining them, the transit, and every frame of a loop path).
  std::vector<int> lane;
  int frames() const { return static_cast<int>(poses.size()); }
};

// What one sensor delivers for one frame.
struct SensorFrame {
  std::vector<uint8_t> jpeg;  // the encoded colour image
  double altimeter_m = 0.0;   // measured altitude (with the altimeter's error)
};

// A survey: a seabed, vehicles flying over it, the water they fly in, and
// two cameras: the main one (320 x 240 or 640 x 480, by default 5 mm per
// pixel of the 320 px camera at the nominal altitude, a 1.6 x 1.2 m
// footprint) and an optional cheaper, noisier one (half the resolution, the
// same footprint) for the fusion experiment.
//
// Every frame is a pure function of (scenario, vehicle, index): the same
// scenario renders the same bytes, so experiments repeat exactly.
// Thread-compatible; const methods may run concurrently.
class Scenario {
 public:
  enum class Path {
    kLoop3,      // the first paper's Figure 9: one circle flown three times
    kLawnmower,  // a survey of four parallel lanes, flown `loops` times
    kCrossing,   // `vehicles` loops whose centres ring the seabed's centre
    // A rounded square of loop_length_m centred on the seabed, flown
    // `loops` times over the same poses, frames step_fraction of the
    // footprint's width apart, corners as tight as turn_rate_deg asks.
    kCourse,
  };

  // What the floor is made of. Regions (sand, dark patches) are centred on
  // vehicle 0's first pass, so its path crosses every one of them.
  enum class SeabedKind {
    kMixed,     // the built-in list of opencv-doc photographs
    kTextures,  // other opencv-doc photographs, none of the built-in list
    // kMixed with two sand areas (1.25 footprint widths in radius) at 30% and
    // 75% of the first pass: stretches with only a few SIFT key points.
    kSand,
    // kMixed with three darker patches (one footprint width in radius, 0.3
    // of the brightness) at 15%, 50% and 85% of the first pass.
    kDark,
  };

  struct Options {
    Path path = Path::kLoop3;
    int frames_per_loop = 342;  // kLoop3, kCrossing
    // kLoop3, kCrossing: circles flown. kLawnmower: times the survey is
    // flown; between two flights a straight transit leg returns the vehicle
    // to the first lane's start, so the re-survey flies the same lanes in
    // the same order and the frames stay continuous for the odometry.
    int loops = 3;
    int vehicles = 2;  // kCrossing
    // kLawnmower: the lanes' length (shortened to fit the seabed) and the
    // distance between consecutive frames along the path, metres, at most
    // 60 pixels of the 320 px camera (0.3 m at 5 mm per pixel). The lanes
    // are 160 such pixels apart (0.8 m at 5 mm): a third of the footprint's
    // 240 px height overlaps the lane before.
    double lane_length_m = 4.0;
    double step_m = 0.03;
    int lanes = 4;          // kLawnmower; they must fit the seabed
    int image_width = 320;  // 320 x 240 or 640 x 480
    int level = 0;          // WaterConditions::Level
    uint32_t seed = 1;
    int seabed_px = 2048;  // square mosaic side, pixels
    std::string data_dir;  // opencv-doc photographs

    // Ground size of one pixel of the 320 px camera at the nominal
    // altitude, metres (a 640 px camera has half of it over the same
    // footprint, 320 x 240 of these pixels): 0.005 gives a 1.6 x 1.2 m
    // footprint, 0.01 a 3.2 x 2.4 m one. In (0, 0.05].
    double metres_per_pixel = 0.005;
    // The mosaic's pixel, metres; 0 = metres_per_pixel (the camera then sees
    // the mosaic about one to one). Coarser is allowed (the frames are
    // upsampled, softer); finer aliases, as no low-pass is applied.
    double seabed_metres_per_pixel = 0.0;
    // The square seabed's side, metres; 0 = seabed_px mosaic pixels. At
    // most 16384 mosaic pixels (25 m at 1 cm is a 2500 px mosaic).
    double seabed_side_m = 0.0;
    SeabedKind seabed = SeabedKind::kMixed;
    // kCourse only: length of one lap, metres; the distance between
    // consecutive frames as a fraction of the footprint's width, (0, 0.6];
    // the largest heading change between consecutive frames wanted,
    // degrees, (0, 45]: the corners get radius step / rate, or the largest
    // that fits (then they turn faster: a lap of n frames turns at least
    // 360 / n degrees a frame).
    double loop_length_m = 46.0;
    double step_fraction = 0.1;
    double turn_rate_deg = 10.0;
    // Whether frames carry the altimeter's reading (Observation.altitude_m).
    // Without it the server knows only the camera model's nominal altitude
    // while the true altitude swells.
    bool send_altimeter = true;
    // The altitude swell's relative amplitude; < 0 = the water level's
    // WaterConditions::altitude_variation.
    double altitude_variation = -1.0;
  };

  static absl::StatusOr<std::unique_ptr<Scenario>> Create(const Options& o);

  const Options& options() const { return options_; }
  const std::vector<VehicleTrack>& vehicles() const { return vehicles_; }
  const WaterConditions& water() const { return water_; }
  // The camera models the server is told about (altitude from the
  // altimeter, per frame, when the scenario sends it). Nominal altitude
  // 1.6 m, fx = 1.6 / metres_per_pixel * width / 320 (fx = width at 5 mm).
  CameraModel MainCamera() const;
  CameraModel SecondCamera() const;

  SensorFrame MainFrame(int vehicle, int index) const;
  // The second camera: half the pixels over the same footprint, twice the
  // sensor noise, JPEG quality 70, its own noise seed.
  SensorFrame SecondFrame(int vehicle, int index) const;
  // A held-out view: the main camera at Compose(pose of `index`, offset)
  // and that frame's altitude and water, with another sensor-noise seed
  // (MainFrame's is 11). OutOfRange when its footprint leaves the seabed.
  absl::StatusOr<SensorFrame> MainFrameAt(int vehicle, int index,
                                          const Pose2d& offset,
                                          uint64_t noise_seed) const;

  // Width of the main camera's footprint at the nominal altitude, metres.
  double FootprintWidthM() const;
  const testing::SyntheticSeabed& seabed() const { return seabed_; }

 private:
  Scenario(Options o, std::vector<VehicleTrack> vehicles,
           testing::SyntheticSeabed seabed);
  SensorFrame Render(int vehicle, int index, const Pose2d& pose,
                     const CameraModel& camera, const WaterConditions& water,
                     int jpeg_quality, uint64_t seed) const;

  Options options_;
  testing::SyntheticSeabed seabed_;
  WaterConditions water_;
  std::vector<VehicleTrack> vehicles_;
};

// The nominal altitude of the evaluation's cameras, metres.
inline constexpr double kNominalAltitudeM = 1.6;

}  // namespace topomap::eval

#endif  // TOPOMAP_EVAL_SCENE_SCENARIO_H_
