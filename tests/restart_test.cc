// Stop and start topomapd on the same database: the maps answer the same
// localisations and paths.
#include <gtest/gtest.h>

#include <filesystem>

#include "tests/server_process.h"
#include "tests/test_scene.h"

namespace topomap::tests {
namespace {

#if TOPOMAP_TESTS_HAVE_STORAGE

struct Answers {
  v1::MapDescription desc;
  v1::LocalizeResponse where;
  v1::PlanPathResponse path;
};

Answers Ask(ServerProcess& server) {
  Answers a;
  auto maps = v1::MapService::NewStub(server.channel());
  auto nav = v1::NavigationService::NewStub(server.channel());
  v1::DescribeMapRequest d;
  d.set_map_id("reef");
  EXPECT_TRUE(maps->DescribeMap(Ctx().get(), d, &a.desc).ok());
  v1::LocalizeRequest loc;
  loc.set_map_id("reef");
  *loc.add_observations() =
      TestScene::Get().CameraObservation(Pose2d{1.7, 1.51, 0.0});
  grpc::Status s = nav->Localize(Ctx().get(), loc, &a.where);
  EXPECT_TRUE(s.ok()) << s.error_message();
  v1::PlanPathRequest p;
  p.set_map_id("reef");
  p.mutable_from()->set_vehicle_id("auv1");
  p.mutable_to()->set_place_id(1);
  s = nav->PlanPath(Ctx().get(), p, &a.path);
  EXPECT_TRUE(s.ok()) << s.error_message();
  return a;
}

TEST(RestartTest, SameAnswersAfterRestart) {
  char tmpl[] = "/tmp/topomap-restart-XXXXXX";
  ASSERT_NE(mkdtemp(tmpl), nullptr);
  const std::string dir = tmpl;
  Answers before;
  {
    auto s = ServerProcess::Start(dir);
    ASSERT_TRUE(s.ok()) << s.status();
    auto maps = v1::MapService::NewStub((*s)->channel());
    auto mapping = v1::MappingService::NewStub((*s)->channel());
    v1::CreateMapResponse created;
    ASSERT_TRUE(
        maps->CreateMap(Ctx().get(), TestScene::NewMap("reef"), &created).ok());
    for (int i = 0; i < 10; ++i) {
      v1::IngestFrameResponse r;
      ASSERT_TRUE(mapping
                      ->IngestFrame(Ctx().get(),
                                    TestScene::Get().ImageFrame(
                                        "reef", "auv1", i,
                                        Pose2d{1.5 + 0.06 * i, 1.5, 0.0}),
                                    &r)
                      .ok());
    }
    before = Ask(**s);
    EXPECT_EQ((*s)->Stop(), 0) << (*s)->Log();
  }
  auto s = ServerProcess::Start(dir);
  ASSERT_TRUE(s.ok()) << s.status();
  const Answers after = Ask(**s);
  EXPECT_EQ(after.desc.frames(), before.desc.frames());
  EXPECT_EQ(after.desc.nodes(), before.desc.nodes());
  EXPECT_EQ(after.desc.places(), before.desc.places());
  EXPECT_EQ(after.desc.place_edges(), before.desc.place_edges());
  EXPECT_DOUBLE_EQ(after.where.pose().x(), before.where.pose().x());
  EXPECT_DOUBLE_EQ(after.where.pose().y(), before.where.pose().y());
  EXPECT_EQ(after.where.supporting_matches(),
            before.where.supporting_matches());
  ASSERT_EQ(after.path.place_ids_size(), before.path.place_ids_size());
  for (int i = 0; i < after.path.place_ids_size(); ++i) {
    EXPECT_EQ(after.path.place_ids(i), before.path.place_ids(i));
  }
  EXPECT_DOUBLE_EQ(after.path.cost(), before.path.cost());
  EXPECT_EQ((*s)->Stop(), 0);
  s->reset();
  std::filesystem::remove_all(dir);
}

#else

TEST(RestartTest, NeedsStorage) {
  GTEST_SKIP() << "topomapd built without storage/: maps are not persisted";
}

#endif

}  // namespace
}  // namespace topomap::tests
