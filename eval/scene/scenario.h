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
// two cameras: the main one (320 x 240 or 640 x 480, 5 mm per pixel at the
// nominal altitude) and an optional cheaper, noisier one (half the
// resolution, the same footprint) for the fusion experiment.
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
    // distance between consecutive frames along the path, metres. The lanes
    // are 0.8 m apart: a third of the 1.2 m footprint overlaps.
    double lane_length_m = 4.0;
    double step_m = 0.03;
    int image_width = 320;  // 320 x 240 or 640 x 480
    int level = 0;          // WaterConditions::Level
    uint32_t seed = 1;
    int seabed_px = 2048;  // square mosaic side, 5 mm per pixel
    std::string data_dir;  // opencv-doc photographs
  };

  static absl::StatusOr<std::unique_ptr<Scenario>> Create(const Options& o);

  const Options& options() const { return options_; }
  const std::vector<VehicleTrack>& vehicles() const { return vehicles_; }
  const WaterConditions& water() const { return water_; }
  // The camera models the server is told about (altitude from the
  // altimeter, per frame). Nominal altitude 1.6 m, fx = width.
  CameraModel MainCamera() const;
  CameraModel SecondCamera() const;

  SensorFrame MainFrame(int vehicle, int index) const;
  // The second camera: half the pixels over the same footprint, twice the
  // sensor noise, JPEG quality 70, its own noise seed.
  SensorFrame SecondFrame(int vehicle, int index) const;

 private:
  Scenario(Options o, testing::SyntheticSeabed seabed);
  SensorFrame Render(int vehicle, int index, const CameraModel& camera,
                     const WaterConditions& water, int jpeg_quality,
                     uint64_t seed) const;

  Options options_;
  testing::SyntheticSeabed seabed_;
  WaterConditions water_;
  std::vector<VehicleTrack> vehicles_;
};

// The nominal altitude of the evaluation's cameras, metres.
inline constexpr double kNominalAltitudeM = 1.6;

}  // namespace topomap::eval

#endif  // TOPOMAP_EVAL_SCENE_SCENARIO_H_
