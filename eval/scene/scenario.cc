#include "eval/scene/scenario.h"

#include <cmath>
#include <numbers>
#include <opencv2/core.hpp>

#include "absl/strings/str_cat.h"
#include "core/testing/image_encoding.h"
#include "core/testing/trajectories.h"

namespace topomap::eval {
namespace {

// Altitude along a track: a slow swell of the given relative amplitude.
std::vector<double> Altitudes(int n, double variation, double phase) {
  std::vector<double> a(n);
  for (int i = 0; i < n; ++i) {
    a[i] = kNominalAltitudeM *
           (1.0 +
            variation * std::sin(2.0 * std::numbers::pi * i / 240.0 + phase));
  }
  return a;
}

// The survey flown `flights` times: the lanes of LawnmowerTrajectory, then
// between two flights a straight transit from the last lane's end back to
// the first lane's start. Consecutive poses stay at most `step_m` apart
// (a turn in place at each corner, as at the lanes' own corners), so the
// odometry never loses the previous frame.
void SurveyTrack(const Eigen::Vector2d& origin, double lane_length_m, int lanes,
                 double lane_spacing_m, double step_m, int flights,
                 VehicleTrack* t) {
  const std::vector<Pose2d> survey = testing::LawnmowerTrajectory(
      origin, lane_length_m, lane_spacing_m, lanes, step_m);
  // The lanes head 0 or pi and the legs joining them pi/2: a lane begins
  // wherever the heading leaves pi/2.
  std::vector<int> lane_of(survey.size());
  int lane = 0;
  for (size_t i = 0; i < survey.size(); ++i) {
    const bool on_lane = std::abs(std::sin(survey[i].heading)) < 0.5;
    if (on_lane && i > 0 && lane_of[i - 1] < 0) ++lane;
    lane_of[i] = on_lane ? lane : -1;
  }
  const Pose2d end = survey.back();
  const Eigen::Vector2d home = origin - Eigen::Vector2d(end.x, end.y);
  const int transit_steps =
      std::max(1, static_cast<int>(std::lround(home.norm() / step_m)));
  const double transit_heading = std::atan2(home.y(), home.x());
  for (int flight = 0; flight < flights; ++flight) {
    if (flight > 0) {
      // Both ends excluded: the last lane's end is already in the track and
      // the first lane's start begins the next flight.
      for (int k = 1; k < transit_steps; ++k) {
        const Eigen::Vector2d p =
            Eigen::Vector2d(end.x, end.y) + home * (double(k) / transit_steps);
        t->poses.push_back({p.x(), p.y(), WrapAngle(transit_heading)});
        t->pass.push_back(-1);
        t->lane.push_back(-1);
      }
    }
    for (size_t i = 0; i < survey.size(); ++i) {
      t->poses.push_back(survey[i]);
      t->pass.push_back(flight);
      t->lane.push_back(lane_of[i]);
    }
  }
}

// Labels of a loop path: one pass per circle, no lanes.
void LabelLoops(int frames_per_loop, VehicleTrack* t) {
  for (int i = 0; i < t->frames(); ++i) {
    t->pass.push_back(i / frames_per_loop);
    t->lane.push_back(-1);
  }
}

// Other opencv-doc photographs than the seabed's built-in list, for a
// seabed kind the defaults were never tuned on.
const char* const kTexturePhotos[] = {
    "aloeR.jpg",    "basketball2.png",  "rubberwhale2.png", "stuff.jpg",
    "smarties.png", "ela_original.jpg", "chicky_512.png",   "pca_test1.jpg",
};

absl::Status Validate(const Scenario::Options& o) {
  if (o.image_width != 320 && o.image_width != 640) {
    return absl::InvalidArgumentError("image_width must be 320 or 640");
  }
  if (o.frames_per_loop < 8 || o.loops < 1) {
    return absl::InvalidArgumentError("frames_per_loop >= 8 and loops >= 1");
  }
  if (!(o.metres_per_pixel > 0.0 && o.metres_per_pixel <= 0.05) ||
      !(o.seabed_metres_per_pixel >= 0.0) || !(o.seabed_side_m >= 0.0)) {
    return absl::InvalidArgumentError(
        "metres_per_pixel must be in (0, 0.05], seabed_metres_per_pixel and "
        "seabed_side_m >= 0");
  }
  // Consecutive survey frames must overlap well, also across a corner's
  // quarter turn (the footprint is 320 x 240 pixels).
  if (!(o.step_m > 0.0 && o.step_m <= 60.0 * o.metres_per_pixel) ||
      !(o.lane_length_m > 0.0) || o.lanes < 1) {
    return absl::InvalidArgumentError(
        "step_m must be in (0, 60 pixels], lane_length_m > 0 and lanes >= 1");
  }
  if (o.path == Scenario::Path::kCourse &&
      (!(o.step_fraction > 0.0 && o.step_fraction <= 0.6) ||
       !(o.turn_rate_deg > 0.0 && o.turn_rate_deg <= 45.0) ||
       !(o.loop_length_m > 0.0))) {
    return absl::InvalidArgumentError(
        "step_fraction must be in (0, 0.6], turn_rate_deg in (0, 45] and "
        "loop_length_m > 0");
  }
  return absl::OkStatus();
}

// The course: a rounded square of perimeter L = 4 w - (8 - 2 pi) r whose
// corners turn by step / r a frame, r as small as the wanted rate asks and
// at most what fits inside `avail` metres (a circle at the most).
absl::StatusOr<VehicleTrack> CourseTrack(const Scenario::Options& o,
                                         const Eigen::Vector2d& centre,
                                         double avail, double footprint_m) {
  const double length = o.loop_length_m;
  if (length / 4 > avail) {
    return absl::InvalidArgumentError(absl::StrCat(
        "loop_length_m ", length, " does not fit the seabed: at most ",
        4 * avail, " m for this seabed side and footprint"));
  }
  const double step = o.step_fraction * footprint_m;
  const int frames = std::max(8, static_cast<int>(std::lround(length / step)));
  const double k = 8.0 - 2.0 * std::numbers::pi;
  const double r_fit =
      std::min(length / (2 * std::numbers::pi), (4 * avail - length) / k);
  const double r = std::min(
      (length / frames) / (o.turn_rate_deg * std::numbers::pi / 180), r_fit);
  const double side = (length + k * r) / 4;
  VehicleTrack t;
  t.id = "auv-1";
  t.poses = testing::RoundedRectangleTrajectory(centre, side, side, r, frames,
                                                o.loops);
  LabelLoops(frames, &t);
  return t;
}

// The regions of a seabed kind, centred on vehicle 0's first pass.
std::vector<testing::SeabedRegion> Regions(Scenario::SeabedKind kind,
                                           const VehicleTrack& t,
                                           double footprint_m) {
  using Kind = testing::SeabedRegion::Kind;
  std::vector<double> at;
  Kind what = Kind::kSand;
  double radius = 0;
  switch (kind) {
    case Scenario::SeabedKind::kMixed:
    case Scenario::SeabedKind::kTextures:
      return {};
    case Scenario::SeabedKind::kSand:
      at = {0.30, 0.75};
      radius = 1.25 * footprint_m;
      break;
    case Scenario::SeabedKind::kDark:
      at = {0.15, 0.50, 0.85};
      what = Kind::kDark;
      radius = footprint_m;
      break;
  }
  int first_pass = 0;
  while (first_pass < t.frames() && t.pass[first_pass] == 0) ++first_pass;
  std::vector<testing::SeabedRegion> regions;
  for (double f : at) {
    const Pose2d& p = t.poses[static_cast<int>(f * first_pass)];
    regions.push_back({what, p.translation(), radius});
  }
  return regions;
}

}  // namespace

Scenario::Scenario(Options o, std::vector<VehicleTrack> vehicles,
                   testing::SyntheticSeabed seabed)
    : options_(std::move(o)),
      seabed_(std::move(seabed)),
      water_(WaterConditions::Level(options_.level)),
      vehicles_(std::move(vehicles)) {}

absl::StatusOr<std::unique_ptr<Scenario>> Scenario::Create(const Options& o) {
  if (absl::Status s = Validate(o); !s.ok()) return s;
  const double mpp = o.metres_per_pixel;
  const double mosaic_mpp =
      o.seabed_metres_per_pixel > 0 ? o.seabed_metres_per_pixel : mpp;
  const int seabed_px =
      o.seabed_side_m > 0
          ? static_cast<int>(std::lround(o.seabed_side_m / mosaic_mpp))
          : o.seabed_px;
  const double side = seabed_px * mosaic_mpp;
  const Eigen::Vector2d centre(side / 2, side / 2);
  const double footprint_m = 320.0 * mpp;
  // Keep every frame's footprint on the seabed: the image diagonal at the
  // highest altitude, with margin.
  const double half_diag = 0.5 * std::hypot(320.0, 240.0) * mpp * 1.3;
  const double variation =
      o.altitude_variation >= 0
          ? o.altitude_variation
          : WaterConditions::Level(o.level).altitude_variation;
  std::vector<VehicleTrack> vehicles;
  switch (o.path) {
    case Path::kLoop3: {
      const double r = std::min(1.5, side / 2 - half_diag - 0.2);
      VehicleTrack t;
      t.id = "auv-1";
      t.poses = testing::LoopTrajectory(centre, r, o.frames_per_loop, o.loops);
      t.altitudes_m = Altitudes(t.frames(), variation, 0.0);
      LabelLoops(o.frames_per_loop, &t);
      vehicles.push_back(std::move(t));
      break;
    }
    case Path::kLawnmower: {
      const double margin = half_diag + 0.2;
      // A third of the footprint's height overlaps the lane before.
      const double spacing = 160.0 * mpp;
      const double lane = std::min(o.lane_length_m, side - 2 * margin);
      if ((o.lanes - 1) * spacing > side - 2 * margin) {
        return absl::InvalidArgumentError(absl::StrCat(
            o.lanes, " lanes ", spacing, " m apart do not fit the seabed"));
      }
      VehicleTrack t;
      t.id = "auv-1";
      SurveyTrack({margin, margin}, lane, o.lanes, spacing, o.step_m, o.loops,
                  &t);
      t.altitudes_m = Altitudes(t.frames(), variation, 0.0);
      vehicles.push_back(std::move(t));
      break;
    }
    case Path::kCrossing: {
      // Loops whose centres sit on a ring of half their radius: every loop
      // passes near every other one's centre, so the vehicles cross each
      // other's paths twice per loop.
      const double r = std::min(1.2, (side / 2 - half_diag - 0.2) / 1.5);
      const int n = std::max(1, o.vehicles);
      for (int v = 0; v < n; ++v) {
        const double a = 2.0 * std::numbers::pi * v / n;
        const Eigen::Vector2d c =
            centre + 0.5 * r * Eigen::Vector2d(std::cos(a), std::sin(a));
        VehicleTrack t;
        t.id = absl::StrCat("auv-", v + 1);
        t.poses = testing::LoopTrajectory(c, r, o.frames_per_loop, o.loops);
        t.altitudes_m = Altitudes(t.frames(), variation, v * 1.7);
        LabelLoops(o.frames_per_loop, &t);
        vehicles.push_back(std::move(t));
      }
      break;
    }
    case Path::kCourse: {
      auto t =
          CourseTrack(o, centre, side - 2 * (half_diag + 0.2), footprint_m);
      if (!t.ok()) return t.status();
      t->altitudes_m = Altitudes(t->frames(), variation, 0.0);
      vehicles.push_back(*std::move(t));
      break;
    }
  }

  testing::SeabedOptions so;
  so.width_px = so.height_px = seabed_px;
  so.metres_per_pixel = mosaic_mpp;
  so.seed = o.seed;
  so.data_dir = o.data_dir;
  if (o.seabed == SeabedKind::kTextures) {
    so.photos.assign(std::begin(kTexturePhotos), std::end(kTexturePhotos));
  }
  so.regions = Regions(o.seabed, vehicles.at(0), footprint_m);
  auto seabed = testing::SyntheticSeabed::Create(so);
  if (!seabed.ok()) return seabed.status();
  std::unique_ptr<Scenario> s(
      new Scenario(o, std::move(vehicles), *std::move(seabed)));
  for (const VehicleTrack& t : s->vehicles_) {
    for (const Pose2d& p : t.poses) {
      if (!s->seabed_.Contains(p, s->MainCamera())) {
        return absl::InternalError("a frame's footprint leaves the seabed");
      }
    }
  }
  return s;
}

double Scenario::FootprintWidthM() const {
  return 320.0 * options_.metres_per_pixel;
}

CameraModel Scenario::MainCamera() const {
  CameraModel c = CameraModel::FromMetresPerPixel(
      options_.image_width, options_.image_width * 3 / 4, 0.0);
  // Ground sampling from the altitude: metres_per_pixel at 1.6 m for 320 px;
  // a 640 px camera has twice the focal length over the same footprint.
  c.fx = c.fy = kNominalAltitudeM / options_.metres_per_pixel *
                options_.image_width / 320.0;
  c.metres_per_pixel = 0.0;
  c.altitude_m = kNominalAltitudeM;
  return c;
}

CameraModel Scenario::SecondCamera() const {
  CameraModel c = MainCamera();
  c.width /= 2;
  c.height /= 2;
  c.cx /= 2;
  c.cy /= 2;
  c.fx /= 2;
  c.fy /= 2;
  return c;
}

SensorFrame Scenario::MainFrame(int vehicle, int index) const {
  return Render(vehicle, index, vehicles_.at(vehicle).poses.at(index),
                MainCamera(), water_, 90, 11);
}

SensorFrame Scenario::SecondFrame(int vehicle, int index) const {
  WaterConditions w = water_;
  w.noise_sigma = 2.0 * std::max(2.0, w.noise_sigma);
  return Render(vehicle, index, vehicles_.at(vehicle).poses.at(index),
                SecondCamera(), w, 70, 23);
}

absl::StatusOr<SensorFrame> Scenario::MainFrameAt(int vehicle, int index,
                                                  const Pose2d& offset,
                                                  uint64_t noise_seed) const {
  const VehicleTrack& t = vehicles_.at(vehicle);
  const Pose2d pose = Compose(t.poses.at(index), offset);
  CameraModel at = MainCamera();
  at.altitude_m = t.altitudes_m.at(index);
  if (!seabed_.Contains(pose, at)) {
    return absl::OutOfRangeError("the offset view leaves the seabed");
  }
  return Render(vehicle, index, pose, MainCamera(), water_, 90, noise_seed);
}

SensorFrame Scenario::Render(int vehicle, int index, const Pose2d& pose,
                             const CameraModel& camera,
                             const WaterConditions& water, int jpeg_quality,
                             uint64_t seed) const {
  const VehicleTrack& t = vehicles_.at(vehicle);
  const double altitude = t.altitudes_m.at(index);
  CameraModel at = camera;
  at.altitude_m = altitude;
  cv::Mat floor = seabed_.Render(pose, at);
  const uint64_t frame_seed = seed + 1000003ULL * (vehicle + 1) + options_.seed;
  cv::Mat colour = ApplyWater(floor, water, altitude, index, frame_seed);
  SensorFrame f;
  f.jpeg = testing::EncodeJpeg(colour, jpeg_quality);
  cv::RNG rng(frame_seed * 31 + index);
  f.altimeter_m = altitude * (1.0 + rng.gaussian(water.altimeter_sigma));
  return f;
}

}  // namespace topomap::eval
