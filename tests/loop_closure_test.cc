// Issue 15 item 7 through the real topomapd: DescribeMap's loop-closure
// counters (optimisations, loop edges, loops kept and rejected, the last
// solve's cost, places and time) are zero on a new map and move after a run
// that comes back over its own start, and the frame that applies the solve
// says so (IngestResult.map_optimized).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <opencv2/core.hpp>
#include <random>
#include <vector>

#include "core/testing/image_encoding.h"
#include "core/testing/trajectories.h"
#include "tests/server_process.h"
#include "tests/test_scene.h"

namespace topomap::tests {
namespace {

// A frame of featureless, noisy grey: odometry fails and the vehicle coasts
// on its motion model, so the pass drifts until the loop closes.
v1::IngestFrameRequest BlindFrame(v1::IngestFrameRequest r, int seq) {
  cv::Mat grey(240, 320, CV_8UC1, cv::Scalar(128));
  cv::Mat noise(240, 320, CV_8UC1);
  cv::theRNG().state = static_cast<uint64_t>(seq) * 104729 + 1;
  cv::randn(noise, 0, 3);
  grey += noise;
  const std::vector<uint8_t> jpeg = testing::EncodeJpeg(grey, 92);
  r.mutable_frame()->mutable_observations(0)->set_image(jpeg.data(),
                                                        jpeg.size());
  return r;
}

v1::MapDescription Describe(v1::MapService::Stub& maps,
                            const std::string& map) {
  v1::DescribeMapRequest d;
  d.set_map_id(map);
  v1::MapDescription desc;
  const grpc::Status s = maps.DescribeMap(Ctx().get(), d, &desc);
  EXPECT_TRUE(s.ok()) << s.error_message();
  return desc;
}

TEST(LoopClosureTest, DescribeMapCountsTheOptimisationsOfARunWithARevisit) {
  auto s = ServerProcess::Start("");
  ASSERT_TRUE(s.ok()) << s.status();
  auto maps = v1::MapService::NewStub((*s)->channel());
  auto mapping = v1::MappingService::NewStub((*s)->channel());
  v1::CreateMapResponse created;
  ASSERT_TRUE(
      maps->CreateMap(Ctx().get(), TestScene::NewMap("loop"), &created).ok());
  const v1::LoopClosureDescription before =
      Describe(*maps, "loop").loop_closure();
  EXPECT_EQ(before.optimizations(), 0);
  EXPECT_EQ(before.loop_constraints(), 0);
  EXPECT_EQ(before.loops_accepted(), 0);
  EXPECT_EQ(before.final_cost(), 0.0);

  // Twice round a loop of 1.5 m radius over the 5.12 m seabed, with a fast
  // blind stretch on the first pass (as MapEngineTest.
  // ClosingTheLoopMovesTheDriftedFirstPassBack).
  const TestScene& scene = TestScene::Get();
  const std::vector<Pose2d> loop =
      topomap::testing::LoopTrajectory({2.56, 2.56}, 1.5, 100, 2);
  int optimized_frames = 0;
  int seq = 0;
  for (int k = 0; k < static_cast<int>(loop.size()); ++k) {
    if (k > 40 && k < 52 && k % 2 == 0) continue;
    v1::IngestFrameRequest r = scene.ImageFrame("loop", "auv", seq, loop[k]);
    if (k > 40 && k < 52) r = BlindFrame(std::move(r), seq);
    if (k == 0) {
      r.mutable_frame()->mutable_pose_prior()->set_x(loop[0].x);
      r.mutable_frame()->mutable_pose_prior()->set_y(loop[0].y);
      r.mutable_frame()->mutable_pose_prior()->set_heading(loop[0].heading);
    }
    v1::IngestFrameResponse response;
    const grpc::Status st = mapping->IngestFrame(Ctx().get(), r, &response);
    ASSERT_TRUE(st.ok()) << "frame " << seq << ": " << st.error_message();
    if (response.result().map_optimized()) ++optimized_frames;
    ++seq;
  }

  const v1::LoopClosureDescription after =
      Describe(*maps, "loop").loop_closure();
  std::printf(
      "%d frames, %d applied a solve; optimisations %lld, loop edges %lld, "
      "last kept %lld and rejected %lld, cost %.3g, places %lld, %.3f s\n",
      seq, optimized_frames, static_cast<long long>(after.optimizations()),
      static_cast<long long>(after.loop_constraints()),
      static_cast<long long>(after.loops_accepted()),
      static_cast<long long>(after.loops_rejected()), after.final_cost(),
      static_cast<long long>(after.places_optimized()), after.solve_seconds());
  EXPECT_GT(after.optimizations(), 0);
  EXPECT_EQ(after.optimizations(), optimized_frames);
  EXPECT_GT(after.loop_constraints(), 0);
  EXPECT_GT(after.loops_accepted(), 0);
  EXPECT_LE(after.loops_accepted() + after.loops_rejected(),
            after.loop_constraints());
  EXPECT_GT(after.final_cost(), 0.0);
  EXPECT_TRUE(std::isfinite(after.final_cost()));
  EXPECT_GT(after.places_optimized(), 1);
  EXPECT_GT(after.last_frame(), 0);
  EXPECT_LT(after.last_frame(), seq);
  EXPECT_GT(after.solve_seconds(), 0.0);

  // GetMapGraph gives each place its position bound: 0 at the pose prior's
  // place, grown by odometry elsewhere.
  auto inspect = v1::InspectionService::NewStub((*s)->channel());
  v1::GetMapGraphRequest g;
  g.set_map_id("loop");
  auto context = Ctx();
  auto reader = inspect->GetMapGraph(context.get(), g);
  std::vector<v1::PlaceMsg> places;
  v1::MapGraphPage page;
  while (reader->Read(&page)) {
    for (const v1::PlaceMsg& p : page.places()) places.push_back(p);
  }
  const grpc::Status read = reader->Finish();
  ASSERT_TRUE(read.ok()) << read.error_message();
  ASSERT_GE(static_cast<int64_t>(places.size()), after.places_optimized());
  double largest = 0.0;
  for (const v1::PlaceMsg& p : places) {
    ASSERT_TRUE(p.has_position_sigma_m()) << "place " << p.place_id();
    EXPECT_TRUE(std::isfinite(p.position_sigma_m()));
    EXPECT_GE(p.position_sigma_m(), 0.0);
    largest = std::max(largest, p.position_sigma_m());
  }
  EXPECT_EQ(places.front().position_sigma_m(), 0.0);  // the prior's place
  EXPECT_GT(largest, 0.0);
}

}  // namespace
}  // namespace topomap::tests
