#include "eval/scene/scenario.h"

#include <gtest/gtest.h>

#include <cmath>
#include <map>

namespace topomap::eval {
namespace {

Scenario::Options Survey(double step_m) {
  Scenario::Options o;
  o.path = Scenario::Path::kLawnmower;
  o.loops = 2;
  o.step_m = step_m;
  o.lane_length_m = 4.0;
  o.level = 1;
  o.data_dir = TOPOMAP_OPENCV_DATA_DIR;
  return o;
}

// The re-survey flies the first flight's lanes again, pose for pose, after a
// transit home; no step of the whole track is longer than step_m, so the
// odometry always has an overlapping previous frame.
TEST(ScenarioTest, SurveyFliesTheSameLanesTwice) {
  constexpr double kStep = 0.1;
  auto s = Scenario::Create(Survey(kStep));
  ASSERT_TRUE(s.ok()) << s.status();
  ASSERT_EQ((*s)->vehicles().size(), 1u);
  const VehicleTrack& t = (*s)->vehicles()[0];
  ASSERT_EQ(t.pass.size(), t.poses.size());
  ASSERT_EQ(t.lane.size(), t.poses.size());
  ASSERT_EQ(t.altitudes_m.size(), t.poses.size());

  // Flight 1, the transit, flight 2: in that order, each contiguous.
  std::vector<int> first, transit, second;
  for (int i = 0; i < t.frames(); ++i) {
    (t.pass[i] == 0 ? first : t.pass[i] == 1 ? second : transit).push_back(i);
  }
  ASSERT_FALSE(first.empty());
  ASSERT_FALSE(transit.empty());
  ASSERT_EQ(first.size(), second.size());
  EXPECT_EQ(first.front(), 0);
  EXPECT_EQ(second.back(), t.frames() - 1);
  EXPECT_EQ(first.back() + 1, transit.front());
  EXPECT_EQ(transit.back() + 1, second.front());
  for (size_t k = 0; k < first.size(); ++k) {
    const Pose2d& a = t.poses[first[k]];
    const Pose2d& b = t.poses[second[k]];
    EXPECT_NEAR(Distance(a, b), 0.0, 1e-9) << k;
    EXPECT_NEAR(a.heading, b.heading, 1e-9) << k;
    EXPECT_EQ(t.lane[first[k]], t.lane[second[k]]) << k;
  }
  for (int i : transit) {
    EXPECT_EQ(t.lane[i], -1);
    EXPECT_NEAR(t.poses[i].heading, -M_PI / 2, 1e-9);  // straight home
  }

  // Four lanes of 4 m (40 frames at 0.1 m), 0.8 m apart, flown alternately
  // along +x and -x.
  std::map<int, std::vector<int>> lanes;
  for (int i : first) {
    if (t.lane[i] >= 0) lanes[t.lane[i]].push_back(i);
  }
  ASSERT_EQ(lanes.size(), 4u);
  for (const auto& [lane, frames] : lanes) {
    SCOPED_TRACE(lane);
    EXPECT_GE(frames.size(), 40u);
    EXPECT_LE(frames.size(), 41u);  // the last lane keeps the survey's end
    EXPECT_EQ(frames.back() - frames.front() + 1, int(frames.size()));
    for (int i : frames) {
      EXPECT_NEAR(t.poses[i].y - t.poses[lanes[0][0]].y, 0.8 * lane, 1e-9);
      EXPECT_NEAR(std::cos(t.poses[i].heading), lane % 2 ? -1.0 : 1.0, 1e-9);
    }
  }

  for (int i = 1; i < t.frames(); ++i) {
    const double d = Distance(t.poses[i - 1], t.poses[i]);
    EXPECT_GT(d, 0.5 * kStep) << i;
    EXPECT_LE(d, 1.01 * kStep) << i;
  }
}

// Frames are a pure function of (scenario, vehicle, index): a scenario
// created again renders the same bytes; another index renders others.
TEST(ScenarioTest, SurveyFramesRepeatExactly) {
  auto a = Scenario::Create(Survey(0.1));
  auto b = Scenario::Create(Survey(0.1));
  ASSERT_TRUE(a.ok()) << a.status();
  ASSERT_TRUE(b.ok()) << b.status();
  const int last = (*a)->vehicles()[0].frames() - 1;
  for (int i : {0, 57, last}) {
    const SensorFrame fa = (*a)->MainFrame(0, i);
    const SensorFrame fb = (*b)->MainFrame(0, i);
    EXPECT_FALSE(fa.jpeg.empty());
    EXPECT_EQ(fa.jpeg, fb.jpeg) << i;
    EXPECT_EQ(fa.altimeter_m, fb.altimeter_m) << i;
  }
  EXPECT_NE((*a)->MainFrame(0, 0).jpeg, (*a)->MainFrame(0, 1).jpeg);
}

TEST(ScenarioTest, LoopLabelsOnePassPerCircle) {
  Scenario::Options o;
  o.frames_per_loop = 20;
  o.loops = 3;
  o.data_dir = TOPOMAP_OPENCV_DATA_DIR;
  auto s = Scenario::Create(o);
  ASSERT_TRUE(s.ok()) << s.status();
  const VehicleTrack& t = (*s)->vehicles()[0];
  ASSERT_EQ(t.frames(), 60);
  ASSERT_EQ(t.pass.size(), 60u);
  ASSERT_EQ(t.lane.size(), 60u);
  for (int i = 0; i < 60; ++i) {
    EXPECT_EQ(t.pass[i], i / 20);
    EXPECT_EQ(t.lane[i], -1);
  }
}

TEST(ScenarioTest, RejectsASurveyStepTheOdometryCannotFollow) {
  for (double step : {0.0, -0.1, 0.5}) {
    auto s = Scenario::Create(Survey(step));
    ASSERT_FALSE(s.ok()) << step;
    EXPECT_EQ(s.status().code(), absl::StatusCode::kInvalidArgument);
  }
  Scenario::Options o = Survey(0.1);
  o.lane_length_m = 0.0;
  EXPECT_EQ(Scenario::Create(o).status().code(),
            absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace topomap::eval
