#include "core/engine/tracking.h"

#include <gtest/gtest.h>

#include <cmath>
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
  EXPECT_EQ(back->Encode(), m.Encode());
  // A state written before place views: no place window yet.
  std::vector<double> old = m.Encode();
  old.resize(old.size() - 2);
  auto before = TrackingMemory::Decode(old);
  ASSERT_TRUE(before.ok()) << before.status();
  EXPECT_EQ(before->place_trail_start, 0);
  std::vector<double> bad = m.Encode();
  bad.back() = 10;  // the place window's next before its start
  EXPECT_FALSE(TrackingMemory::Decode(bad).ok());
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
  // the place window after them).
  std::vector<double> old = m.Encode();
  old.resize(old.size() - 12);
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

}  // namespace
}  // namespace topomap::engine
