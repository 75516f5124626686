#ifndef TOPOMAP_CORE_FEATURES_SIFT_EXTRACTOR_H_
#define TOPOMAP_CORE_FEATURES_SIFT_EXTRACTOR_H_

#include <opencv2/core.hpp>
#include <opencv2/features2d.hpp>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "core/features/frame_features.h"

namespace topomap::features {

// Parameters of Lowe's SIFT (cv::SIFT, OpenCV 4.6), as in the first paper,
// Figure 1 ("key points are detected and local descriptors ... computed by
// SIFT").
struct SiftOptions {
  // Keep at most this many keypoints, the strongest by detector response
  // (> 0). Bounds the cost of matching and of the map's training.
  int max_keypoints = 500;
  // Scale levels per octave of the difference-of-Gaussians pyramid (>= 1).
  int octave_layers = 3;
  // Minimum DoG contrast; higher rejects weak, low-contrast blobs (> 0).
  double contrast_threshold = 0.04;
  // Maximum principal-curvature ratio; lower rejects more edge-like
  // responses (> 1).
  double edge_threshold = 10;
  // Gaussian blur of the base octave, pixels (> 0).
  double sigma = 1.6;

  absl::Status Validate() const;
};

// Detects SIFT keypoints and computes their 128-float descriptors.
//
// Threading: Extract is const. OpenCV 4.6's SIFT_Impl::detectAndCompute only
// reads its parameters, and sift_extractor_test checks that concurrent calls
// on one extractor give the same result as serial ones, so an extractor may
// be shared; one per thread is equally fine (creation is cheap).
// Performance (2 cores, shared with other jobs): OpenCV's own threading
// inside one call (parallel_for_ over pyramid rows, TBB) measured slower
// than one thread in a fresh process, one 640 x 480 frame at a time: 45 ms
// with cv::setNumThreads(1) vs 75 ms with 2 (seabed frame; 57 vs 84 ms on
// aero1.jpg), reproduced twice. Two frames at once in features_bench gave
// mixed results under load (rerun with TOPOMAP_BENCH_CV_THREADS=2). This
// library never changes global OpenCV state; the process (the server's main,
// benchmarks) should call cv::setNumThreads(1) once at start-up, and not
// toggle it later (that disturbs TBB's arena and the timings). SIFT also
// allocates tens of MB per call; with glibc's default malloc thresholds
// these can come from fresh mmap'd pages, measured up to 4-6x slower (see
// bench/features_bench.cc).
class SiftExtractor {
 public:
  // InvalidArgument for invalid options.
  static absl::StatusOr<SiftExtractor> Create(const SiftOptions& options);

  // `grey` must be a non-empty CV_8UC1 image (InvalidArgument otherwise).
  // A featureless image gives an empty FrameFeatures (OK status).
  absl::StatusOr<FrameFeatures> Extract(const cv::Mat& grey) const;

  const SiftOptions& options() const { return options_; }

 private:
  SiftExtractor(const SiftOptions& options, cv::Ptr<cv::SIFT> sift)
      : options_(options), sift_(std::move(sift)) {}

  SiftOptions options_;
  cv::Ptr<cv::SIFT> sift_;
};

}  // namespace topomap::features

#endif  // TOPOMAP_CORE_FEATURES_SIFT_EXTRACTOR_H_
