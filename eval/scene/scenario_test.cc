#include "eval/scene/scenario.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <map>
#include <opencv2/features2d.hpp>
#include <opencv2/imgcodecs.hpp>

#include "core/testing/trajectories.h"
#include "eval/service_runner.h"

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
  o = Survey(0.1);
  o.lanes = 14;  // 10.4 m of lanes on a 10.24 m seabed
  EXPECT_EQ(Scenario::Create(o).status().code(),
            absl::StatusCode::kInvalidArgument);
}

// A wider survey with a coarser camera: the lanes are spaced and the steps
// bounded in the camera's pixels, so at 1 cm per pixel (a 3.2 x 2.4 m
// footprint) the lanes are 1.6 m apart and a 0.5 m step is allowed.
TEST(ScenarioTest, SurveyLanesScaleWithTheFootprint) {
  Scenario::Options o = Survey(0.5);
  EXPECT_FALSE(Scenario::Create(o).ok());  // over 60 px at 5 mm
  o.metres_per_pixel = 0.01;
  o.seabed_side_m = 16.0;
  o.lanes = 6;
  o.lane_length_m = 8.0;
  o.loops = 1;
  auto s = Scenario::Create(o);
  ASSERT_TRUE(s.ok()) << s.status();
  const VehicleTrack& t = (*s)->vehicles()[0];
  std::map<int, std::vector<int>> lanes;
  for (int i = 0; i < t.frames(); ++i) {
    if (t.lane[i] >= 0) lanes[t.lane[i]].push_back(i);
  }
  ASSERT_EQ(lanes.size(), 6u);
  for (const auto& [lane, frames] : lanes) {
    EXPECT_NEAR(t.poses[frames.front()].y - t.poses[lanes[0][0]].y, 1.6 * lane,
                1e-9);
  }
  EXPECT_NEAR(testing::PathLength(t.poses), 6 * 8.0 + 5 * 1.6, 1e-6);
}

