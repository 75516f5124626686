#include "core/features/sift_extractor.h"

#include <algorithm>
#include <numeric>

#include "absl/strings/str_cat.h"

namespace topomap::features {

absl::Status SiftOptions::Validate() const {
  if (max_keypoints < 1) {
    return absl::InvalidArgumentError("sift max_keypoints must be >= 1");
  }
  if (octave_layers < 1) {
    return absl::InvalidArgumentError("sift octave_layers must be >= 1");
  }
  if (!(contrast_threshold > 0.0)) {
    return absl::InvalidArgumentError("sift contrast_threshold must be > 0");
  }
  if (!(edge_threshold > 1.0)) {
    return absl::InvalidArgumentError("sift edge_threshold must be > 1");
  }
  if (!(sigma > 0.0))
    return absl::InvalidArgumentError("sift sigma must be > 0");
  if (min_keypoints < 0) {
    return absl::InvalidArgumentError("sift min_keypoints must be >= 0");
  }
  if (!(min_contrast_threshold > 0.0 &&
        min_contrast_threshold <= contrast_threshold)) {
    return absl::InvalidArgumentError(
        "sift min_contrast_threshold must be in (0, contrast_threshold]");
  }
  if (bucket_grid < 1 || bucket_grid > 16) {
    return absl::InvalidArgumentError("sift bucket_grid must be in [1, 16]");
  }
  return absl::OkStatus();
}

absl::StatusOr<SiftExtractor> SiftExtractor::Create(
    const SiftOptions& options) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  // Bucketing chooses among more candidates than it keeps: SIFT computes
  // descriptors for up to twice the cap (about +20% of a frame's SIFT time,
  // bench/features_bench), enough for the dim tiles to get a share.
  const int detect = options.bucket_grid > 1 ? 2 * options.max_keypoints
                                             : options.max_keypoints;
  std::vector<cv::Ptr<cv::SIFT>> ladder;
  double threshold = options.contrast_threshold;
  try {
    while (true) {
      ladder.push_back(cv::SIFT::create(detect, options.octave_layers,
                                        threshold, options.edge_threshold,
                                        options.sigma));
      if (options.min_keypoints == 0 ||
          threshold <= options.min_contrast_threshold) {
        break;
      }
      threshold = std::max(threshold / 3.0, options.min_contrast_threshold);
    }
  } catch (const cv::Exception& e) {
    return absl::InvalidArgumentError(absl::StrCat("SIFT: ", e.what()));
  }
  return SiftExtractor(options, std::move(ladder));
}

namespace {

// Rows of `keypoints` to keep, in decreasing response: each of grid x grid
// tiles first takes its strongest `cap / grid^2`, then the strongest of the
// rest fill what is left of `cap`.
std::vector<int> Bucket(const std::vector<cv::KeyPoint>& keypoints,
                        const std::vector<int>& by_response, int cap, int grid,
                        int width, int height) {
  if (static_cast<int>(by_response.size()) <= cap || grid <= 1) {
    return std::vector<int>(
        by_response.begin(),
        by_response.begin() + std::min<int>(cap, by_response.size()));
  }
  const int quota = std::max(1, cap / (grid * grid));
  std::vector<int> taken(grid * grid, 0);
  std::vector<char> keep(by_response.size(), 0);
  int kept = 0;
  for (size_t r = 0; r < by_response.size() && kept < cap; ++r) {
    const cv::Point2f& p = keypoints[by_response[r]].pt;
    const int bx =
        std::clamp(static_cast<int>(p.x * grid / width), 0, grid - 1);
    const int by =
        std::clamp(static_cast<int>(p.y * grid / height), 0, grid - 1);
    if (taken[by * grid + bx] < quota) {
      ++taken[by * grid + bx];
      keep[r] = 1;
      ++kept;
    }
  }
  for (size_t r = 0; r < by_response.size() && kept < cap; ++r) {
    if (!keep[r]) {
      keep[r] = 1;
      ++kept;
    }
  }
  std::vector<int> out;
  out.reserve(kept);
  for (size_t r = 0; r < by_response.size(); ++r) {
    if (keep[r]) out.push_back(by_response[r]);
  }
  return out;
}

}  // namespace

absl::StatusOr<FrameFeatures> SiftExtractor::ExtractFrom(const cv::Mat& grey,
                                                         int first) const {
  first = std::clamp(first, 0, rungs() - 1);
  absl::StatusOr<FrameFeatures> best = ExtractAt(grey, first);
  for (int rung = first + 1;
       rung < rungs() && best.ok() && best->size() < options_.min_keypoints;
       ++rung) {
    absl::StatusOr<FrameFeatures> more = ExtractAt(grey, rung);
    if (!more.ok()) return more.status();
    if (more->size() > best->size()) best = std::move(more);
  }
  return best;
}

absl::StatusOr<FrameFeatures> SiftExtractor::ExtractAt(const cv::Mat& grey,
                                                       int rung) const {
  if (grey.empty() || grey.type() != CV_8UC1) {
    return absl::InvalidArgumentError(
        absl::StrCat("SIFT expects a non-empty 8-bit grey image, got ",
                     grey.cols, " x ", grey.rows, " type ", grey.type()));
  }
  if (rung < 0 || rung >= rungs()) {
    return absl::InvalidArgumentError(
        absl::StrCat("SIFT rung ", rung, " is outside [0, ", rungs(), ")"));
  }
  std::vector<cv::KeyPoint> keypoints;
  cv::Mat descriptors;
  try {
    ladder_[rung]->detectAndCompute(grey, cv::noArray(), keypoints,
                                    descriptors);
  } catch (const cv::Exception& e) {
    return absl::InternalError(absl::StrCat("SIFT failed: ", e.what()));
  }
  // nfeatures already trims to the strongest, but ties at the cut and
  // orientation duplicates can leave a few more; sort and cut exactly.
  std::vector<int> order(keypoints.size());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) {
    return keypoints[a].response > keypoints[b].response;
  });
  const std::vector<int> kept =
      Bucket(keypoints, order, options_.max_keypoints, options_.bucket_grid,
             grey.cols, grey.rows);
  const int n = static_cast<int>(kept.size());

  FrameFeatures f;
  f.image_width = grey.cols;
  f.image_height = grey.rows;
  f.keypoints.resize(n, 2);
  f.descriptors.resize(n, descriptors.empty() ? 128 : descriptors.cols);
  f.scales.resize(n);
  for (int i = 0; i < n; ++i) {
    const int k = kept[i];
    f.keypoints(i, 0) = keypoints[k].pt.x;
    f.keypoints(i, 1) = keypoints[k].pt.y;
    f.scales[i] = keypoints[k].size;
    const float* row = descriptors.ptr<float>(k);
    std::copy(row, row + descriptors.cols, f.descriptors.row(i).data());
  }
  return f;
}

}  // namespace topomap::features
