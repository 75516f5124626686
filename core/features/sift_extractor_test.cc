#include "core/features/sift_extractor.h"

#include <thread>

#include "core/features/frontend_test_util.h"
#include "gtest/gtest.h"

namespace topomap::features {
namespace {

TEST(SiftOptionsTest, Validate) {
  EXPECT_TRUE(SiftOptions{}.Validate().ok());
  for (auto bad : {+[](SiftOptions& o) { o.max_keypoints = 0; },
                   +[](SiftOptions& o) { o.octave_layers = 0; },
                   +[](SiftOptions& o) { o.contrast_threshold = 0; },
                   +[](SiftOptions& o) { o.edge_threshold = 1; },
                   +[](SiftOptions& o) { o.sigma = -1; }}) {
    SiftOptions o;
    bad(o);
    EXPECT_EQ(o.Validate().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_FALSE(SiftExtractor::Create(o).ok());
  }
}

TEST(SiftExtractorTest, ExtractsTheStrongestKeypoints) {
  const cv::Mat photo = test::LoadGrey("baboon.jpg");
  ASSERT_FALSE(photo.empty());
  SiftOptions o;
  o.max_keypoints = 300;
  o.bucket_grid = 1;  // the strongest overall (bucketing: below)
  auto sift = SiftExtractor::Create(o);
  ASSERT_TRUE(sift.ok());
  auto f = sift->Extract(photo);
  ASSERT_TRUE(f.ok()) << f.status();
  EXPECT_EQ(f->size(), 300);  // the baboon has thousands of candidates
  EXPECT_EQ(f->descriptors.rows(), 300);
  EXPECT_EQ(f->descriptors.cols(), 128);
  EXPECT_EQ(f->scales.size(), 300u);
  EXPECT_EQ(f->image_width, photo.cols);
  EXPECT_EQ(f->image_height, photo.rows);
  for (int i = 0; i < f->size(); ++i) {
    EXPECT_GE(f->keypoints(i, 0), 0);
    EXPECT_LT(f->keypoints(i, 0), photo.cols);
    EXPECT_GE(f->keypoints(i, 1), 0);
    EXPECT_LT(f->keypoints(i, 1), photo.rows);
    EXPECT_GT(f->scales[i], 0);
    EXPECT_GT(f->descriptors.row(i).norm(), 0);
  }
  // A bigger budget keeps a superset: the first 300 are the same points.
  o.max_keypoints = 600;
  auto more = SiftExtractor::Create(o)->Extract(photo);
  ASSERT_TRUE(more.ok());
  EXPECT_EQ(more->size(), 600);
  int same = 0;
  for (int i = 0; i < 300; ++i) {
    for (int j = 0; j < 300; ++j) {
      if ((more->keypoints.row(j) - f->keypoints.row(i)).norm() < 1e-3) {
        ++same;
        break;
      }
    }
  }
  EXPECT_GE(same, 290);
}

TEST(SiftExtractorTest, FeaturelessAndInvalidImages) {
  auto sift = SiftExtractor::Create({});
  ASSERT_TRUE(sift.ok());
  auto flat = sift->Extract(cv::Mat(240, 320, CV_8UC1, cv::Scalar(128)));
  ASSERT_TRUE(flat.ok());
  EXPECT_EQ(flat->size(), 0);
  EXPECT_EQ(flat->descriptors.rows(), 0);
  EXPECT_EQ(sift->Extract(cv::Mat()).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(sift->Extract(cv::Mat(240, 320, CV_8UC3)).status().code(),
            absl::StatusCode::kInvalidArgument);
}

// A frame whose left half is bright and textured and whose right half is
// dim: without bucketing the bright half takes nearly every keypoint.
TEST(SiftExtractorTest, BucketingSpreadsKeypointsOverTheFrame) {
  const cv::Mat photo = test::LoadGrey("baboon.jpg");
  ASSERT_FALSE(photo.empty());
  cv::Mat frame = photo(cv::Rect(0, 0, 320, 240)).clone();
  cv::Mat right = frame(cv::Rect(160, 0, 160, 240));
  right.convertTo(right, CV_8U, 0.5, 60);
  // Keypoints in the dim right half among the strongest `n` of the frame,
  // or among what the extractor keeps.
  auto right_of = [](const FrameFeatures& f) {
    int n = 0;
    for (int i = 0; i < f.size(); ++i) n += f.keypoints(i, 0) >= 160;
    return n;
  };
  auto extract = [&](int grid, int cap) {
    SiftOptions o;
    o.bucket_grid = grid;
    o.max_keypoints = cap;
    auto f = SiftExtractor::Create(o)->Extract(frame);
    EXPECT_TRUE(f.ok());
    EXPECT_EQ(f->size(), cap);
    return *f;
  };
  const int plain = right_of(extract(1, 200));
  const int candidates = right_of(extract(1, 400));  // what bucketing sees
  const FrameFeatures bucketed = extract(4, 200);
  EXPECT_LT(plain, candidates);
  // Each of the 8 right tiles may claim 200 / 16 = 12 of the candidates.
  EXPECT_EQ(right_of(bucketed), std::min(candidates, 8 * 12));
  // Rows are still in SIFT's order; the first is the strongest overall.
  EXPECT_EQ(bucketed.keypoints.row(0), extract(1, 200).keypoints.row(0));
}

TEST(SiftOptionsTest, FloorAndBucketsAreValidated) {
  for (auto bad : {+[](SiftOptions& o) { o.min_keypoints = -1; },
                   +[](SiftOptions& o) { o.min_contrast_threshold = 0; },
                   +[](SiftOptions& o) { o.min_contrast_threshold = 0.05; },
                   +[](SiftOptions& o) { o.bucket_grid = 0; },
                   +[](SiftOptions& o) { o.bucket_grid = 17; }}) {
    SiftOptions o;
    bad(o);
    EXPECT_EQ(o.Validate().code(), absl::StatusCode::kInvalidArgument);
  }
}

// The threading contract in the header: concurrent Extract calls on one
// extractor give exactly the serial results.
TEST(SiftExtractorTest, ConcurrentCallsOnOneExtractorMatchSerial) {
  cv::setNumThreads(1);  // as the server does; threads are ours here
  auto sift = SiftExtractor::Create({});
  ASSERT_TRUE(sift.ok());
  const cv::Mat images[] = {
      test::LoadGrey("aero1.jpg"), test::LoadGrey("graf1.png"),
      test::LoadGrey("fruits.jpg"), test::LoadGrey("building.jpg")};
  std::vector<FrameFeatures> serial;
  for (const cv::Mat& img : images) serial.push_back(*sift->Extract(img));
  std::vector<FrameFeatures> parallel(4);
  std::vector<std::thread> threads;
  for (int t = 0; t < 4; ++t) {
    threads.emplace_back([&, t] {
      for (int rep = 0; rep < 2; ++rep) parallel[t] = *sift->Extract(images[t]);
    });
  }
  for (std::thread& t : threads) t.join();
  for (int t = 0; t < 4; ++t) {
    ASSERT_EQ(parallel[t].size(), serial[t].size());
    EXPECT_EQ(parallel[t].keypoints, serial[t].keypoints);
    EXPECT_EQ(parallel[t].descriptors, serial[t].descriptors);
  }
}

}  // namespace
}  // namespace topomap::features
