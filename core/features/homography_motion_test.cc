#include "core/features/homography_motion.h"

#include <Eigen/LU>
#include <random>

#include "core/features/feature_matcher.h"
#include "core/features/frontend_test_util.h"
#include "core/features/sift_extractor.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace topomap::features {
namespace {

using ::testing::HasSubstr;

constexpr double kDeg = M_PI / 180.0;

struct Case {
  const char* name;  // test name suffix
  const char* photo;
  Pose2d delta;  // frame pixels (= metres: 1 m per pixel camera)
  double scale;  // photo pixels per current-frame pixel
};

void PrintTo(const Case& c, std::ostream* os) { *os << c.name; }

class FrontEndTest : public ::testing::TestWithParam<Case> {};

// The whole front end on real photographs: two frames rendered from a photo
// with a known relative pose, SIFT, matching, homography, decomposition.
TEST_P(FrontEndTest, RecoversKnownMotion) {
  cv::setNumThreads(1);
  const Case& tc = GetParam();
  const cv::Mat photo = test::LoadGrey(tc.photo);
  ASSERT_FALSE(photo.empty()) << tc.photo;
  const CameraModel cam = CameraModel::FromMetresPerPixel(320, 240, 1.0);
  const Pose2d prev_pose{photo.cols / 2.0, photo.rows / 2.0, 0.3};
  const Pose2d cur_pose = Compose(prev_pose, tc.delta);
  const cv::Mat prev = test::RenderFromPhoto(photo, prev_pose, cam);
  const cv::Mat cur = test::RenderFromPhoto(photo, cur_pose, cam, tc.scale);

  auto sift = SiftExtractor::Create(SiftOptions{});
  ASSERT_TRUE(sift.ok());
  auto fp = sift->Extract(prev);
  auto fc = sift->Extract(cur);
  ASSERT_TRUE(fp.ok() && fc.ok());
  const auto matches = MatchFeatures(fc->descriptors, fp->descriptors, {});
  auto motion = EstimatePlanarMotion(fp->keypoints, fc->keypoints, matches, cam,
                                     MotionOptions{});
  ASSERT_TRUE(motion.ok()) << motion.status();
  EXPECT_GE(motion->inliers, 50);
  EXPECT_EQ(motion->matches, static_cast<int>(matches.size()));
  EXPECT_NEAR(motion->delta.x, tc.delta.x, 1.0);
  EXPECT_NEAR(motion->delta.y, tc.delta.y, 1.0);
  EXPECT_NEAR(motion->delta.heading, tc.delta.heading, 0.5 * kDeg);
  EXPECT_NEAR(motion->scale, tc.scale, 0.01);
}

INSTANTIATE_TEST_SUITE_P(
    RealPhotos, FrontEndTest,
    ::testing::Values(
        Case{"Translation", "aero1.jpg", {25.0, -12.0, 0.0}, 1.0},
        Case{"Rotation", "graf1.png", {0.0, 0.0, 12 * kDeg}, 1.0},
        Case{"Scale", "baboon.jpg", {0.0, 0.0, 0.0}, 1.1},
        Case{"AllThree", "building.jpg", {-18.0, 9.5, -7 * kDeg}, 0.95},
        Case{"LargeMotion", "starry_night.jpg", {31.0, 22.0, 25 * kDeg}, 1.0}),
    [](const ::testing::TestParamInfo<Case>& info) {
      return std::string(info.param.name);
    });

Eigen::Matrix3d HomographyOf(const Pose2d& delta, double k,
                             const Eigen::Vector2d& c) {
  // p_prev = c + d + k R (p_cur - c)
  Eigen::Matrix3d h = Eigen::Matrix3d::Identity();
  h.topLeftCorner<2, 2>() = k * delta.rotation();
  h.topRightCorner<2, 1>() = c + delta.translation() - k * delta.rotation() * c;
  return h;
}

TEST(MotionFromHomographyTest, InvertsTheModelExactly) {
  CameraModel cam = CameraModel::FromMetresPerPixel(320, 240, 0.01);
  cam.cx = 150;  // off-centre principal point
  cam.cy = 130;
  const Pose2d delta{12.0, -4.0, 0.2};
  const Eigen::Matrix3d h =
      3.0 * HomographyOf(delta, 1.05, cam.PrincipalPoint());
  const PlanarMotion m = MotionFromHomography(h, cam);
  EXPECT_NEAR(m.delta.x, 0.12, 1e-12);
  EXPECT_NEAR(m.delta.y, -0.04, 1e-12);
  EXPECT_NEAR(m.delta.heading, 0.2, 1e-12);
  EXPECT_NEAR(m.scale, 1.05, 1e-12);
  EXPECT_NEAR(m.homography(2, 2), 1.0, 1e-12);
}

// Synthetic correspondences: `current` random, `previous` = h(current).
struct Points {
  KeypointMatrix previous, current;
  std::vector<FeatureMatch> matches;
};
Points Correspond(const Eigen::Matrix3d& h, int n, uint32_t seed = 3) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> x(0, 320), y(0, 240);
  Points p;
  p.previous.resize(n, 2);
  p.current.resize(n, 2);
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3d q(x(rng), y(rng), 1.0);
    const Eigen::Vector3d r = h * q;
    p.current.row(i) << q.x(), q.y();
    p.previous.row(i) << r.x() / r.z(), r.y() / r.z();
    p.matches.push_back({i, i, 0.0f});
  }
  return p;
}

