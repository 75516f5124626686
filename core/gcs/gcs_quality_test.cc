// Does the network learn? A mixture of Gaussians, compared against k-means
// (Lloyd's algorithm, k-means++ seeding) with the same number of cells.

#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <limits>
#include <numeric>
#include <random>
#include <vector>

#include "core/gcs/bmu_search.h"
#include "core/gcs/growing_cell_structures.h"

namespace topomap::gcs {
namespace {

constexpr int kDim = 16;
constexpr int kClusters = 10;

DescriptorMatrix MixtureOfGaussians(int n, std::mt19937& rng) {
  std::uniform_real_distribution<float> centre(0.0f, 10.0f);
  std::normal_distribution<float> noise(0.0f, 0.5f);
  DescriptorMatrix centres(kClusters, kDim);
  for (int c = 0; c < kClusters; ++c) {
    for (int j = 0; j < kDim; ++j) centres(c, j) = centre(rng);
  }
  DescriptorMatrix data(n, kDim);
  for (int i = 0; i < n; ++i) {
    const int c = i % kClusters;
    for (int j = 0; j < kDim; ++j) data(i, j) = centres(c, j) + noise(rng);
  }
  return data;
}

double MeanSquaredError(const DescriptorMatrix& data,
                        const DescriptorMatrix& centres) {
  double sum = 0.0;
  for (int i = 0; i < data.rows(); ++i) {
    float best = std::numeric_limits<float>::infinity();
    for (int c = 0; c < centres.rows(); ++c) {
      best = std::min(best, SquaredDistance(&data(i, 0), &centres(c, 0), kDim));
    }
    sum += best;
  }
  return sum / data.rows();
}

double NetworkError(const GrowingCellStructures& gcs,
                    const DescriptorMatrix& data) {
  double sum = 0.0;
  for (const BmuMatch& m : gcs.FindBestMatches(data)) sum += m.best_distance2;
  return sum / data.rows();
}

// Lloyd's algorithm with k-means++ seeding, run to convergence.
DescriptorMatrix KMeans(const DescriptorMatrix& data, int k,
                        std::mt19937& rng) {
  const int n = static_cast<int>(data.rows());
  DescriptorMatrix centres(k, kDim);
  std::vector<double> d2(n, std::numeric_limits<double>::infinity());
  centres.row(0) = data.row(std::uniform_int_distribution<int>(0, n - 1)(rng));
  for (int c = 1; c < k; ++c) {
    for (int i = 0; i < n; ++i) {
      d2[i] = std::min<double>(
          d2[i], SquaredDistance(&data(i, 0), &centres(c - 1, 0), kDim));
    }
    std::discrete_distribution<int> pick(d2.begin(), d2.end());
    centres.row(c) = data.row(pick(rng));
  }
  std::vector<int> label(n, -1);
  for (int iter = 0; iter < 300; ++iter) {
    bool changed = false;
    for (int i = 0; i < n; ++i) {
      int best = 0;
      float best_d = std::numeric_limits<float>::infinity();
      for (int c = 0; c < k; ++c) {
        const float d = SquaredDistance(&data(i, 0), &centres(c, 0), kDim);
        if (d < best_d) {
          best_d = d;
          best = c;
        }
      }
      changed |= label[i] != best;
      label[i] = best;
    }
    if (!changed) break;
    Eigen::MatrixXd sums = Eigen::MatrixXd::Zero(k, kDim);
    std::vector<int> counts(k, 0);
    for (int i = 0; i < n; ++i) {
      sums.row(label[i]) += data.row(i).cast<double>();
      ++counts[label[i]];
    }
    for (int c = 0; c < k; ++c) {
      if (counts[c] > 0)
        centres.row(c) = (sums.row(c) / counts[c]).cast<float>();
    }
  }
  return centres;
}

// Presents the data in shuffled frames of 100 rows; after the frames listed
// in `checkpoints` (counted from 1) records the error over all the data.
void Epoch(GrowingCellStructures& gcs, const DescriptorMatrix& data,
           std::mt19937& rng, int64_t& timestamp,
           const std::vector<int>& checkpoints, std::vector<double>& errors) {
  std::vector<int> order(data.rows());
  std::iota(order.begin(), order.end(), 0);
  std::shuffle(order.begin(), order.end(), rng);
  for (size_t start = 0; start < order.size(); start += 100) {
    const int rows = std::min<int>(100, order.size() - start);
    DescriptorMatrix frame(rows, kDim);
    for (int i = 0; i < rows; ++i) frame.row(i) = data.row(order[start + i]);
    ASSERT_TRUE(gcs.Train(frame, std::vector<Eigen::Vector2d>(rows, {0, 0}),
                          timestamp++)
                    .ok());
    const int frames = static_cast<int>(start / 100) + 1;
    if (std::find(checkpoints.begin(), checkpoints.end(), frames) !=
        checkpoints.end()) {
      errors.push_back(NetworkError(gcs, data));
    }
  }
}

TEST(GcsQualityTest, QuantizationErrorFallsAndApproachesKMeans) {
  std::mt19937 rng(31);
  const DescriptorMatrix data = MixtureOfGaussians(3000, rng);
  GcsOptions grow;
  grow.dimension = kDim;
  grow.lambda = 100;
  grow.max_nodes = 40;
  GrowingCellStructures gcs(grow);
  int64_t t = 0;
  std::vector<double> errors;
  // While it grows: after frames 1, 2, 5, 10, 20 and 30 of the first pass.
  Epoch(gcs, data, rng, t, {1, 2, 5, 10, 20, 30}, errors);
  Epoch(gcs, data, rng, t, {30}, errors);
  // Then fine-tune at a fixed size with smaller steps (same state, options
  // without growth).
  GcsOptions tune = grow;
  tune.lambda = 0;
  tune.eps_b = 0.02;
  tune.eps_n = 0.0005;
  auto tuned = GrowingCellStructures::FromState(tune, gcs.ExportState());
  ASSERT_TRUE(tuned.ok());
  for (int epoch = 0; epoch < 3; ++epoch) {
    Epoch(*tuned, data, rng, t, {30}, errors);
  }
  const int cells = tuned->size();
  std::mt19937 kmeans_rng(8);
  const double kmeans = MeanSquaredError(data, KMeans(data, cells, kmeans_rng));
  std::printf("GCS error at checkpoints:");
  for (double e : errors) std::printf(" %.3f", e);
  std::printf("\n%d cells; k-means error %.3f; ratio %.3f\n", cells, kmeans,
              errors.back() / kmeans);
  ASSERT_EQ(errors.size(), 10u);
  ASSERT_TRUE(ValidateGraph(*tuned).ok());
  for (size_t i = 1; i < errors.size(); ++i) {
    EXPECT_LT(errors[i], errors[i - 1] * 1.02) << "stage " << i;
  }
  EXPECT_LT(errors.back(), 0.25 * errors.front());
  EXPECT_LT(errors.back(), 1.3 * kmeans);
}

}  // namespace
}  // namespace topomap::gcs
