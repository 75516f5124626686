#ifndef TOPOMAP_CORE_FEATURES_SIFT_EXTRACTOR_H_
#define TOPOMAP_CORE_FEATURES_SIFT_EXTRACTOR_H_

#include <opencv2/core.hpp>
#include <opencv2/features2d.hpp>
#include <vector>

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
  // The keypoint floor: a frame that gives fewer than this many keypoints
  // is detected again with the contrast threshold divided by 3, down to
  // min_contrast_threshold, until it has them (0 disables; low-texture
  // seabed such as sand gives 10-30 keypoints at 0.04 and over a hundred at
  // 0.0044). Textured frames pay nothing: they reach the floor at once.
  int min_keypoints = 100;
  double min_contrast_threshold = 0.004;  // in (0, contrast_threshold]
  // Bucketing: the frame is cut into bucket_grid x bucket_grid tiles and
  // every tile first keeps its strongest max_keypoints / bucket_grid^2
  // keypoints; the slots left go to the strongest of the rest. So a lamp's
  // hot spot cannot take every keypoint of a saturated frame. 1 disables
  // (the strongest max_keypoints overall, as cv::SIFT's nfeatures).
  int bucket_grid = 4;

  absl::Status Validate() const;
};

// Detects SIFT keypoints and computes their 128-float descriptors, with the
// keypoint floor and the bucketing described in SiftOptions.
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
  absl::StatusOr<FrameFeatures> Extract(const cv::Mat& grey) const {
    return ExtractFrom(grey, 0);
  }
  // The floor's ladder from rung `first` on (rung 0 = contrast_threshold),
  // for callers that tried rung 0 on another image first; one detection per
  // rung until the floor is reached, the richest result kept.
  absl::StatusOr<FrameFeatures> ExtractFrom(const cv::Mat& grey,
                                            int first) const;
  // One detection at the threshold of `rung` in [0, rungs()).
  absl::StatusOr<FrameFeatures> ExtractAt(const cv::Mat& grey, int rung) const;
  int rungs() const { return static_cast<int>(ladder_.size()); }

  const SiftOptions& options() const { return options_; }

 private:
  SiftExtractor(const SiftOptions& options,
                std::vector<cv::Ptr<cv::SIFT>> ladder)
      : options_(options), ladder_(std::move(ladder)) {}

  SiftOptions options_;
  // One detector per contrast threshold, contrast_threshold first and each
  // next one a third of the last (at least min_contrast_threshold).
  std::vector<cv::Ptr<cv::SIFT>> ladder_;
};

}  // namespace topomap::features

#endif  // TOPOMAP_CORE_FEATURES_SIFT_EXTRACTOR_H_
