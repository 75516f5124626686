#ifndef TOPOMAP_CORE_COMMON_CAMERA_MODEL_H_
#define TOPOMAP_CORE_COMMON_CAMERA_MODEL_H_

#include <Eigen/Core>
#include <array>

#include "absl/status/status.h"

namespace topomap {

// A down-looking pinhole camera at a known altitude over a flat floor: the
// model that turns pixel motion into metres (first paper, Figure 1: "relative
// motion ... using ... the homography matrix").
//
// The ground sampling distance is altitude / focal length: metres_per_pixel()
// returns `altitude_m / fx` unless `metres_per_pixel` is set (> 0), which
// wins. Non-square pixels are not modelled: fx is used for both axes.
// Thread-compatible value type.
struct CameraModel {
  int width = 320;    // image width, pixels
  int height = 240;   // image height, pixels
  double fx = 320.0;  // focal length, pixels
  double fy = 320.0;
  double cx = 160.0;  // principal point, pixels
  double cy = 120.0;
  // OpenCV order: k1, k2, p1, p2, k3. All zero means no distortion (or the
  // frames were already undistorted); includes the water's refraction when
  // calibrated underwater.
  std::array<double, 5> distortion{0, 0, 0, 0, 0};
  double altitude_m = 1.0;        // camera height above the floor, metres
  double metres_per_pixel = 0.0;  // > 0 overrides altitude_m / fx

  double MetresPerPixel() const {
    return metres_per_pixel > 0.0 ? metres_per_pixel : altitude_m / fx;
  }
  Eigen::Vector2d PrincipalPoint() const { return {cx, cy}; }
  bool HasDistortion() const {
    for (double d : distortion) {
      if (d != 0.0) return true;
    }
    return false;
  }

  // OK, or InvalidArgument naming the first bad field.
  absl::Status Validate() const {
    if (width < 1 || height < 1) {
      return absl::InvalidArgumentError("camera width and height must be >= 1");
    }
    if (!(fx > 0.0) || !(fy > 0.0)) {
      return absl::InvalidArgumentError("camera fx and fy must be > 0");
    }
    if (!(altitude_m > 0.0) && !(metres_per_pixel > 0.0)) {
      return absl::InvalidArgumentError(
          "camera needs altitude_m > 0 or metres_per_pixel > 0");
    }
    return absl::OkStatus();
  }

  // A distortion-free camera of the given size with the principal point at
  // the image centre and a fixed ground sampling distance.
  static CameraModel FromMetresPerPixel(int width, int height, double mpp) {
    CameraModel m;
    m.width = width;
    m.height = height;
    m.cx = width / 2.0;
    m.cy = height / 2.0;
    m.fx = m.fy = width;
    m.metres_per_pixel = mpp;
    return m;
  }
};

}  // namespace topomap

#endif  // TOPOMAP_CORE_COMMON_CAMERA_MODEL_H_
