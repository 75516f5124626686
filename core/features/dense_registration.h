#ifndef TOPOMAP_CORE_FEATURES_DENSE_REGISTRATION_H_
#define TOPOMAP_CORE_FEATURES_DENSE_REGISTRATION_H_

#include <Eigen/Core>
#include <opencv2/core/mat.hpp>

#include "absl/status/statusor.h"

namespace topomap::features {

// A frame's fine texture at reduced resolution, what visual odometry falls
// back on when the frame has too few SIFT key points to match (sand, silt,
// murky water): every pixel takes part, so faint ripples and a few pebbles
// that give SIFT only noise still register.
//
// `image` is the band-pass of the undistorted grey frame, downsampled by
// `factor` (INTER_AREA) to about 160 px wide, then a difference of
// Gaussians (sigma 1 and 8 texture pixels: the lamp's fall-off and the
// backscatter's veil are gone, sensor noise is smoothed), scaled to unit
// standard deviation and stored as int8 at kTextureUnit per sigma (clamped
// at +-127, about 4 sigma). About 19 KB for a 320 x 240 camera.
struct DenseTexture {
  int factor = 0;  // full-resolution pixels per texture pixel; 0 = none
  cv::Mat image;   // CV_8SC1

  bool empty() const { return factor <= 0 || image.empty(); }
};

inline constexpr double kTextureUnit = 32.0;  // int8 steps per sigma
inline constexpr int kTextureTargetWidth = 160;

// The texture of a CV_8UC1 frame. An empty texture for an empty or
// too-small frame (under 32 x 24 texture pixels). Deterministic.
DenseTexture MakeDenseTexture(const cv::Mat& grey);

struct DenseMotion {
  // Current-frame pixels -> previous-frame pixels, full resolution, a
  // rigid motion or a near-similarity (rotation, scale change,
  // translation): the same convention as PlanarMotion::homography, so
  // MotionFromHomography reads it.
  Eigen::Matrix3d homography = Eigen::Matrix3d::Identity();
  double correlation = 0.0;  // ECC's correlation coefficient, [-1, 1]
  double peak = 0.0;         // the phase correlation's response at its start
};

// Registers `current` to `previous` (textures of two frames of one camera)
// as a rigid image motion: phase correlation of the previous texture with
// the current one rotated by each of -10, -5, 0, 5 and 10 degrees gives
// candidate starts (the vehicle's turn rate is at most 10 degrees a frame,
// and ECC converges from a few degrees off), the two strongest are refined
// by ECC (Evangelidis and Psarakis 2008, cv::findTransformECC, Euclidean),
// and the refinement with the larger correlation wins. A last ECC pass with
// an affine motion, from the rigid one, measures the scale change (the
// altitude swells between frames); it is kept when it correlates at least
// as well and is a similarity to within 2%.
//
// It is accepted only when ECC's correlation coefficient reaches 0.35 and
// the start's phase-correlation peak 0.12: measured over 420 frame pairs of
// six held-out scenes (sand, dark patches, photographs; water levels 2-4;
// steps of 10-50% of the footprint), every registration that was wrong by
// more than 3 px or 1.5 degrees had a correlation of at most 0.25 and a
// peak of at most 0.11, and the accepted ones were within 0.3 px and 0.2
// degrees (medians 0.1 px and 0.05 degrees at texture resolution). A
// start whose peak reaches 0.4 is also accepted from a correlation of 0.2
// when ECC moves it by at most 2 texture px: on sand in harbour water each
// frame's own sensor noise keeps the correlation of right registrations at
// 0.25-0.34 while their peak is 0.54-0.73, and over 17,000 searches of
// frames 5 m or more apart no start that ECC left within 5 px peaked above
// 0.29.
//
// NotFound when no candidate reaches both bounds (the frames do not
// overlap, or have no texture in common); InvalidArgument for empty or
// mismatched textures. Pure function of its arguments.
absl::StatusOr<DenseMotion> RegisterDense(const DenseTexture& previous,
                                          const DenseTexture& current);

// RegisterDense for two views of the same floor taken far apart in time (a
// place laid down on an earlier pass, and the frame that flies over it
// again), where the expected motion is known roughly: `angle_rad`, the
// rotation of current-frame pixels into the reference's (the heading
// change from the reference to the current frame), and `scale`, the
// current frame's metres per pixel over the reference's (the altitude
// differs between passes by far more than between frames: 20% was seen
// between passes of one scene). The current texture is resampled at the
// guessed scale and at 8% either side, turned by the guessed angle and 5
// degrees either side, and each of those nine views starts the search of
// RegisterDense, with the same acceptance bounds. InvalidArgument for
// empty or mismatched textures, a non-finite angle or a scale outside
// (0.25, 4). Pure function of its arguments.
absl::StatusOr<DenseMotion> RegisterDenseNear(const DenseTexture& reference,
                                              const DenseTexture& current,
                                              double angle_rad, double scale);

}  // namespace topomap::features

#endif  // TOPOMAP_CORE_FEATURES_DENSE_REGISTRATION_H_
