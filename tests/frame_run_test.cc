// A vehicle that reboots and counts its sequences from 0 again (issue 14
// item 9). Before, every such frame was answered duplicate = true with the
// old frame's result and its images were dropped. Now the server keeps a
// digest of each frame's observations: the same sequence with other
// content is FAILED_PRECONDITION saying to start a new run, a new run
// (Frame.run) is accepted from sequence 0 and keeps the old run's
// trajectory, and all of it survives a restart; WatchMap's changes name
// their run.
#include <gtest/gtest.h>

#include <filesystem>
#include <random>

#include "tests/server_process.h"
#include "tests/test_scene.h"

namespace topomap::tests {
namespace {

v1::IngestFrameRequest Frame(int64_t run, int64_t seq, std::mt19937& rng) {
  v1::IngestFrameRequest r = TestScene::SonarFrame(
      "reef", "auv-1", seq, Pose2d{1.0 + 0.05 * (seq + 10 * run), 1.0, 0.0},
      rng);
  r.mutable_frame()->set_run(run);
  return r;
}

struct Track {
  int64_t last_run = -1;
  int64_t last_sequence = -1;
  std::vector<std::pair<int64_t, int64_t>> points;  // (run, sequence)
};

// A console following the vehicle on WatchMap sees where its new run
// starts: each change names its frame's run (before, MapChange had the
// sequence only, which starts again at 0 in the new run).
TEST(FrameRunTest, WatchedChangesNameTheirRun) {
  auto s = ServerProcess::Start("");
  ASSERT_TRUE(s.ok()) << s.status();
  auto maps = v1::MapService::NewStub((*s)->channel());
  auto mapping = v1::MappingService::NewStub((*s)->channel());
  auto inspect = v1::InspectionService::NewStub((*s)->channel());
  v1::CreateMapResponse created;
  ASSERT_TRUE(
      maps->CreateMap(Ctx().get(), TestScene::NewMap("reef"), &created).ok());
  auto watch_ctx = Ctx();
  v1::WatchMapRequest w;
  w.set_map_id("reef");
  auto watch = inspect->WatchMap(watch_ctx.get(), w);
  watch->WaitForInitialMetadata();  // subscribed from here on
  std::mt19937 rng(5);
  const std::vector<std::pair<int64_t, int64_t>> want = {
      {0, 0}, {0, 1}, {1, 0}, {1, 1}};
  v1::IngestFrameResponse r;
  for (const auto& [run, seq] : want) {
    ASSERT_TRUE(
        mapping->IngestFrame(Ctx().get(), Frame(run, seq, rng), &r).ok());
  }
  std::vector<std::pair<int64_t, int64_t>> seen;
  v1::MapChange change;
  while (seen.size() < want.size() && watch->Read(&change)) {
    EXPECT_EQ(change.vehicle_id(), "auv-1");
    seen.emplace_back(change.run(), change.sequence());
  }
  EXPECT_EQ(seen, want);
  watch_ctx->TryCancel();
  watch->Finish();
  EXPECT_EQ((*s)->Stop(), 0) << (*s)->Log();
}

#if TOPOMAP_TESTS_HAVE_STORAGE

Track ReadTrack(ServerProcess& server) {
  auto inspect = v1::InspectionService::NewStub(server.channel());
  v1::GetMapGraphRequest req;
  req.set_map_id("reef");
  req.set_include_trajectories(true);
  std::unique_ptr<grpc::ClientContext> ctx = Ctx();  // outlives the reader
  auto reader = inspect->GetMapGraph(ctx.get(), req);
  Track t;
  v1::MapGraphPage page;
  while (reader->Read(&page)) {
    for (const v1::VehicleTrack& v : page.vehicles()) {
      if (v.vehicle().vehicle_id() != "auv-1") continue;
      t.last_run = v.vehicle().last_run();
      t.last_sequence = v.vehicle().last_sequence();
      for (const v1::TrajectoryPoint& p : v.trajectory()) {
        t.points.emplace_back(p.run(), p.sequence());
      }
    }
  }
  EXPECT_TRUE(reader->Finish().ok());
  return t;
}

TEST(FrameRunTest, AReusedSequenceIsRefusedAndANewRunIsKept) {
  char tmpl[] = "/tmp/topomap-run-XXXXXX";
  ASSERT_NE(mkdtemp(tmpl), nullptr);
  const std::string dir = tmpl;
  struct RemoveDir {
    std::string path;
    ~RemoveDir() { std::filesystem::remove_all(path); }
  } remove_dir{dir};
  std::mt19937 rng(3);
  const std::vector<std::pair<int64_t, int64_t>> want = {
      {0, 0}, {0, 1}, {0, 2}, {1, 0}, {1, 1}};
  v1::IngestFrameRequest first_of_run1;
  {
    auto s = ServerProcess::Start(dir);
    ASSERT_TRUE(s.ok()) << s.status();
    auto maps = v1::MapService::NewStub((*s)->channel());
    auto mapping = v1::MappingService::NewStub((*s)->channel());
    v1::CreateMapResponse created;
    ASSERT_TRUE(
        maps->CreateMap(Ctx().get(), TestScene::NewMap("reef"), &created).ok());
    v1::IngestFrameResponse r;
    std::vector<v1::IngestFrameRequest> run0;
    for (int seq = 0; seq < 3; ++seq) {
      run0.push_back(Frame(0, seq, rng));
      ASSERT_TRUE(mapping->IngestFrame(Ctx().get(), run0.back(), &r).ok());
    }
    // The vehicle rebooted and counts from 0 again, in the same run.
    grpc::Status reused =
        mapping->IngestFrame(Ctx().get(), Frame(0, 0, rng), &r);
    EXPECT_EQ(reused.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
    EXPECT_NE(reused.error_message().find(
                  "sequence 0 of auv-1 was already used for a different "
                  "frame; start a new run"),
              std::string::npos)
        << reused.error_message();
    // A real resend is still a duplicate.
    ASSERT_TRUE(mapping->IngestFrame(Ctx().get(), run0[1], &r).ok());
    EXPECT_TRUE(r.result().duplicate());
    // Run 1 starts again at 0.
    first_of_run1 = Frame(1, 0, rng);
    ASSERT_TRUE(mapping->IngestFrame(Ctx().get(), first_of_run1, &r).ok());
    EXPECT_FALSE(r.result().duplicate());
    EXPECT_EQ(r.result().run(), 1);
    ASSERT_TRUE(mapping->IngestFrame(Ctx().get(), Frame(1, 1, rng), &r).ok());
    // Back to run 0 is refused.
    grpc::Status back = mapping->IngestFrame(Ctx().get(), Frame(0, 3, rng), &r);
    EXPECT_EQ(back.error_code(), grpc::StatusCode::FAILED_PRECONDITION)
        << back.error_message();
    const Track t = ReadTrack(**s);
    EXPECT_EQ(t.last_run, 1);
    EXPECT_EQ(t.last_sequence, 1);
    EXPECT_EQ(t.points, want);
    EXPECT_EQ((*s)->Stop(), 0) << (*s)->Log();
  }
  // After a restart: the same trajectory, and the digests still tell a
  // resend from a reused sequence.
  auto s = ServerProcess::Start(dir);
  ASSERT_TRUE(s.ok()) << s.status();
  const Track t = ReadTrack(**s);
  EXPECT_EQ(t.last_run, 1);
  EXPECT_EQ(t.points, want);
  auto mapping = v1::MappingService::NewStub((*s)->channel());
  v1::IngestFrameResponse r;
  ASSERT_TRUE(mapping->IngestFrame(Ctx().get(), first_of_run1, &r).ok());
  EXPECT_TRUE(r.result().duplicate());
  EXPECT_EQ(
      mapping->IngestFrame(Ctx().get(), Frame(1, 0, rng), &r).error_code(),
      grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_EQ((*s)->Stop(), 0) << (*s)->Log();
}

#else

TEST(FrameRunTest, NeedsStorage) {
  GTEST_SKIP() << "topomapd built without storage/: nothing to restart";
}

#endif

}  // namespace
}  // namespace topomap::tests
