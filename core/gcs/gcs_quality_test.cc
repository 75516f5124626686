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

// Centres uniform in [0, 10 scale), noise sigma 0.5 scale.
DescriptorMatrix MixtureOfGaussians(int n, std::mt19937& rng,
                                    float scale = 1.0f) {
  std::uniform_real_distribution<float> centre(0.0f, 10.0f * scale);
  std::normal_distribution<float> noise(0.0f, 0.5f * scale);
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

struct QualityRun {
  std::vector<double> errors;  // after the checkpoints of Epoch
  double kmeans = 0.0;
  int cells = 0;
  bool graph_valid = false;
};

// Grows a network on the mixture (scaled by `scale`) and fine-tunes it at a
// fixed size; the k-means error with as many centres.
QualityRun RunQuality(float scale, PrototypePrecision precision,
                      PrototypeRounding rounding) {
  QualityRun run;
  std::mt19937 rng(31);
  const DescriptorMatrix data = MixtureOfGaussians(3000, rng, scale);
  GcsOptions grow;
  grow.dimension = kDim;
  grow.lambda = 100;
  grow.max_nodes = 40;
  grow.precision = precision;
  grow.rounding = rounding;
  GrowingCellStructures gcs(grow);
  int64_t t = 0;
  // While it grows: after frames 1, 2, 5, 10, 20 and 30 of the first pass.
  Epoch(gcs, data, rng, t, {1, 2, 5, 10, 20, 30}, run.errors);
  Epoch(gcs, data, rng, t, {30}, run.errors);
  // Then fine-tune at a fixed size with smaller steps (same state, options
  // without growth).
  GcsOptions tune = grow;
  tune.lambda = 0;
  tune.eps_b = 0.02;
  tune.eps_n = 0.0005;
  auto tuned = GrowingCellStructures::FromState(tune, gcs.ExportState());
  if (!tuned.ok()) return run;
  for (int epoch = 0; epoch < 3; ++epoch) {
    Epoch(*tuned, data, rng, t, {30}, run.errors);
  }
  run.cells = tuned->size();
  run.graph_valid = ValidateGraph(*tuned).ok();
  std::mt19937 kmeans_rng(8);
  run.kmeans = MeanSquaredError(data, KMeans(data, run.cells, kmeans_rng));
  return run;
}

void ExpectLearns(const QualityRun& run, const char* what) {
  std::printf("%s: GCS error at checkpoints:", what);
  for (double e : run.errors) std::printf(" %.3f", e);
  std::printf("\n%d cells; k-means error %.3f; ratio %.3f\n", run.cells,
              run.kmeans, run.errors.back() / run.kmeans);
  ASSERT_EQ(run.errors.size(), 10u);
  ASSERT_TRUE(run.graph_valid);
  for (size_t i = 1; i < run.errors.size(); ++i) {
    EXPECT_LT(run.errors[i], run.errors[i - 1] * 1.02) << "stage " << i;
  }
  EXPECT_LT(run.errors.back(), 0.25 * run.errors.front());
  EXPECT_LT(run.errors.back(), 1.3 * run.kmeans);
}

TEST(GcsQualityTest, QuantizationErrorFallsAndApproachesKMeans) {
  ExpectLearns(RunQuality(1.0f, PrototypePrecision::kFloat32,
                          PrototypeRounding::kNearest),
               "float32");
}

// The same at SIFT's scale (centres in [0, 100), noise sigma 5: SIFT
// components L2-normalised * 512 are mostly below 100), where eq. 4's
// fine-tuning step eps_n (x - w) is about 0.005: float16 prototypes stay
// within 1.3x of k-means (docs/EVALUATION.md, "Compact cells", has the
// ratios).
TEST(GcsQualityTest, Float16PrototypesApproachKMeansAtSiftScale) {
  ExpectLearns(RunQuality(10.0f, PrototypePrecision::kFloat32,
                          PrototypeRounding::kNearest),
               "float32 at SIFT scale");
  ExpectLearns(RunQuality(10.0f, PrototypePrecision::kFloat16,
                          PrototypeRounding::kNearest),
               "float16 nearest");
  ExpectLearns(RunQuality(10.0f, PrototypePrecision::kFloat16,
                          PrototypeRounding::kDithered),
               "float16 dithered");
}

// uint8 prototypes do not pass yet (measured: the error jumps 4x at the end
// of the second pass and, rounded to the nearest integer, never recovers;
// dithered, it recovers only in the fine-tuning), which is why kUint8 is
// an option and not the default. Run with --gtest_also_run_disabled_tests.
TEST(GcsQualityTest, DISABLED_Uint8PrototypesApproachKMeansAtSiftScale) {
  ExpectLearns(RunQuality(10.0f, PrototypePrecision::kUint8,
                          PrototypeRounding::kNearest),
               "uint8 nearest");
  ExpectLearns(RunQuality(10.0f, PrototypePrecision::kUint8,
                          PrototypeRounding::kDithered),
               "uint8 dithered");
}

}  // namespace
}  // namespace topomap::gcs
