#include "core/engine/loop_closer.h"

#include <gtest/gtest.h>

#include <cmath>
#include <vector>

namespace topomap::engine {
namespace {

using optimization::ConstraintKind;
using optimization::PoseConstraint;

PoseConstraint Edge(int64_t from, int64_t to, const Pose2d& m, double sigma_m,
                    double sigma_rad, ConstraintKind kind) {
  PoseConstraint c;
  c.from = PlaceId(from);
  c.to = PlaceId(to);
  c.measurement = m;
  c.information =
      Eigen::Vector3d(1 / (sigma_m * sigma_m), 1 / (sigma_m * sigma_m),
                      1 / (sigma_rad * sigma_rad))
          .asDiagonal();
  c.kind = kind;
  return c;
}

// A square of 40 places, 1 m apart, laid by odometry that turns 0.5 degrees
// too far at every step: the last place comes back far from the first.
struct DriftedSquare {
  map::PlaceGraph places;
  std::vector<Pose2d> truth;
  std::vector<PoseConstraint> odometry;

  DriftedSquare() {
    Pose2d t{0, 0, 0}, drifted{0, 0, 0};
    for (int i = 0; i < 40; ++i) {
      truth.push_back(t);
      places.AddPlace(drifted, VehicleId("v"), i);
      const double turn = (i + 1) % 10 == 0 ? M_PI / 2 : 0.0;
      const Pose2d step{1.0, 0.0, turn};
      const Pose2d measured{1.0, 0.0, turn + 0.5 * M_PI / 180};
      odometry.push_back(
          Edge(i + 1, i + 2, measured, 0.01, 0.01, ConstraintKind::kOdometry));
      t = Compose(t, step);
      drifted = Compose(drifted, measured);
    }
    odometry.pop_back();  // place 41 does not exist
  }
  double MeanError() const {
    double sum = 0;
    for (int i = 0; i < 40; ++i) {
      sum += Distance(places.place(PlaceId(i + 1))->pose, truth[i]);
    }
    return sum / 40;
  }
};

TEST(LoopCloserTest, DueWaitsForALoopEnoughDisagreementAndNewPlaces) {
  DriftedSquare sq;
  LoopClosureOptions options;
  options.min_new_place_fraction = 0.25;  // 10 of the 40 places
  LoopCloser closer(options);
  for (const auto& c : sq.odometry) {
    closer.Add(c, sq.places);
    closer.PlaceAdded();
  }
  // The odometry agrees with the drifted poses: nothing to do.
  EXPECT_LT(closer.state().chi2_since, 1e-6);
  EXPECT_FALSE(closer.Due(40));
  // The loop: place 40 seen from place 1 where the truth has it.
  const Pose2d seen = Between(sq.truth[0], sq.truth[39]);
  closer.Add(Edge(1, 40, seen, 0.01, 0.01, ConstraintKind::kLoop), sq.places);
  EXPECT_GT(closer.state().chi2_since, options.trigger_chi2);
  EXPECT_TRUE(closer.Due(40));
  EXPECT_FALSE(closer.Due(1000));  // too few new places for a larger map

  LoopClosureOptions off = options;
  off.enabled = false;
  LoopCloser disabled(off);
  disabled.Restore(closer.state(), sq.places);
  EXPECT_FALSE(disabled.Due(40));
}

TEST(LoopCloserTest, OptimizeClosesTheSquare) {
  DriftedSquare sq;
  LoopCloser closer(LoopClosureOptions{});
  for (const auto& c : sq.odometry) closer.Add(c, sq.places);
  closer.Add(Edge(1, 40, Between(sq.truth[0], sq.truth[39]), 0.01, 0.01,
                  ConstraintKind::kLoop),
             sq.places);
  const double before = sq.MeanError();
  closer.Start(sq.places, 123);
  ASSERT_TRUE(closer.pending());
  // Applied one frame later (+ one per 250 places).
  EXPECT_FALSE(closer.DueToApply(123));
  EXPECT_TRUE(closer.DueToApply(124));
  EXPECT_EQ(closer.state().loops_since, 0);
  EXPECT_EQ(closer.state().chi2_since, 0.0);
  auto outcome = closer.Finish();
  ASSERT_TRUE(outcome.has_value());
  EXPECT_FALSE(closer.pending());
  const auto& o = *outcome;
  ASSERT_EQ(o.after.size(), 40u);
  EXPECT_EQ(o.solve.place_bound, 41);
  EXPECT_EQ(o.solve.constraints, 40);
  const Pose2d place20 = sq.places.place(PlaceId(20))->pose;
  std::vector<PlaceId> ids;
  std::vector<Pose2d> poses;
  for (const auto& n : o.after) {
    ids.push_back(n.id);
    poses.push_back(n.pose);
  }
  ASSERT_TRUE(sq.places.SetPoses(ids, poses).ok());
  const double after = sq.MeanError();
  std::printf("square: mean error %.3f m before, %.3f m after\n", before,
              after);
  EXPECT_GT(before, 0.5);
  EXPECT_LT(after, 0.5 * before);
  // A point in place 20's frame moves as the place did.
  auto moved = o.corrections.Apply(PlaceId(20), place20.translation());
  ASSERT_TRUE(moved.ok());
  EXPECT_LT((*moved - o.after[19].pose.translation()).norm(), 1e-9);

  const LoopClosureStats& st = closer.state().stats;
  EXPECT_EQ(st.optimizations, 1);
  EXPECT_EQ(st.loops_accepted, 1);
  EXPECT_EQ(st.loops_rejected, 0);
  EXPECT_EQ(st.places_optimized, 40);
  EXPECT_EQ(st.frame, 123);
}

TEST(LoopCloserTest, NothingToOptimizeWithoutConstraints) {
  map::PlaceGraph places;
  places.AddPlace({0, 0, 0}, VehicleId("v"), 0);
  LoopCloser closer(LoopClosureOptions{});
  closer.Start(places, 0);
  EXPECT_FALSE(closer.Finish().has_value());
  EXPECT_FALSE(closer.pending());
  EXPECT_EQ(closer.state().stats.optimizations, 0);
}

TEST(LoopCloserTest, StateRoundTripsAndBadArraysAreRejected) {
  DriftedSquare sq;
  LoopCloser closer(LoopClosureOptions{});
  for (const auto& c : sq.odometry) closer.Add(c, sq.places);
  closer.Add(Edge(1, 40, {0.5, 0.25, 0.1}, 0.02, 0.03, ConstraintKind::kLoop),
             sq.places);
  closer.Start(sq.places, 7);
  ASSERT_TRUE(closer.Finish().has_value());
  closer.Add(Edge(2, 39, {1, 2, 3}, 0.02, 0.03, ConstraintKind::kLoop),
             sq.places);
  closer.PlaceAdded();
  closer.Start(sq.places, 9);  // pending while the state is stored
  const std::vector<double> v = EncodeLoopClosureState(closer.state());
  auto back = DecodeLoopClosureState(v);
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(EncodeLoopClosureState(*back), v);
  EXPECT_EQ(back->constraints.size(), 41u);
  EXPECT_EQ(back->constraints.back().kind, ConstraintKind::kLoop);
  EXPECT_EQ(back->constraints.back().information,
            closer.state().constraints.back().information);
  EXPECT_EQ(back->loops_since, 0);  // Start counted them in
  EXPECT_EQ(back->places_since, 0);
  EXPECT_EQ(back->stats.optimizations, 1);
  EXPECT_EQ(back->stats.loop_constraints, 2);
  ASSERT_TRUE(back->pending.has_value());
  EXPECT_EQ(back->pending->started_frame, 9);
  EXPECT_EQ(back->pending->apply_frame, 10);
  EXPECT_EQ(back->pending->constraints, 41);

  // A restored closer solves the pending graph again, to the same poses.
  LoopCloser restored(LoopClosureOptions{});
  restored.Restore(*back, sq.places);
  ASSERT_TRUE(restored.pending());
  auto a = closer.Finish();
  auto b = restored.Finish();
  ASSERT_TRUE(a.has_value() && b.has_value());
  ASSERT_EQ(a->after.size(), b->after.size());
  for (size_t k = 0; k < a->after.size(); ++k) {
    EXPECT_EQ(a->after[k].pose.x, b->after[k].pose.x);
    EXPECT_EQ(a->after[k].pose.heading, b->after[k].pose.heading);
  }

  std::vector<double> bad = v;
  bad.pop_back();
  EXPECT_FALSE(DecodeLoopClosureState(bad).ok());  // a value short
  bad = v;
  bad[0] = 2;
  EXPECT_FALSE(DecodeLoopClosureState(bad).ok());  // unknown format
  bad = v;
  bad[17] = bad[18];  // the first constraint from a place to itself
  EXPECT_FALSE(DecodeLoopClosureState(bad).ok());
  bad = v;
  bad[17 + 6] = -1;  // information not positive definite
  EXPECT_FALSE(DecodeLoopClosureState(bad).ok());
  bad = v;
  bad[1] = std::nan("");
  EXPECT_FALSE(DecodeLoopClosureState(bad).ok());
  EXPECT_FALSE(DecodeLoopClosureState({}).ok());
}

TEST(LoopCloserTest, CellsAnchorToTheFirstPlaceThatSawThem) {
  map::PlaceGraph places;
  const PlaceId a = places.AddPlace({0, 0, 0}, VehicleId("v"), 0);
  const PlaceId b = places.AddPlace({1, 0, 0}, VehicleId("v"), 1);
  ASSERT_TRUE(
      places.LinkNodes(a, SensorId("cam"), {NodeId(1), NodeId(2)}).ok());
  ASSERT_TRUE(
      places.LinkNodes(b, SensorId("cam"), {NodeId(2), NodeId(3)}).ok());
  ASSERT_TRUE(places.LinkNodes(b, SensorId("dvl"), {NodeId(1)}).ok());

  LoopCloser live(LoopClosureOptions{});
  live.Anchor(0, NodeId(1), a);
  live.Anchor(0, NodeId(2), a);
  live.Anchor(0, NodeId(2), b);  // keeps a
  live.Anchor(0, NodeId(3), b);
  live.Anchor(1, NodeId(1), b);
  live.Forget(0, NodeId(3));  // the cell was deleted
  EXPECT_EQ(live.AnchorOf(0, NodeId(2)), a);
  EXPECT_FALSE(live.AnchorOf(0, NodeId(3)).has_value());
  EXPECT_FALSE(live.AnchorOf(5, NodeId(1)).has_value());

  // Rebuilt from the places' links, as after a restart: the same anchors.
  LoopCloser loaded(LoopClosureOptions{});
  loaded.RestoreAnchors(
      places, {SensorId("cam"), SensorId("dvl")},
      [](size_t sensor, NodeId n) { return !(sensor == 0 && n == NodeId(3)); });
  for (size_t s = 0; s < 2; ++s) {
    for (int64_t n = 1; n <= 3; ++n) {
      EXPECT_EQ(loaded.AnchorOf(s, NodeId(n)), live.AnchorOf(s, NodeId(n)))
          << "sensor " << s << " cell " << n;
    }
  }
}

}  // namespace
}  // namespace topomap::engine
