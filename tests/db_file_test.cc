// The database file taken away under a running topomapd (issue 14 item 3):
// unlinked, moved or replaced by another file. A process keeps writing to
// the file it has open, so before the guard frames and maps were still
// acknowledged, health said SERVING, and a restart had none of them. Now
// the server notices that the path no longer names the file it has open:
// health NOT_SERVING, writes UNAVAILABLE with a message saying what
// happened and to restart, reads still answered, the process up.
#include <gtest/gtest.h>

#include <filesystem>
#include <random>
#include <thread>

#include "grpc/health/v1/health.grpc.pb.h"
#include "tests/map_readback.h"
#include "tests/server_process.h"
#include "tests/test_scene.h"

namespace topomap::tests {
namespace {

#if TOPOMAP_TESTS_HAVE_STORAGE

namespace fs = std::filesystem;
using Health = grpc::health::v1::HealthCheckResponse;

enum class Fault { kUnlinked, kMoved, kReplaced };

class DbFileTest : public ::testing::TestWithParam<Fault> {};

TEST_P(DbFileTest, WritesAreRefusedAndHealthSaysSo) {
  char tmpl[] = "/tmp/topomap-dbfile-XXXXXX";
  ASSERT_NE(mkdtemp(tmpl), nullptr);
  const std::string dir = tmpl;
  struct RemoveDir {
    std::string path;
    ~RemoveDir() { fs::remove_all(path); }
  } remove_dir{dir};
  std::mt19937 rng(5);
  const std::string db = dir + "/topomap.db";
  {
    auto s = ServerProcess::Start(dir);
    ASSERT_TRUE(s.ok()) << s.status();
    ServerProcess& server = **s;
    auto maps = v1::MapService::NewStub(server.channel());
    auto mapping = v1::MappingService::NewStub(server.channel());
    v1::CreateMapResponse created;
    ASSERT_TRUE(
        maps->CreateMap(Ctx().get(), TestScene::NewMap("reef"), &created).ok());
    v1::IngestFrameResponse r;
    ASSERT_TRUE(mapping
                    ->IngestFrame(Ctx().get(),
                                  TestScene::SonarFrame("reef", "auv", 0,
                                                        Pose2d{1, 1, 0}, rng),
                                  &r)
                    .ok());

    switch (GetParam()) {
      case Fault::kUnlinked:
        for (const char* suffix : {"", "-wal", "-shm"}) {
          ASSERT_TRUE(fs::remove(db + suffix)) << suffix;
        }
        break;
      case Fault::kMoved:
        fs::create_directory(dir + "/elsewhere");
        for (const char* suffix : {"", "-wal", "-shm"}) {
          fs::rename(db + suffix, dir + "/elsewhere/topomap.db" + suffix);
        }
        break;
      case Fault::kReplaced:
        // Another file (a copy of the main file) renamed over the path.
        fs::copy_file(db, dir + "/copy.db");
        fs::rename(dir + "/copy.db", db);
        break;
    }
    // The probe sees it without any write.
    EXPECT_TRUE(WaitForHealth(server.channel(), Health::NOT_SERVING))
        << server.Log();

    grpc::Status frame = mapping->IngestFrame(
        Ctx().get(),
        TestScene::SonarFrame("reef", "auv", 1, Pose2d{1.1, 1, 0}, rng), &r);
    EXPECT_EQ(frame.error_code(), grpc::StatusCode::UNAVAILABLE)
        << frame.error_message();
    EXPECT_NE(frame.error_message().find("removed or moved away"),
              std::string::npos)
        << frame.error_message();
    EXPECT_NE(frame.error_message().find("restart topomapd"), std::string::npos)
        << frame.error_message();
    grpc::Status map =
        maps->CreateMap(Ctx().get(), TestScene::NewMap("other"), &created);
    EXPECT_EQ(map.error_code(), grpc::StatusCode::UNAVAILABLE)
        << map.error_message();

    // Reads are answered from the file still open: one frame, one map.
    absl::StatusOr<StoredFrames> stored =
        ReadStoredFrames(server.channel(), "reef");
    ASSERT_TRUE(stored.ok()) << stored.status();
    EXPECT_EQ(stored->frames, 1);
    v1::ListMapsResponse listed;
    ASSERT_TRUE(
        maps->ListMaps(Ctx().get(), v1::ListMapsRequest(), &listed).ok());
    ASSERT_EQ(listed.map_ids_size(), 1);
    EXPECT_EQ(listed.map_ids(0), "reef");
    EXPECT_TRUE(server.Running());
    EXPECT_TRUE(CheckHealth(server.channel()).ok());
    EXPECT_EQ(*CheckHealth(server.channel()), Health::NOT_SERVING);
    EXPECT_EQ(server.Stop(), 0) << server.Log();
  }
  if (GetParam() != Fault::kMoved) return;
  // Moved back, the database has what was acknowledged and nothing else.
  for (const char* suffix : {"", "-wal", "-shm"}) {
    const std::string from = dir + "/elsewhere/topomap.db" + suffix;
    if (fs::exists(from)) fs::rename(from, db + suffix);
  }
  auto s = ServerProcess::Start(dir);
  ASSERT_TRUE(s.ok()) << s.status();
  absl::StatusOr<StoredFrames> stored =
      ReadStoredFrames((*s)->channel(), "reef");
  ASSERT_TRUE(stored.ok()) << stored.status();
  EXPECT_EQ(stored->frames, 1);
  EXPECT_EQ(stored->sequences["auv"], std::vector<int64_t>{0});
  EXPECT_EQ((*s)->Stop(), 0) << (*s)->Log();
}

INSTANTIATE_TEST_SUITE_P(Faults, DbFileTest,
                         ::testing::Values(Fault::kUnlinked, Fault::kMoved,
                                           Fault::kReplaced),
                         [](const ::testing::TestParamInfo<Fault>& info) {
                           switch (info.param) {
                             case Fault::kUnlinked:
                               return "Unlinked";
                             case Fault::kMoved:
                               return "Moved";
                             case Fault::kReplaced:
                               return "Replaced";
                           }
                           return "Unknown";
                         });

#else

TEST(DbFileTest, NeedsStorage) {
  GTEST_SKIP() << "topomapd built without storage/: there is no file";
}

#endif

}  // namespace
}  // namespace topomap::tests
