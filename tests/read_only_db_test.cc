// A database that cannot be written (issue 14 item 11). Root, which runs
// CI, is not stopped by file permissions, so the tests use what stops root
// too: a read-only mount (a tmpfs of their own; skipped without the
// privilege to mount).
//  * Read-only at start: topomapd used to refuse to start (SQLite cannot
//    create the -shm file of a WAL database there) although docs/STORAGE.md
//    promised reads. Now it starts, serves reads, refuses writes with
//    FAILED_PRECONDITION, and health says NOT_SERVING.
//  * Read-only while running (a read-only bind mount over the folder,
//    which leaves the files topomapd has open writable): health said
//    NOT_SERVING while writes still succeeded. Now writes are refused
//    UNAVAILABLE too, until the folder is writable again.
#include <gtest/gtest.h>
#include <sys/mount.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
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

// A folder with a tmpfs of its own mounted at `mnt`, unmounted (with
// anything mounted over it) and removed at the end.
class ReadOnlyDbTest : public ::testing::Test {
 protected:
  void SetUp() override {
    if (geteuid() != 0) GTEST_SKIP() << "needs root to mount a tmpfs";
    char tmpl[] = "/tmp/topomap-rodb-XXXXXX";
    ASSERT_NE(mkdtemp(tmpl), nullptr);
    dir_ = tmpl;
    mnt_ = dir_ + "/mnt";
    fs::create_directory(mnt_);
    if (mount("tmpfs", mnt_.c_str(), "tmpfs", 0, "size=16m") != 0) {
      GTEST_SKIP() << "cannot mount a tmpfs: " << std::strerror(errno);
    }
    mounted_ = true;
  }
  void TearDown() override {
    if (mounted_) {
      while (umount2(mnt_.c_str(), MNT_DETACH) == 0) {
      }
    }
    if (!dir_.empty()) fs::remove_all(dir_);
  }
  ServerProcess::Options Server(bool wait_for_serving = true) const {
    ServerProcess::Options o;
    o.dir = dir_;
    o.default_args = false;
    o.args = {"--listen",           "127.0.0.1:0", "--db",
              mnt_ + "/topomap.db", "--log-level", "info"};
    o.wait_for_serving = wait_for_serving;
    return o;
  }
  // A map with one frame, written by a server that is stopped again.
  void MakeDatabase() {
    auto s = ServerProcess::Start(Server());
    ASSERT_TRUE(s.ok()) << s.status();
    auto maps = v1::MapService::NewStub((*s)->channel());
    auto mapping = v1::MappingService::NewStub((*s)->channel());
    v1::CreateMapResponse created;
    ASSERT_TRUE(
        maps->CreateMap(Ctx().get(), TestScene::NewMap("reef"), &created).ok());
    v1::IngestFrameResponse r;
    ASSERT_TRUE(mapping->IngestFrame(Ctx().get(), Frame(0), &r).ok());
    ASSERT_EQ((*s)->Stop(), 0) << (*s)->Log();
  }
  v1::IngestFrameRequest Frame(int64_t seq) {
    return TestScene::SonarFrame("reef", "auv", seq,
                                 Pose2d{1.0 + 0.05 * seq, 1.0, 0.0}, rng_);
  }

  std::string dir_, mnt_;
  bool mounted_ = false;
  std::mt19937 rng_{9};
};

TEST_F(ReadOnlyDbTest, AReadOnlyDatabaseStartsAndServesReads) {
  MakeDatabase();
  ASSERT_EQ(
      mount(nullptr, mnt_.c_str(), nullptr, MS_REMOUNT | MS_RDONLY, nullptr), 0)
      << std::strerror(errno);
  auto s = ServerProcess::Start(Server(/*wait_for_serving=*/false));
  ASSERT_TRUE(s.ok()) << s.status();
  ServerProcess& server = **s;
  EXPECT_EQ(*CheckHealth(server.channel()), Health::NOT_SERVING);
  absl::StatusOr<StoredFrames> stored =
      ReadStoredFrames(server.channel(), "reef");
  ASSERT_TRUE(stored.ok()) << stored.status();
  EXPECT_EQ(stored->frames, 1);
  auto mapping = v1::MappingService::NewStub(server.channel());
  v1::IngestFrameResponse r;
  grpc::Status write = mapping->IngestFrame(Ctx().get(), Frame(1), &r);
  EXPECT_EQ(write.error_code(), grpc::StatusCode::FAILED_PRECONDITION)
      << write.error_message();
  EXPECT_NE(write.error_message().find("read-only"), std::string::npos)
      << write.error_message();
  EXPECT_TRUE(server.Running());
  EXPECT_EQ(server.Stop(), 0) << server.Log();
}

TEST_F(ReadOnlyDbTest, WritesStopWhenTheFolderBecomesReadOnly) {
  auto s = ServerProcess::Start(Server());
  ASSERT_TRUE(s.ok()) << s.status();
  ServerProcess& server = **s;
  auto maps = v1::MapService::NewStub(server.channel());
  auto mapping = v1::MappingService::NewStub(server.channel());
  v1::CreateMapResponse created;
  ASSERT_TRUE(
      maps->CreateMap(Ctx().get(), TestScene::NewMap("reef"), &created).ok());
  v1::IngestFrameResponse r;
  ASSERT_TRUE(mapping->IngestFrame(Ctx().get(), Frame(0), &r).ok());

  // A read-only bind mount over the folder: new paths are read-only, the
  // files topomapd has open stay writable (a plain remount would be EBUSY).
  ASSERT_EQ(mount(mnt_.c_str(), mnt_.c_str(), nullptr, MS_BIND, nullptr), 0)
      << std::strerror(errno);
  ASSERT_EQ(mount(nullptr, mnt_.c_str(), nullptr,
                  MS_REMOUNT | MS_BIND | MS_RDONLY, nullptr),
            0)
      << std::strerror(errno);
  EXPECT_TRUE(WaitForHealth(server.channel(), Health::NOT_SERVING))
      << server.Log();
  grpc::Status refused = mapping->IngestFrame(Ctx().get(), Frame(1), &r);
  EXPECT_EQ(refused.error_code(), grpc::StatusCode::UNAVAILABLE)
      << refused.error_message();
  EXPECT_NE(refused.error_message().find("cannot be written now"),
            std::string::npos)
      << refused.error_message();
  absl::StatusOr<StoredFrames> stored =
      ReadStoredFrames(server.channel(), "reef");
  ASSERT_TRUE(stored.ok()) << stored.status();
  EXPECT_EQ(stored->frames, 1);

  // Writable again: the same frame is stored and health recovers.
  ASSERT_EQ(umount2(mnt_.c_str(), 0), 0) << std::strerror(errno);
  grpc::Status retried = mapping->IngestFrame(Ctx().get(), Frame(1), &r);
  EXPECT_TRUE(retried.ok()) << retried.error_message();
  EXPECT_TRUE(WaitForHealth(server.channel(), Health::SERVING)) << server.Log();
  EXPECT_EQ(server.Stop(), 0) << server.Log();
}

#else

TEST(ReadOnlyDbTest, NeedsStorage) {
  GTEST_SKIP() << "topomapd built without storage/";
}

#endif

}  // namespace
}  // namespace topomap::tests