TEST(EstimatePlanarMotionTest, ExactCorrespondences) {
  const CameraModel cam = CameraModel::FromMetresPerPixel(320, 240, 0.01);
  const Pose2d delta{-7.0, 3.0, -0.1};
  const Points p =
      Correspond(HomographyOf(delta, 1.0, cam.PrincipalPoint()), 60);
  auto m = EstimatePlanarMotion(p.previous, p.current, p.matches, cam, {});
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(m->inliers, 60);
  EXPECT_NEAR(m->delta.x, -0.07, 1e-3);
  EXPECT_NEAR(m->delta.y, 0.03, 1e-3);
  EXPECT_NEAR(m->delta.heading, -0.1, 1e-4);
}

TEST(EstimatePlanarMotionTest, TooFewOrEmptyMatches) {
  const CameraModel cam = CameraModel::FromMetresPerPixel(320, 240, 0.01);
  Points p = Correspond(Eigen::Matrix3d::Identity(), 7);
  auto m = EstimatePlanarMotion(p.previous, p.current, p.matches, cam, {});
  EXPECT_EQ(m.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(std::string(m.status().message()), HasSubstr("7 < 8"));
  m = EstimatePlanarMotion({}, {}, {}, cam, {});
  EXPECT_EQ(m.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(std::string(m.status().message()), HasSubstr("0 < 8"));
}

TEST(EstimatePlanarMotionTest, OutOfRangeMatch) {
  const CameraModel cam = CameraModel::FromMetresPerPixel(320, 240, 0.01);
  Points p = Correspond(Eigen::Matrix3d::Identity(), 20);
  p.matches[5].train = 20;
  auto m = EstimatePlanarMotion(p.previous, p.current, p.matches, cam, {});
  EXPECT_EQ(m.status().code(), absl::StatusCode::kInvalidArgument);
}

TEST(EstimatePlanarMotionTest, UnrelatedPointsHaveNoConsensus) {
  const CameraModel cam = CameraModel::FromMetresPerPixel(320, 240, 0.01);
  Points p = Correspond(Eigen::Matrix3d::Identity(), 80, 1);
  const Points q = Correspond(Eigen::Matrix3d::Identity(), 80, 2);
  p.previous = q.previous;  // random pairs
  auto m = EstimatePlanarMotion(p.previous, p.current, p.matches, cam, {});
  EXPECT_EQ(m.status().code(), absl::StatusCode::kNotFound) << m.status();
  EXPECT_THAT(std::string(m.status().message()), HasSubstr("inliers"));
}

TEST(EstimatePlanarMotionTest, RejectsDegenerateHomographies) {
  const CameraModel cam = CameraModel::FromMetresPerPixel(320, 240, 0.01);
  Eigen::Matrix3d mirror = Eigen::Matrix3d::Identity();
  mirror(0, 0) = -1;
  mirror(0, 2) = 320;
  Eigen::Matrix3d zoom = HomographyOf({}, 2.0, cam.PrincipalPoint());
  Eigen::Matrix3d tilt = Eigen::Matrix3d::Identity();
  tilt(2, 0) = 2e-3;
  const std::pair<Eigen::Matrix3d, const char*> cases[] = {
      {mirror, "reflection"}, {zoom, "scale 2"}, {tilt, "perspective"}};
  for (const auto& [h, why] : cases) {
    const Points p = Correspond(h, 60);
    // Classic RANSAC returns whatever fits; our checks must catch it.
    MotionOptions o;
    o.model = MotionModel::kHomography;
    o.method = HomographyMethod::kRansac;
    auto m = EstimatePlanarMotion(p.previous, p.current, p.matches, cam, o);
    EXPECT_EQ(m.status().code(), absl::StatusCode::kFailedPrecondition) << why;
    EXPECT_THAT(std::string(m.status().message()), HasSubstr(why));
    // Other estimators may already refuse the sample (USAC rejects
    // orientation flips, a similarity cannot fit a mirror or a tilt);
    // either way no pose comes out.
    MotionOptions usac;
    usac.model = MotionModel::kHomography;
    EXPECT_FALSE(
        EstimatePlanarMotion(p.previous, p.current, p.matches, cam, usac).ok());
    EXPECT_FALSE(
        EstimatePlanarMotion(p.previous, p.current, p.matches, cam, {}).ok())
        << why;
  }
}

TEST(EstimatePlanarMotionTest, EveryMethodWorks) {
  const CameraModel cam = CameraModel::FromMetresPerPixel(320, 240, 0.01);
  const Pose2d delta{5.0, 8.0, 0.05};
  Points p = Correspond(HomographyOf(delta, 1.0, cam.PrincipalPoint()), 100);
  // 30 gross outliers: previous positions of unrelated random points.
  const Points noise = Correspond(Eigen::Matrix3d::Identity(), 30, 9);
  p.previous.topRows(30) = noise.previous;
  for (int i = 0; i < 30; ++i) p.matches[i].distance = 200.0f + i;  // worse
  for (HomographyMethod method :
       {HomographyMethod::kRansac, HomographyMethod::kRho,
        HomographyMethod::kUsacDefault, HomographyMethod::kUsacFast,
        HomographyMethod::kUsacAccurate, HomographyMethod::kUsacMagsac}) {
    MotionOptions o;
    o.model = MotionModel::kHomography;
    o.method = method;
    auto m = EstimatePlanarMotion(p.previous, p.current, p.matches, cam, o);
    ASSERT_TRUE(m.ok()) << HomographyMethodName(method) << ": " << m.status();
    EXPECT_GE(m->inliers, 68) << HomographyMethodName(method);
    EXPECT_LE(m->inliers, 72) << HomographyMethodName(method);
    EXPECT_NEAR(m->delta.x, 0.05, 1e-3) << HomographyMethodName(method);
    EXPECT_NEAR(m->delta.heading, 0.05, 1e-3) << HomographyMethodName(method);
  }
}

// The default 4-DoF model: exact rotation, scale and translation from noisy
// correspondences with gross outliers, the scale included (the camera rose
// by 4%).
TEST(EstimatePlanarMotionTest, SimilarityRecoversScaleAndMotion) {
  const CameraModel cam = CameraModel::FromMetresPerPixel(320, 240, 0.01);
  const Pose2d delta{12.0, -7.0, 0.12};
  Points p = Correspond(HomographyOf(delta, 1.04, cam.PrincipalPoint()), 100);
  const Points noise = Correspond(Eigen::Matrix3d::Identity(), 30, 9);
  p.previous.topRows(30) = noise.previous;
  auto m = EstimatePlanarMotion(p.previous, p.current, p.matches, cam, {});
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_GE(m->inliers, 68);
  EXPECT_LE(m->inliers, 72);
  // Correspond() adds pixel noise, so exact to a few 1e-4.
  EXPECT_NEAR(m->scale, 1.04, 1e-3);
  EXPECT_NEAR(m->delta.heading, 0.12, 1e-3);
  const Eigen::Matrix3d h = HomographyOf(delta, 1.04, cam.PrincipalPoint());
  const PlanarMotion exact = MotionFromHomography(h, cam);
  EXPECT_NEAR(m->delta.x, exact.delta.x, 1e-3);
  EXPECT_NEAR(m->delta.y, exact.delta.y, 1e-3);
}

// Where two frames overlap in a strip (three 20% steps apart), RANSAC's
// best minimal sample can hold as many matches at its 3 px threshold with
// the scale a percent or two off, and a few matches 2-4 px off (a pebble
// matched to its neighbour) tilt a fit on the whole consensus. The refined
// model keeps the scale to half a percent in every trial.
TEST(FitSimilarityTest, TheScaleHoldsOverANarrowOverlap) {
  std::mt19937 rng(7);
  std::normal_distribution<double> noise(0.0, 0.7);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const double scale = 0.985, angle = 0.05;
  double worst = 0.0, sum2 = 0.0;
  constexpr int kTrials = 200;
  for (int trial = 0; trial < kTrials; ++trial) {
    std::vector<cv::Point2f> src, dst;
    auto truth = [&](double x, double y) {
      return cv::Point2d(
          scale * (std::cos(angle) * x - std::sin(angle) * y) + 40.0,
          scale * (std::sin(angle) * x + std::cos(angle) * y) + 3.0);
    };
    for (int i = 0; i < 70; ++i) {  // the overlap: 80 x 240 px
      const double x = 240.0 + 80.0 * u(rng), y = 240.0 * u(rng);
      const cv::Point2d t = truth(x, y);
      double ox = noise(rng), oy = noise(rng);
      if (i < 12) {  // matched to a neighbour 2-4 px away
        const double r = 2.0 + 2.0 * u(rng), a = 2.0 * M_PI * u(rng);
        ox = r * std::cos(a);
        oy = r * std::sin(a);
      }
      src.emplace_back(x, y);
      dst.emplace_back(t.x + ox, t.y + oy);
    }
    for (int i = 0; i < 20; ++i) {  // wrong matches anywhere
      src.emplace_back(320.0 * u(rng), 240.0 * u(rng));
      dst.emplace_back(320.0 * u(rng), 240.0 * u(rng));
    }
    int inliers = 0;
    auto h = FitSimilarity(src, dst, MotionOptions{}, &inliers);
    ASSERT_TRUE(h.ok()) << h.status();
    const double s = std::sqrt(h->topLeftCorner<2, 2>().determinant());
    worst = std::max(worst, std::abs(s / scale - 1.0));
    sum2 += (s / scale - 1.0) * (s / scale - 1.0);
    EXPECT_GE(inliers, 50) << "trial " << trial;
  }
  // 58 good matches over the strip at 0.7 px: about 0.13% rms is what
  // least squares on them gives. A fit on the raw consensus was 2% off in
  // the worst trial here.
  EXPECT_LT(std::sqrt(sum2 / kTrials), 0.0025);
  EXPECT_LT(worst, 0.007);
}

TEST(MotionOptionsTest, Validate) {
  EXPECT_TRUE(MotionOptions{}.Validate().ok());
  MotionOptions o;
  o.min_inliers = 3;
  EXPECT_FALSE(o.Validate().ok());
  o = {};
  o.confidence = 1.0;
  EXPECT_FALSE(o.Validate().ok());
  o = {};
  o.max_scale_change = 0;
  EXPECT_FALSE(o.Validate().ok());
}

}  // namespace
}  // namespace topomap::features
