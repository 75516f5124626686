#include "core/engine/tracking.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

namespace topomap::engine {
namespace {

TEST(TrackingMemoryTest, EncodeDecodeRoundTripsTheTrail) {
  TrackingMemory m;
  m.state = TrackingState::kCoasting;
  m.has_velocity = true;
  m.velocity = {0.1, -0.2, 0.03};
  m.velocity_dt_us = 33'000;
  m.last_timestamp_us = 1'000'000;
  m.coasted = 2;
  m.rejected_fixes = 1;
  m.metres_per_pixel = 0.0101;
  m.trail_start = {12, 7};
  m.trail_next = {40, 9};
  m.trail_travelled_m = 1.25;
  m.place_trail_start = 30;
  m.place_trail_next = 52;
  m.scale_variance = 1e-5;
  m.scale_innovation = -3e-3;
  m.scale_innovation2 = 2e-4;
  m.chain_m = 12.5;
  auto back = TrackingMemory::Decode(m.Encode());
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->state, m.state);
  EXPECT_EQ(back->velocity.heading, m.velocity.heading);
  EXPECT_EQ(back->coasted, 2);
  EXPECT_EQ(back->trail_start, m.trail_start);
  EXPECT_EQ(back->trail_next, m.trail_next);
  EXPECT_EQ(back->trail_travelled_m, 1.25);
  EXPECT_EQ(back->place_trail_start, 30);
  EXPECT_EQ(back->place_trail_next, 52);
  EXPECT_EQ(back->scale_variance, 1e-5);
  EXPECT_EQ(back->scale_innovation, -3e-3);
  EXPECT_EQ(back->scale_innovation2, 2e-4);
  EXPECT_EQ(back->chain_m, 12.5);
  EXPECT_EQ(back->Encode(), m.Encode());
  // A state written before the ground scale's filter: its defaults (no
  // scale uncertainty yet, no odometry chain).
  std::vector<double> old = m.Encode();
  old.resize(old.size() - 4);
  auto unfiltered = TrackingMemory::Decode(old);
  ASSERT_TRUE(unfiltered.ok()) << unfiltered.status();
  EXPECT_EQ(unfiltered->place_trail_next, 52);
  EXPECT_EQ(unfiltered->scale_variance, 0.0);
  EXPECT_EQ(unfiltered->chain_m, -1.0);
  // ... and before place views: no place window yet.
  old.resize(old.size() - 2);
  auto before = TrackingMemory::Decode(old);
  ASSERT_TRUE(before.ok()) << before.status();
  EXPECT_EQ(before->place_trail_start, 0);
  std::vector<double> bad = m.Encode();
  bad[bad.size() - 5] = 10;  // the place window's next before its start
  EXPECT_FALSE(TrackingMemory::Decode(bad).ok());
  bad = m.Encode();
  bad[bad.size() - 4] = -1e-6;  // a negative variance
  EXPECT_FALSE(TrackingMemory::Decode(bad).ok());
  old = m.Encode();
  old.resize(old.size() - 1);  // no schema wrote that length
  EXPECT_FALSE(TrackingMemory::Decode(old).ok());
}

TEST(TrackingMemoryTest, DecodesStatesWrittenBeforeTheTrailAndRejectsBadOnes) {
  std::vector<double> old = TrackingMemory().Encode();
  old.resize(10);  // schema v2 stored ten values
  auto m = TrackingMemory::Decode(old);
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_TRUE(m->trail_start.empty());

  TrackingMemory t;
  t.trail_start = {5};
  t.trail_next = {9};
  std::vector<double> v = t.Encode();
  v.pop_back();
  EXPECT_FALSE(TrackingMemory::Decode(v).ok());  // one id short
  v = t.Encode();
  v[12] = 10;  // the start past the next
  EXPECT_FALSE(TrackingMemory::Decode(v).ok());
}

// stored_map_fuzzer: values beyond the integers' range were cast anyway
// (undefined; UBSan aborted on a timestamp of -4.6e158).
TEST(TrackingMemoryTest, RejectsValuesBeyondTheIntegersRange) {
  for (int i : {5, 6, 7, 8}) {
    std::vector<double> v = TrackingMemory().Encode();
    v[i] = i < 7 ? -4.6e158 : 1e12;
    EXPECT_FALSE(TrackingMemory::Decode(v).ok()) << "value " << i;
    v[i] = 1e9;  // in range for each
    EXPECT_TRUE(TrackingMemory::Decode(v).ok()) << "value " << i;
  }
}

TEST(TrackingMemoryTest, OdometrySincePlaceRoundTripsAndOldStatesDecode) {
  TrackingMemory m;
  m.trail_start = {3};
  m.trail_next = {4};
  RecordSincePlace({1.0, 0.0, 0.1}, 0.01, 0.001, &m);
  RecordSincePlace({1.0, 0.0, 0.0}, 0.01, 0.001, &m);
  // The second step's position picks up the first step's heading variance
  // over its 1 m lever.
  EXPECT_DOUBLE_EQ(m.since_place_position_variance, 0.02 + 0.001);
  EXPECT_DOUBLE_EQ(m.since_place_heading_variance, 0.002);
  EXPECT_NEAR(m.since_place.x, 1.0 + std::cos(0.1), 1e-12);
  EXPECT_NEAR(m.since_place.y, std::sin(0.1), 1e-12);
  m.since_place_broken = true;
  m.has_candidate = true;
  m.candidate = {1.5, -2.0, 0.25};
  auto back = TrackingMemory::Decode(m.Encode());
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->Encode(), m.Encode());
  EXPECT_TRUE(back->since_place_broken);
  EXPECT_TRUE(back->has_candidate);
  EXPECT_EQ(back->candidate.heading, 0.25);

