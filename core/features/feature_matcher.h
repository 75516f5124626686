#ifndef TOPOMAP_CORE_FEATURES_FEATURE_MATCHER_H_
#define TOPOMAP_CORE_FEATURES_FEATURE_MATCHER_H_

#include <vector>

#include "absl/status/status.h"
#include "core/common/descriptors.h"

namespace topomap::features {

struct MatcherOptions {
  // Lowe's ratio test: keep a match when best < ratio * second best
  // (L2 distances). In (0, 1]; 0.8 is Lowe's recommended value.
  float ratio = 0.8f;
  // Also require that the query is the train descriptor's nearest neighbour.
  bool cross_check = false;

  absl::Status Validate() const;
};

struct FeatureMatch {
  int query;       // row in the query matrix
  int train;       // row in the train matrix
  float distance;  // L2 distance between the two descriptors
};

// The "matching stage" of the first paper, Figure 1: exact brute-force
// k-nearest neighbours (k = 2, L2) with Lowe's ratio test and an optional
// cross-check. The distances come from one Eigen GEMM
// (||q||^2 + ||t||^2 - 2 q.t, the same formulation as the GCS search), which
// measured 2.9 ms against cv::BFMatcher's 4.3 ms for 500 x 500 SIFT
// descriptors at -O2 without AVX (bench/pipeline_bench); FLANN with default
// parameters rebuilds its index on every call and was slower still.
//
// Returns matches in increasing query order, at most one per query row.
// Empty inputs, a train set with a single row (no second neighbour for the
// ratio test), different descriptor widths or invalid options -> empty
// result. Thread-safe (a pure function).
std::vector<FeatureMatch> MatchFeatures(const DescriptorMatrix& query,
                                        const DescriptorMatrix& train,
                                        const MatcherOptions& options);

}  // namespace topomap::features

#endif  // TOPOMAP_CORE_FEATURES_FEATURE_MATCHER_H_
