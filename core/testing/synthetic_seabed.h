#ifndef TOPOMAP_CORE_TESTING_SYNTHETIC_SEABED_H_
#define TOPOMAP_CORE_TESTING_SYNTHETIC_SEABED_H_

#include <Eigen/Core>
#include <cstdint>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "core/common/camera_model.h"
#include "core/common/pose2d.h"

namespace topomap::testing {

// An area of the floor that replaces or dims the photographs under it,
// with a soft edge (the outer fifth of the radius blends into the mosaic).
struct SeabedRegion {
  enum class Kind {
    // Sand: a smooth, faint ripple (SeabedOptions::sand_texture grey levels)
    // around a mid grey with a few scattered pebbles and shells
    // (SeabedOptions::sand_pebbles_per_m2), where SIFT finds only a few key
    // points.
    kSand,
    // A darker patch (mud, weed, shadow): the photographs scaled by
    // SeabedOptions::dark_gain, so their contrast drops with them.
    kDark,
  };
  Kind kind = Kind::kSand;
  Eigen::Vector2d centre_m{0.0, 0.0};  // world frame, metres
  double radius_m = 1.0;               // > 0
};

struct SeabedOptions {
  // Mosaic size in pixels, each in [64, 16384].
  int width_px = 4096;
  int height_px = 4096;
  // Ground size of one mosaic pixel, metres (> 0). 4096 px * 5 mm = 20.48 m.
  double metres_per_pixel = 0.005;
  // Same seed and same photos -> bit-identical mosaic.
  uint32_t seed = 1;
  // Folder holding the opencv-doc sample photos (tests pass
  // TOPOMAP_OPENCV_DATA_DIR). Required.
  std::string data_dir;
  // File names inside data_dir to cut patches from. Empty -> a built-in list
  // of ~25 natural photographs (no chessboards, logos or text, whose
  // repetitive texture would alias matching). Missing files are skipped;
  // at least 4 must load.
  std::vector<std::string> photos;
  // Drawn over the photographs in order, after them; none by default (the
  // mosaic is then exactly what it was before regions existed). Each
  // region's texture is seeded from `seed` and its index.
  std::vector<SeabedRegion> regions;
  // Standard deviation of the sand's ripple, grey levels (>= 0), the
  // pebbles and shells on it per square metre, and the dark patches'
  // brightness factor, (0, 1].
  double sand_texture = 1.5;
  double sand_pebbles_per_m2 = 2.5;  // >= 0
  double dark_gain = 0.3;

  absl::Status Validate() const;
};

// A large, richly textured, non-repeating grey "sea floor" for tests and
// benchmarks: ~(W/128 * H/128) square patches cut at random from many
// photographs (chosen in proportion to their area, crops that are mostly
// flat redrawn), each pasted at a random scale (0.6-1.5), rotation, mirror
// and gain with feathered edges, in random order, plus extra patches wherever
// the floor would otherwise be left bare. No photograph is tiled. Optional
// regions (SeabedRegion) then lay sand or darker patches over it.
//
// World frame (core/common/pose2d.h): mosaic pixel (u, v) covers the world
// point (u, v) * metres_per_pixel; the mosaic's top-left corner is the world
// origin.
//
// Immutable after Create; all const methods may be called concurrently.
// Copies share the mosaic pixels (cv::Mat reference counting).
class SyntheticSeabed {
 public:
  // InvalidArgument for bad options, NotFound if fewer than 4 photos load.
  // Takes ~2 s for the default 4096 x 4096 on one core (~0.4 s for 2048).
  static absl::StatusOr<SyntheticSeabed> Create(const SeabedOptions& options);

  // The grey frame (camera.height x camera.width, CV_8UC1) a down-looking
  // camera at `pose` sees: frame pixel p shows world point
  // W = t + s R(heading) (p - c) (s = camera.MetresPerPixel(), c = principal
  // point), sampled bilinearly from the mosaic at W / metres_per_pixel().
  // Pixels outside the mosaic are 0. Distortion in `camera` is ignored (the
  // rendered frame is ideal). When s is much larger than the mosaic's
  // resolution the frame is aliased, as no low-pass is applied.
  cv::Mat Render(const Pose2d& pose, const CameraModel& camera) const;

  // True when all four corners of that frame fall inside the mosaic.
  bool Contains(const Pose2d& pose, const CameraModel& camera) const;

  const cv::Mat& mosaic() const { return mosaic_; }  // CV_8UC1
  double metres_per_pixel() const { return metres_per_pixel_; }
  // World extent of the mosaic, metres.
  Eigen::Vector2d size_m() const {
    return {mosaic_.cols * metres_per_pixel_, mosaic_.rows * metres_per_pixel_};
  }

 private:
  SyntheticSeabed(cv::Mat mosaic, double metres_per_pixel)
      : mosaic_(std::move(mosaic)), metres_per_pixel_(metres_per_pixel) {}

  // Frame pixel -> mosaic pixel, as a 2x3 affine matrix (CV_64F).
  cv::Mat FrameToMosaic(const Pose2d& pose, const CameraModel& camera) const;

  cv::Mat mosaic_;
  double metres_per_pixel_;
};

}  // namespace topomap::testing

#endif  // TOPOMAP_CORE_TESTING_SYNTHETIC_SEABED_H_