  // A state written before loop closure: the trail without these ten (and
  // the place window and the ground scale's filter after them).
  std::vector<double> old = m.Encode();
  old.resize(old.size() - 16);
  auto before = TrackingMemory::Decode(old);
  ASSERT_TRUE(before.ok()) << before.status();
  EXPECT_EQ(before->since_place_position_variance, 0.0);
  EXPECT_FALSE(before->since_place_broken);

  ResetSincePlace(&m);
  EXPECT_EQ(m.since_place.x, 0.0);
  EXPECT_EQ(m.since_place_heading_variance, 0.0);
  EXPECT_FALSE(m.since_place_broken);
}

// The window's start trails the vehicle by one to two trail lengths: cells
// born before the vehicle came, and then those born more than a trail
// length before the last move, count as the map.
TEST(TrackingMemoryTest, TrailStartLagsOneToTwoTrailLengths) {
  TrackingMemory m;
  // first frame: everything is the map
  AdvanceTrail({100}, 7, 0.0, 2.0, &m);
  EXPECT_EQ(m.trail_start, std::vector<int64_t>{100});
  EXPECT_EQ(m.place_trail_start, 7);
  AdvanceTrail({110}, 9, 1.5, 2.0, &m);
  EXPECT_EQ(m.trail_start, std::vector<int64_t>{100});
  AdvanceTrail({120}, 11, 1.0, 2.0, &m);  // 2.5 m: the window moves
  EXPECT_EQ(m.trail_start, std::vector<int64_t>{100});
  EXPECT_EQ(m.trail_next, std::vector<int64_t>{120});
  EXPECT_EQ(m.place_trail_start, 7);
  EXPECT_EQ(m.place_trail_next, 11);
  // cells 100..119 and places 7..10 are 2-4.5 m back now
  AdvanceTrail({150}, 19, 2.0, 2.0, &m);
  EXPECT_EQ(m.trail_start, std::vector<int64_t>{120});
  EXPECT_EQ(m.trail_next, std::vector<int64_t>{150});
  EXPECT_EQ(m.place_trail_start, 11);
  EXPECT_EQ(m.place_trail_next, 19);
  // Standing still moves nothing, however many frames.
  for (int i = 0; i < 100; ++i) AdvanceTrail({150 + i}, 19, 0.0, 2.0, &m);
  EXPECT_EQ(m.trail_start, std::vector<int64_t>{120});
  // A sensor added later starts at its present cells.
  AdvanceTrail({300, 4}, 19, 0.0, 2.0, &m);
  EXPECT_EQ(m.trail_start, (std::vector<int64_t>{120, 4}));
}

// A vehicle's tracked log-scale against a truth, frame by frame: the
// odometry's drift (none here) and one fix a frame whose scale is off by
// `noise` (rms of the log). Returns the rms tracking error over the last
// half of the frames.
double TrackScale(double truth_log, double noise, int frames, uint32_t seed,
                  TrackingMemory* m, double* tracked_log) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> n(0.0, noise);
  double sum2 = 0.0;
  for (int i = 0; i < frames; ++i) {
    GrowGroundScaleVariance(ScaleStep::kKeyPoints, m);
    const double ratio = std::exp(truth_log - *tracked_log + n(rng));
    *tracked_log += std::log(FilterGroundScale(ratio, 0.001, 0.002, m));
    if (i >= frames / 2) {
      sum2 += (*tracked_log - truth_log) * (*tracked_log - truth_log);
    }
  }
  return std::sqrt(sum2 / (frames - frames / 2));
}

