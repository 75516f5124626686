#include "core/features/feature_matcher.h"

#include <cmath>
#include <limits>

namespace topomap::features {
namespace {

double SquaredDistance(const DescriptorMatrix& a, int i,
                       const DescriptorMatrix& b, int j) {
  return (a.row(i).cast<double>() - b.row(j).cast<double>()).squaredNorm();
}

}  // namespace

absl::Status MatcherOptions::Validate() const {
  if (!(ratio > 0.0f && ratio <= 1.0f)) {
    return absl::InvalidArgumentError("matcher ratio must be in (0, 1]");
  }
  return absl::OkStatus();
}

std::vector<FeatureMatch> MatchFeatures(const DescriptorMatrix& query,
                                        const DescriptorMatrix& train,
                                        const MatcherOptions& options) {
  std::vector<FeatureMatch> out;
  if (query.rows() == 0 || train.rows() < 2 || query.cols() == 0 ||
      query.cols() != train.cols() || !options.Validate().ok()) {
    return out;
  }
  // All squared distances at once: ||q||^2 + ||t||^2 - 2 q.t, one GEMM.
  const Eigen::VectorXf qn = query.rowwise().squaredNorm();
  const Eigen::RowVectorXf tn = train.rowwise().squaredNorm().transpose();
  Eigen::MatrixXf d2 = -2.0f * (query * train.transpose());
  d2.colwise() += qn;
  d2.rowwise() += tn;
  d2 = d2.cwiseMax(0.0f);  // rounding can go slightly below zero

  std::vector<int> best_query_of_train;
  if (options.cross_check) {
    best_query_of_train.resize(train.rows());
    for (int t = 0; t < train.rows(); ++t) {
      d2.col(t).minCoeff(&best_query_of_train[t]);
    }
  }
  const double ratio2 = static_cast<double>(options.ratio) * options.ratio;
  out.reserve(query.rows());
  for (int q = 0; q < query.rows(); ++q) {
    // Best two of the row; ties go to the lower train index.
    int best = -1, second = -1;
    float b1 = std::numeric_limits<float>::infinity(), b2 = b1;
    for (int t = 0; t < train.rows(); ++t) {
      const float d = d2(q, t);
      if (d < b1) {
        b2 = b1;
        second = best;
        b1 = d;
        best = t;
      } else if (d < b2) {
        b2 = d;
        second = t;
      }
    }
    // The GEMM form cancels digits when descriptors are close: the two
    // candidates are scored again directly, in double.
    const double e1 = SquaredDistance(query, q, train, best);
    const double e2 = SquaredDistance(query, q, train, second);
    if (!(e1 < ratio2 * e2)) continue;
    if (options.cross_check && best_query_of_train[best] != q) continue;
    out.push_back({q, best, static_cast<float>(std::sqrt(e1))});
  }
  return out;
}

}  // namespace topomap::features
