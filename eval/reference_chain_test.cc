#include "eval/reference_chain.h"

#include <gtest/gtest.h>

#include <opencv2/core.hpp>

#include "core/testing/image_encoding.h"
#include "eval/metrics.h"

namespace topomap::eval {
namespace {

Scenario::Options Course(int level, bool altimeter) {
  Scenario::Options o;
  o.path = Scenario::Path::kCourse;
  o.metres_per_pixel = 0.01;
  o.seabed_side_m = 21.0;
  o.loop_length_m = 46.0;
  o.step_fraction = 0.2;
  o.turn_rate_deg = 10.0;
  o.loops = 1;
  o.level = level;
  o.send_altimeter = altimeter;
  o.altitude_variation = 0.03;
  o.data_dir = TOPOMAP_OPENCV_DATA_DIR;
  return o;
}

// In clear water with the altimeter the plain chain follows a 46 m lap
// with 20% steps closely: every step succeeds, and the mean error stays
// under 0.3 m (about 1% of the distance flown).
TEST(ReferenceChainTest, FollowsACourseInClearWater) {
  auto s = Scenario::Create(Course(0, true));
  ASSERT_TRUE(s.ok()) << s.status();
  auto steps = RunReferenceChain(**s, 0);
  ASSERT_TRUE(steps.ok()) << steps.status();
  const VehicleTrack& t = (*s)->vehicles()[0];
  ASSERT_EQ(static_cast<int>(steps->size()), t.frames());
  std::vector<Pose2d> chained;
  for (const auto& step : *steps) {
    EXPECT_TRUE(step.ok);
    EXPECT_GT(step.keypoints, 100);
    chained.push_back(step.pose);
  }
  EXPECT_EQ(Distance(chained[0], t.poses[0]), 0.0);
  const double error = MeanPositionError(chained, t.poses, 0, t.frames());
  EXPECT_LT(error, 0.3);
  // Without the altimeter the nominal scale misreads the 3% swell: worse,
  // but the chain still follows the lap.
  auto blind = Scenario::Create(Course(0, false));
  ASSERT_TRUE(blind.ok()) << blind.status();
  auto blind_steps = RunReferenceChain(**blind, 0);
  ASSERT_TRUE(blind_steps.ok()) << blind_steps.status();
  std::vector<Pose2d> blind_chained;
  for (const auto& step : *blind_steps) blind_chained.push_back(step.pose);
  EXPECT_LT(MeanPositionError(blind_chained, t.poses, 0, t.frames()), 1.0);
}

// A featureless frame is a failed step: the pose stands still, and the
// next frame is matched against the featureless one (and fails too).
TEST(ReferenceChainTest, AFailedStepIsNoMotion) {
  auto s = Scenario::Create(Course(0, true));
  ASSERT_TRUE(s.ok()) << s.status();
  const Pose2d first{10.0, 5.0, 0.3};
  ReferenceChain chain((*s)->MainCamera(), first, {});
  auto a = chain.Add((*s)->MainFrame(0, 0).jpeg, 1.6);
  ASSERT_TRUE(a.ok()) << a.status();
  EXPECT_TRUE(a->ok);
  EXPECT_EQ(Distance(a->pose, first), 0.0);
  const cv::Mat grey(240, 320, CV_8UC3, cv::Scalar(120, 120, 120));
  auto b = chain.Add(testing::EncodeJpeg(grey, 90), 1.6);
  ASSERT_TRUE(b.ok()) << b.status();
  EXPECT_FALSE(b->ok);
  EXPECT_EQ(Distance(b->pose, first), 0.0);
  EXPECT_EQ(b->pose.heading, first.heading);
  auto c = chain.Add((*s)->MainFrame(0, 1).jpeg, 1.6);
  ASSERT_TRUE(c.ok()) << c.status();
  EXPECT_FALSE(c->ok);
  EXPECT_EQ(Distance(c->pose, first), 0.0);
  // The one after is matched against frame 1 and moves again.
  auto d = chain.Add((*s)->MainFrame(0, 2).jpeg, 1.6);
  ASSERT_TRUE(d.ok()) << d.status();
  EXPECT_TRUE(d->ok);
  EXPECT_GT(Distance(d->pose, first), 0.3);
}

TEST(ReferenceChainTest, RejectsBytesThatAreNotAFrame) {
  ReferenceChain chain(CameraModel(), Pose2d{}, {});
  EXPECT_EQ(chain.Add({1, 2, 3}, 0.0).status().code(),
            absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace topomap::eval