TEST(GroundScaleFilterTest, TheFirstFixIsTakenNearlyWhole) {
  TrackingMemory m;  // no fix yet: the camera model's nominal altitude
  GrowGroundScaleVariance(ScaleStep::kKeyPoints, &m);
  const double factor = FilterGroundScale(1.04, 0.001, 0.002, &m);
  EXPECT_NEAR(factor, 1.04, 0.002);
  EXPECT_LT(m.scale_variance, 0.01 * 0.01);
  EXPECT_GT(m.scale_innovation2, 0.0);
}

// Fixes 1.5% off the truth (rms, as the long survey's were): the filter
// keeps the scale within half a percent, where taking half of every fix
// kept it within 0.87% (1.5% x sqrt(1/3)).
TEST(GroundScaleFilterTest, NoisyFixesMoveASettledScaleLittle) {
  for (uint32_t seed : {1u, 2u, 3u}) {
    TrackingMemory m;
    double tracked = 0.0;
    const double rms = TrackScale(0.0, 0.015, 400, seed, &m, &tracked);
    EXPECT_LT(rms, 0.005) << "seed " << seed;
    // The innovations measured the fixes' noise.
    EXPECT_GT(m.scale_innovation2, 0.010 * 0.010) << "seed " << seed;
    EXPECT_LT(m.scale_innovation2, 0.025 * 0.025) << "seed " << seed;
  }
}

TEST(GroundScaleFilterTest, AWildFixMovesTheScaleLittle) {
  TrackingMemory m;
  double tracked = 0.0;
  TrackScale(0.0, 0.015, 200, 4, &m, &tracked);
  GrowGroundScaleVariance(ScaleStep::kKeyPoints, &m);
  // 10% off: it counts as three sigmas, and the filter takes a share of
  // that. Taking half of it, as before, moved the scale 4.9%.
  const double factor = FilterGroundScale(1.10, 0.001, 0.002, &m);
  EXPECT_GT(factor, 1.0);
  EXPECT_LT(factor, 1.01);
}

// A scale that ran 30% off (the swell at level 4 followed on dense steps
// alone) is caught up with: the fixes count at most three sigmas each, but
// they keep counting.
TEST(GroundScaleFilterTest, AScaleFarOffIsCaughtUpWith) {
  TrackingMemory m;
  double tracked = 0.0;
  TrackScale(0.0, 0.015, 200, 7, &m, &tracked);
  tracked = std::log(1.3);
  const double rms = TrackScale(0.0, 0.015, 200, 8, &m, &tracked);
  EXPECT_LT(std::abs(tracked), 0.01);
  EXPECT_LT(rms, 0.01);
}

// A step the odometry could not measure leaves the scale less sure.
TEST(GroundScaleFilterTest, DenseAndFailedStepsLeaveTheScaleLessSure) {
  TrackingMemory a, b, c;
  for (TrackingMemory* m : {&a, &b, &c}) m->scale_variance = 1e-6;
  GrowGroundScaleVariance(ScaleStep::kKeyPoints, &a);
  GrowGroundScaleVariance(ScaleStep::kDense, &b);
  GrowGroundScaleVariance(ScaleStep::kNone, &c);
  EXPECT_LT(a.scale_variance, b.scale_variance);
  EXPECT_LT(b.scale_variance, c.scale_variance);
}

// The scale the map holds differs from the tracked one by 3% (a vehicle
// whose nominal altitude is off, or one reaching cells laid at another
// scale): consistent fixes carry the scale there.
TEST(GroundScaleFilterTest, AConsistentDifferenceIsFollowed) {
  TrackingMemory m;
  double tracked = 0.0;
  TrackScale(0.0, 0.015, 200, 5, &m, &tracked);
  const double rms = TrackScale(std::log(1.03), 0.015, 400, 6, &m, &tracked);
  EXPECT_LT(rms, 0.006);
  EXPECT_NEAR(tracked, std::log(1.03), 0.01);
}

TEST(GroundScaleFilterTest, RefusesWhatIsNotAScale) {
  TrackingMemory m;
  for (double bad : {0.0, -1.0, std::nan(""), HUGE_VAL}) {
    EXPECT_EQ(FilterGroundScale(bad, 0.001, 0.002, &m), 1.0) << bad;
  }
  EXPECT_EQ(m.scale_innovation2, 0.0);
}

}  // namespace
}  // namespace topomap::engine