// A survey wider than the seabed is refused, with the numbers: at 5 mm per
// pixel the lanes are 0.8 m apart, and a 10 m seabed leaves 7 m between
// its margins, room for 9 lanes but not 12; no lanes at all is refused.
TEST(ScenarioTest, ASurveyWiderThanTheSeabedIsRefused) {
  Scenario::Options o = Survey(0.1);
  o.loops = 1;
  o.seabed_side_m = 10.0;
  o.lanes = 9;
  EXPECT_TRUE(Scenario::Create(o).ok());
  o.lanes = 12;
  auto wide = Scenario::Create(o);
  ASSERT_FALSE(wide.ok());
  EXPECT_EQ(wide.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(wide.status().message(), ::testing::HasSubstr("12 lanes"));
  o.lanes = 0;
  EXPECT_EQ(Scenario::Create(o).status().code(),
            absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace topomap::eval

namespace topomap::eval {
namespace {

// The outside tester's scene: 1 cm per pixel, 21 x 21 m, a 46 m lap.
Scenario::Options Course(double step_fraction, double turn_rate_deg) {
  Scenario::Options o;
  o.path = Scenario::Path::kCourse;
  o.metres_per_pixel = 0.01;
  o.seabed_side_m = 21.0;
  o.loop_length_m = 46.0;
  o.step_fraction = step_fraction;
  o.turn_rate_deg = turn_rate_deg;
  o.loops = 3;
  o.level = 2;  // the largest swell the grid's first levels fly
  o.data_dir = TOPOMAP_OPENCV_DATA_DIR;
  return o;
}

int SiftKeypoints(const SensorFrame& f) {
  const cv::Mat grey = cv::imdecode(f.jpeg, cv::IMREAD_GRAYSCALE);
  std::vector<cv::KeyPoint> kp;
  cv::SIFT::create(500)->detect(grey, kp);
  return static_cast<int>(kp.size());
}

// Steps a tenth of the 3.2 m footprint apart, the same lap flown three
// times, corners that turn at the requested 10 degrees a frame, and every
// footprint (at the highest altitude) on the 21 m seabed.
TEST(ScenarioCourseTest, StepTurnAndPassesAsRequested) {
  for (auto [step, turn] :
       {std::pair{0.1, 10.0}, std::pair{0.05, 3.0}, std::pair{0.3, 10.0}}) {
    SCOPED_TRACE(::testing::Message() << step << " " << turn);
    auto s = Scenario::Create(Course(step, turn));
    ASSERT_TRUE(s.ok()) << s.status();
    EXPECT_NEAR((*s)->FootprintWidthM(), 3.2, 1e-12);
    EXPECT_NEAR((*s)->seabed().size_m().x(), 21.0, 1e-9);
    EXPECT_EQ((*s)->MainCamera().MetresPerPixel(), 0.01);
    const VehicleTrack& t = (*s)->vehicles()[0];
    const int n = static_cast<int>(std::lround(46.0 / (step * 3.2)));
    ASSERT_EQ(t.frames(), 3 * n);
    double most_turn = 0, length = 0;
    for (int i = 0; i < t.frames(); ++i) {
      EXPECT_EQ(t.pass[i], i / n);
      if (i >= n) {
        EXPECT_NEAR(Distance(t.poses[i], t.poses[i - n]), 0.0, 1e-9);
      }
      if (i == 0) continue;
      const double d = Distance(t.poses[i - 1], t.poses[i]);
      if (i < n) length += d;
      EXPECT_GT(d, 0.97 * step * 3.2) << i;
      EXPECT_LT(d, 1.03 * step * 3.2) << i;
      most_turn = std::max(
          most_turn,
          std::abs(WrapAngle(t.poses[i].heading - t.poses[i - 1].heading)));
    }
    EXPECT_NEAR(length, 46.0 * (n - 1) / n, 0.5);
    EXPECT_NEAR(most_turn * 180 / M_PI, turn, 0.02 * turn);
    for (int i = 0; i < t.frames(); ++i) {
      CameraModel high = (*s)->MainCamera();
      high.altitude_m = t.altitudes_m[i];
      EXPECT_TRUE((*s)->seabed().Contains(t.poses[i], high)) << i;
    }
  }
  // A lap of 29 frames turns 360 degrees: at least 12.4 a frame, more than
  // the 10 asked; the corners are then as wide as the seabed allows.
  auto wide = Scenario::Create(Course(0.5, 10.0));
  ASSERT_TRUE(wide.ok()) << wide.status();
  const double most =
      topomap::testing::MaxHeadingChange((*wide)->vehicles()[0].poses);
  EXPECT_GE(most * 180 / M_PI, 360.0 / 29);
  EXPECT_LT(most * 180 / M_PI, 20.0);
}

TEST(ScenarioCourseTest, RejectsALoopThatDoesNotFit) {
  Scenario::Options o = Course(0.1, 10.0);
  o.loop_length_m = 100.0;  // 25 m of side on a 21 m seabed
  EXPECT_EQ(Scenario::Create(o).status().code(),
            absl::StatusCode::kInvalidArgument);
  o.seabed_side_m = 33.0;  // 3300 px: fits
  auto s = Scenario::Create(o);
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_NEAR(topomap::testing::PathLength((*s)->vehicles()[0].poses) / 3,
              100.0, 1.0);
  for (double step : {0.0, 0.7}) {
    EXPECT_EQ(Scenario::Create(Course(step, 10)).status().code(),
              absl::StatusCode::kInvalidArgument);
  }
  EXPECT_EQ(Scenario::Create(Course(0.1, 0.0)).status().code(),
            absl::StatusCode::kInvalidArgument);
}

// Over the sand areas' middle a dozen frames in a row see only 10-40 SIFT
// key points in clear water (the outside tester's 12-25), where the same
// frames of the mixed seabed have hundreds; the dark patches dim the floor
// and cost key points too.
TEST(ScenarioCourseTest, SandAndDarkPatchesStarveSift) {
  Scenario::Options o = Course(0.1, 10.0);
  o.level = 0;
  o.loops = 1;
  auto mixed = Scenario::Create(o);
  o.seabed = Scenario::SeabedKind::kSand;
  auto sand = Scenario::Create(o);
  o.seabed = Scenario::SeabedKind::kDark;
  auto dark = Scenario::Create(o);
  ASSERT_TRUE(mixed.ok()) << mixed.status();
  ASSERT_TRUE(sand.ok()) << sand.status();
  ASSERT_TRUE(dark.ok()) << dark.status();
  const VehicleTrack& t = (*sand)->vehicles()[0];
  const int n = t.frames();
  for (double f : {0.30, 0.75}) {
    const int i = static_cast<int>(f * n);
    SCOPED_TRACE(i);
    EXPECT_GT(SiftKeypoints((*mixed)->MainFrame(0, i)), 300);
    int starved = 0;
    for (int j = i - 6; j <= i + 6; ++j) {
      const int k = SiftKeypoints((*sand)->MainFrame(0, j));
      EXPECT_GE(k, 5) << j;
      EXPECT_LE(k, 45) << j;
      starved += k <= 30;
    }
    EXPECT_GE(starved, 8);
  }
  for (double f : {0.15, 0.50, 0.85}) {
    const int i = static_cast<int>(f * n);
    SCOPED_TRACE(i);
    const cv::Mat a =
        cv::imdecode((*dark)->MainFrame(0, i).jpeg, cv::IMREAD_GRAYSCALE);
    const cv::Mat b =
        cv::imdecode((*mixed)->MainFrame(0, i).jpeg, cv::IMREAD_GRAYSCALE);
    EXPECT_LT(cv::mean(a)[0], 0.5 * cv::mean(b)[0]);
    EXPECT_LT(SiftKeypoints((*dark)->MainFrame(0, i)),
              SiftKeypoints((*mixed)->MainFrame(0, i)));
  }
  // Away from the regions the floor is the mixed seabed's.
  EXPECT_EQ((*sand)->MainFrame(0, 0).jpeg, (*mixed)->MainFrame(0, 0).jpeg);
}

// Same options, same bytes; another seed or seabed kind, other bytes. A
// held-out view at no offset with MainFrame's noise seed is MainFrame.
TEST(ScenarioCourseTest, FramesRepeatExactly) {
  Scenario::Options o = Course(0.2, 10.0);
  o.seabed = Scenario::SeabedKind::kTextures;
  o.loops = 1;
  auto a = Scenario::Create(o);
  auto b = Scenario::Create(o);
  o.seed = 2;
  auto c = Scenario::Create(o);
  ASSERT_TRUE(a.ok() && b.ok() && c.ok());
  for (int i : {0, 17, 40}) {
    EXPECT_EQ((*a)->MainFrame(0, i).jpeg, (*b)->MainFrame(0, i).jpeg);
    EXPECT_NE((*a)->MainFrame(0, i).jpeg, (*c)->MainFrame(0, i).jpeg);
    auto same = (*a)->MainFrameAt(0, i, Pose2d{}, 11);
    ASSERT_TRUE(same.ok()) << same.status();
    EXPECT_EQ(same->jpeg, (*a)->MainFrame(0, i).jpeg);
    auto other = (*a)->MainFrameAt(0, i, Pose2d{0, 0.3, 0.26}, 97);
    ASSERT_TRUE(other.ok()) << other.status();
    EXPECT_NE(other->jpeg, (*a)->MainFrame(0, i).jpeg);
  }
  EXPECT_EQ((*a)->MainFrameAt(0, 0, Pose2d{30.0, 0, 0}, 97).status().code(),
            absl::StatusCode::kOutOfRange);
}

// Without the altimeter the server is sent no altitude; with it, the
// reading. The camera model keeps the nominal altitude either way.
TEST(ScenarioCourseTest, AltimeterReadingOnlyWhenSent) {
  Scenario::Options o = Course(0.3, 10.0);
  o.loops = 1;
  for (bool altimeter : {true, false}) {
    o.send_altimeter = altimeter;
    auto s = Scenario::Create(o);
    ASSERT_TRUE(s.ok()) << s.status();
    const v1::Frame f = MakeFrame(**s, SensorSetup(), 0, 3);
    ASSERT_EQ(f.observations_size(), 1);
    EXPECT_EQ(f.observations(0).has_altitude_m(), altimeter);
    EXPECT_EQ((*s)->MainCamera().altitude_m, kNominalAltitudeM);
  }
}

}  // namespace
}  // namespace topomap::eval
