// Health follows whether the database can really be written. The trigger
// is a real one: topomapd runs under a file-size limit (RLIMIT_FSIZE), so
// its SQLite writes start failing with EFBIG once the WAL reaches it, as
// they would on a full disk (root, which runs CI, is not stopped by file
// permissions). Then: health NOT_SERVING, ingests fail with a clear status,
// the process stays up, reads still work, raising the limit brings SERVING
// back, and nothing acknowledged is lost across a restart.
#include <gtest/gtest.h>
#include <sys/resource.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <thread>

#include "grpc/health/v1/health.grpc.pb.h"
#include "tests/map_readback.h"
#include "tests/server_process.h"
#include "tests/test_scene.h"

namespace topomap::tests {
namespace {

#if TOPOMAP_TESTS_HAVE_STORAGE

using Health = grpc::health::v1::HealthCheckResponse;

// A 256-descriptor sonar frame: ~4 KB of payload, so the limit is reached
// after a few hundred frames.
v1::IngestFrameRequest Frame(int64_t seq, std::mt19937& rng) {
  v1::IngestFrameRequest r = TestScene::SonarFrame(
      "reef", "auv", seq, Pose2d{0.5 + 0.01 * seq, 1.0, 0.0}, rng);
  *r.mutable_frame()->mutable_observations(0) =
      TestScene::SonarObservation(rng, 256);
  return r;
}

TEST(HealthTest, NotServingWhileTheDatabaseCannotBeWritten) {
  char tmpl[] = "/tmp/topomap-health-XXXXXX";
  ASSERT_NE(mkdtemp(tmpl), nullptr);
  const std::string dir = tmpl;
  struct RemoveDir {
    std::string path;
    ~RemoveDir() { std::filesystem::remove_all(path); }
  } remove_dir{dir};
  constexpr int64_t kLimit = 1 << 20;  // bytes per file
  std::vector<int64_t> acked;
  {
    ServerProcess::Options o;
    o.dir = dir;
    o.file_size_limit = kLimit;
    auto s = ServerProcess::Start(o);
    ASSERT_TRUE(s.ok()) << s.status();
    ServerProcess& server = **s;
    auto maps = v1::MapService::NewStub(server.channel());
    auto mapping = v1::MappingService::NewStub(server.channel());
    v1::CreateMapResponse created;
    ASSERT_TRUE(
        maps->CreateMap(Ctx().get(), TestScene::NewMap("reef"), &created).ok());

    // Frames until the limit stops one.
    std::mt19937 rng(11);
    grpc::Status failed;
    int64_t seq = 0;
    for (; seq < 5000; ++seq) {
      v1::IngestFrameResponse r;
      grpc::Status st = mapping->IngestFrame(Ctx().get(), Frame(seq, rng), &r);
      if (!st.ok()) {
        failed = st;
        break;
      }
      acked.push_back(seq);
    }
    ASSERT_FALSE(failed.ok()) << "the file-size limit never stopped a write";
    ASSERT_GT(acked.size(), 10u) << failed.error_message();
    EXPECT_TRUE(failed.error_code() == grpc::StatusCode::UNAVAILABLE ||
                failed.error_code() == grpc::StatusCode::RESOURCE_EXHAUSTED)
        << failed.error_code() << " " << failed.error_message();
    EXPECT_NE(failed.error_message().find("database write failed"),
              std::string::npos)
        << failed.error_message();

    EXPECT_TRUE(WaitForHealth(server.channel(), Health::NOT_SERVING))
        << server.Log();
    // The service names report it too, not just the "" entry.
    {
      auto health = grpc::health::v1::Health::NewStub(server.channel());
      grpc::health::v1::HealthCheckRequest req;
      req.set_service("topomap.v1.MappingService");
      grpc::health::v1::HealthCheckResponse resp;
      ASSERT_TRUE(health->Check(Ctx().get(), req, &resp).ok());
      EXPECT_EQ(resp.status(), Health::NOT_SERVING);
    }
    // Still failing the same way, still up, reads still answered, and the
    // failed frame left nothing behind.
    v1::IngestFrameResponse r;
    grpc::Status again = mapping->IngestFrame(Ctx().get(), Frame(seq, rng), &r);
    EXPECT_EQ(again.error_code(), failed.error_code()) << again.error_message();
    EXPECT_TRUE(server.Running());
    absl::StatusOr<StoredFrames> stored =
        ReadStoredFrames(server.channel(), "reef");
    ASSERT_TRUE(stored.ok()) << stored.status();
    EXPECT_EQ(stored->frames, static_cast<int64_t>(acked.size()));
    EXPECT_EQ(stored->sequences["auv"], acked);
    EXPECT_NE(server.Log().find("NOT_SERVING"), std::string::npos);

    // The disk is "fixed": the same frame now commits and health recovers.
    rlimit unlimited{RLIM_INFINITY, RLIM_INFINITY};
    ASSERT_EQ(prlimit(server.pid(), RLIMIT_FSIZE, &unlimited, nullptr), 0)
        << std::strerror(errno);
    grpc::Status retried =
        mapping->IngestFrame(Ctx().get(), Frame(seq, rng), &r);
    ASSERT_TRUE(retried.ok()) << retried.error_message();
    EXPECT_FALSE(r.result().duplicate());
    acked.push_back(seq);
    EXPECT_TRUE(WaitForHealth(server.channel(), Health::SERVING))
        << server.Log();
    EXPECT_EQ(server.Stop(), 0) << server.Log();
  }
  // A restart without any limit has every acknowledged frame, once.
  auto s = ServerProcess::Start(dir);
  ASSERT_TRUE(s.ok()) << s.status();
  absl::StatusOr<StoredFrames> stored =
      ReadStoredFrames((*s)->channel(), "reef");
  ASSERT_TRUE(stored.ok()) << stored.status();
  EXPECT_EQ(stored->frames, static_cast<int64_t>(acked.size()));
  EXPECT_EQ(stored->sequences["auv"], acked);
  EXPECT_EQ((*s)->Stop(), 0) << (*s)->Log();
}

#else

TEST(HealthTest, NeedsStorage) {
  GTEST_SKIP() << "topomapd built without storage/: nothing is written";
}

#endif

}  // namespace
}  // namespace topomap::tests
