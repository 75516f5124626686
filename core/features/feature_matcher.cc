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
  // All squared distances at once: ||q||^2 + ||t||^2 - 2 q.t, one GEMM into
  // a row-major matrix, so that the scan below reads each query's row
  // contiguously. The norms and the clamp are folded into that one scan
  // (the same arithmetic, element by element, as adding them to the whole
  // matrix first, which took four more passes over it and read the rows
  // with a stride).
  const Eigen::VectorXf qn = query.rowwise().squaredNorm();
  const Eigen::VectorXf tn = train.rowwise().squaredNorm();
  const int nq = static_cast<int>(query.rows());
  const int nt = static_cast<int>(train.rows());
  DescriptorMatrix d2(nq, nt);
  d2.noalias() = -2.0f * (query * train.transpose());

  // Cross-check: the nearest query of every train row, lower query on ties.
  std::vector<float> best_of_train;
  std::vector<int> best_query_of_train;
  if (options.cross_check) {
    best_of_train.assign(nt, std::numeric_limits<float>::infinity());
    best_query_of_train.assign(nt, -1);
  }
  const double ratio2 = static_cast<double>(options.ratio) * options.ratio;
  struct Candidate {
    int query, best, second;
  };
  std::vector<Candidate> candidates;
  candidates.reserve(nq);
  for (int q = 0; q < nq; ++q) {
    float* row = d2.row(q).data();
    // rounding can go slightly below zero
    Eigen::Map<Eigen::ArrayXf> r(row, nt);
    r = ((r + qn[q]) + tn.array()).cwiseMax(0.0f);
    // Best two of the row; ties go to the lower train index.
    int best = -1, second = -1;
    float b1 = std::numeric_limits<float>::infinity(), b2 = b1;
    for (int t = 0; t < nt; ++t) {
      const float d = row[t];
      if (d < b2) {
        if (d < b1) {
          b2 = b1;
          second = best;
          b1 = d;
          best = t;
        } else {
          b2 = d;
          second = t;
        }
      }
    }
    if (options.cross_check) {
      for (int t = 0; t < nt; ++t) {
        if (row[t] < best_of_train[t]) {
          best_of_train[t] = row[t];
          best_query_of_train[t] = q;
        }
      }
    }
    candidates.push_back({q, best, second});
  }
  out.reserve(nq);
  for (const Candidate& c : candidates) {
    // The GEMM form cancels digits when descriptors are close: the two
    // candidates are scored again directly, in double.
    const double e1 = SquaredDistance(query, c.query, train, c.best);
    const double e2 = SquaredDistance(query, c.query, train, c.second);
    if (!(e1 < ratio2 * e2)) continue;
    if (options.cross_check && best_query_of_train[c.best] != c.query) {
      continue;
    }
    out.push_back({c.query, c.best, static_cast<float>(std::sqrt(e1))});
  }
  return out;
}

}  // namespace topomap::features
