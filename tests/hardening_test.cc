// Issue 14: attacks and faults that got through, each against the real
// topomapd. Every test here failed before its fix.
#include <gtest/gtest.h>
#include <signal.h>
#include <sqlite3.h>
#include <stdlib.h>
#include <sys/stat.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "grpc/health/v1/health.grpc.pb.h"
#include "tests/server_process.h"
#include "tests/test_scene.h"

namespace topomap::tests {
namespace {

using grpc::health::v1::HealthCheckResponse;

// A temporary folder that outlives one server, for restarts.
class TempDir {
 public:
  TempDir() {
    char tmpl[] = "/tmp/topomap-hardening-XXXXXX";
    if (mkdtemp(tmpl) != nullptr) path_ = tmpl;
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
  const std::string& path() const { return path_; }

 private:
  std::string path_;
};

// Runs `sql` on the database at `path` (the server must be stopped).
void Exec(const std::string& path, const std::string& sql) {
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
  char* error = nullptr;
  const int rc = sqlite3_exec(db, sql.c_str(), nullptr, nullptr, &error);
  EXPECT_EQ(rc, SQLITE_OK) << (error ? error : "");
  sqlite3_free(error);
  EXPECT_GT(sqlite3_changes(db), 0) << sql;
  sqlite3_close(db);
}

absl::StatusOr<int> Health(const std::shared_ptr<grpc::Channel>& channel,
                           const std::string& service) {
  auto stub = grpc::health::v1::Health::NewStub(channel);
  grpc::health::v1::HealthCheckRequest req;
  req.set_service(service);
  HealthCheckResponse resp;
  grpc::Status s = stub->Check(Ctx().get(), req, &resp);
  if (!s.ok()) return absl::UnknownError(s.error_message());
  return static_cast<int>(resp.status());
}

v1::IngestFrameRequest SonarFloats(const std::string& map, int64_t seq,
                                   std::vector<float> values) {
  std::mt19937 rng(seq);
  v1::IngestFrameRequest r = TestScene::SonarFrame(
      map, "auv", seq, Pose2d{1.0 + 0.1 * seq, 1, 0}, rng);
  auto* d = r.mutable_frame()->mutable_observations(0)->mutable_descriptors();
  d->set_encoding(v1::PackedDescriptors::ENCODING_FLOAT32);
  d->set_data(values.data(), values.size() * sizeof(float));
  return r;
}

// Creates `map` with one sonar frame in it.
void MakeMap(ServerProcess& server, const std::string& map) {
  auto maps = v1::MapService::NewStub(server.channel());
  auto mapping = v1::MappingService::NewStub(server.channel());
  v1::CreateMapResponse created;
  grpc::Status s =
      maps->CreateMap(Ctx().get(), TestScene::NewMap(map), &created);
  ASSERT_TRUE(s.ok()) << s.error_message();
  std::mt19937 rng(1);
  v1::IngestFrameResponse r;
  s = mapping->IngestFrame(
      Ctx().get(), TestScene::SonarFrame(map, "auv", 0, Pose2d{1, 1, 0}, rng),
      &r);
  ASSERT_TRUE(s.ok()) << s.error_message();
}

// Item 2: a single finite float32 of 1e20 in a descriptor frame was
// accepted, overflowed a cell's error to inf, and the next start refused
// every map ("FromState: cell 0 has a bad value").
TEST(DescriptorRangeTest, OutOfRangeValuesAreRefusedAndTheMapReloads) {
  TempDir dir;
  {
    auto s = ServerProcess::Start(dir.path());
    ASSERT_TRUE(s.ok()) << s.status();
    MakeMap(**s, "reef");
    auto mapping = v1::MappingService::NewStub((*s)->channel());
    std::vector<float> values(TestScene::kSonarDim * 24, 10.0f);
    values[3] = 1e20f;
    v1::IngestFrameResponse r;
    grpc::Status st =
        mapping->IngestFrame(Ctx().get(), SonarFloats("reef", 1, values), &r);
    EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_NE(st.error_message().find("outside the accepted range"),
              std::string::npos)
        << st.error_message();
    values[3] = -1e6f;  // the bound itself is accepted
    st = mapping->IngestFrame(Ctx().get(), SonarFloats("reef", 2, values), &r);
    EXPECT_TRUE(st.ok()) << st.error_message();
    EXPECT_EQ((*s)->Stop(), 0);  // checkpoints every map
  }
  auto s = ServerProcess::Start(dir.path());
  ASSERT_TRUE(s.ok()) << s.status();
  auto maps = v1::MapService::NewStub((*s)->channel());
  v1::DescribeMapRequest d;
  d.set_map_id("reef");
  v1::MapDescription desc;
  grpc::Status st = maps->DescribeMap(Ctx().get(), d, &desc);
  ASSERT_TRUE(st.ok()) << st.error_message();
  EXPECT_EQ(desc.frames(), 2);
}

// Item 2: a map that fails to load is reported and the others serve; a
// cell error of inf (what the overflow stored) now loads; deleting the
// broken map clears the report.
TEST(MapLoadTest, ABrokenMapIsReportedAndTheOthersServe) {
  TempDir dir;
  {
    auto s = ServerProcess::Start(dir.path());
    ASSERT_TRUE(s.ok()) << s.status();
    MakeMap(**s, "good");
    MakeMap(**s, "broken");
    MakeMap(**s, "overflowed");
    EXPECT_EQ((*s)->Stop(), 0);
  }
  const std::string db = dir.path() + "/topomap.db";
  Exec(db, "UPDATE gcs_nodes SET error = -1 WHERE map = 'broken'");
  Exec(db, "UPDATE gcs_nodes SET error = 9e999 WHERE map = 'overflowed'");

  auto s = ServerProcess::Start(dir.path());
  ASSERT_TRUE(s.ok()) << s.status();
  ServerProcess& server = **s;
  EXPECT_NE(server.Log().find("map broken failed to load"), std::string::npos)
      << server.Log();
  auto maps = v1::MapService::NewStub(server.channel());
  v1::ListMapsResponse list;
  ASSERT_TRUE(maps->ListMaps(Ctx().get(), v1::ListMapsRequest(), &list).ok());
  ASSERT_EQ(list.map_ids_size(), 2);
  EXPECT_EQ(list.map_ids(0), "good");
  EXPECT_EQ(list.map_ids(1), "overflowed");
  ASSERT_EQ(list.unavailable_maps_size(), 1);
  EXPECT_EQ(list.unavailable_maps(0).map_id(), "broken");
  EXPECT_NE(list.unavailable_maps(0).reason().find("bad value"),
            std::string::npos)
      << list.unavailable_maps(0).reason();
  EXPECT_EQ(*CheckHealth(server.channel()), HealthCheckResponse::SERVING);
  EXPECT_EQ(*Health(server.channel(), "topomap.v1.MapLoading"),
            HealthCheckResponse::NOT_SERVING);

  // The others serve and take frames.
  auto mapping = v1::MappingService::NewStub(server.channel());
  std::mt19937 rng(2);
  v1::IngestFrameResponse r;
  for (const std::string map : {"good", "overflowed"}) {
    grpc::Status st = mapping->IngestFrame(
        Ctx().get(),
        TestScene::SonarFrame(map, "auv", 1, Pose2d{1.2, 1, 0}, rng), &r);
    EXPECT_TRUE(st.ok()) << map << ": " << st.error_message();
  }
  // The broken one answers with the reason, and can be deleted.
  v1::DescribeMapRequest d;
  d.set_map_id("broken");
  v1::MapDescription desc;
  grpc::Status st = maps->DescribeMap(Ctx().get(), d, &desc);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_NE(st.error_message().find("failed to load"), std::string::npos);
  v1::CreateMapResponse created;
  EXPECT_EQ(maps->CreateMap(Ctx().get(), TestScene::NewMap("broken"), &created)
                .error_code(),
            grpc::StatusCode::ALREADY_EXISTS);
  v1::DeleteMapRequest del;
  del.set_map_id("broken");
  v1::DeleteMapResponse deleted;
  st = maps->DeleteMap(Ctx().get(), del, &deleted);
  EXPECT_TRUE(st.ok()) << st.error_message();
  EXPECT_EQ(*Health(server.channel(), "topomap.v1.MapLoading"),
            HealthCheckResponse::SERVING);
  list.Clear();
  ASSERT_TRUE(maps->ListMaps(Ctx().get(), v1::ListMapsRequest(), &list).ok());
  EXPECT_EQ(list.unavailable_maps_size(), 0);
  EXPECT_EQ(server.Stop(), 0);
}

// Item 5: an 8 MB map id in a refused call wrote 8 MB to the log, a vehicle
// id with a newline forged a log line, and 1 MB ids were accepted.
TEST(IdTest, IdsAreBoundedAndLoggedEscaped) {
  TempDir dir;
  const std::string tokens = dir.path() + "/tokens.txt";
  {
    std::ofstream out(tokens);
    out << "writer-token write\n";
  }
  auto s = ServerProcess::Start(dir.path(), {"--tokens", tokens});
  ASSERT_TRUE(s.ok()) << s.status();
  ServerProcess& server = **s;
  auto maps = v1::MapService::NewStub(server.channel());
  auto mapping = v1::MappingService::NewStub(server.channel());
  const size_t log_before = server.Log().size();

  // Without a token: refused, and the log line stays short.
  v1::DescribeMapRequest d;
  d.set_map_id(std::string(8 << 20, 'm'));
  v1::MapDescription desc;
  EXPECT_EQ(maps->DescribeMap(Ctx().get(), d, &desc).error_code(),
            grpc::StatusCode::UNAUTHENTICATED);
  // With one: INVALID_ARGUMENT, saying the bound.
  grpc::Status st = maps->DescribeMap(Ctx("writer-token").get(), d, &desc);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(st.error_message().find("at most 128"), std::string::npos)
      << st.error_message();

  v1::CreateMapResponse created;
  EXPECT_EQ(
      maps->CreateMap(Ctx("writer-token").get(),
                      TestScene::NewMap(std::string(1 << 20, 'x')), &created)
          .error_code(),
      grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_EQ(maps->CreateMap(Ctx("writer-token").get(),
                            TestScene::NewMap(std::string(129, 'x')), &created)
                .error_code(),
            grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_EQ(maps->CreateMap(Ctx("writer-token").get(),
                            TestScene::NewMap("bad id"), &created)
                .error_code(),
            grpc::StatusCode::INVALID_ARGUMENT);
  v1::CreateMapRequest bad_sensor = TestScene::NewMap("reef2");
  bad_sensor.mutable_sensors(0)->set_sensor_id("cam\x01");
  EXPECT_EQ(maps->CreateMap(Ctx("writer-token").get(), bad_sensor, &created)
                .error_code(),
            grpc::StatusCode::INVALID_ARGUMENT);
  st = maps->CreateMap(Ctx("writer-token").get(),
                       TestScene::NewMap(std::string(128, 'r')), &created);
  EXPECT_TRUE(st.ok()) << st.error_message();

  // A vehicle id that would forge a log line, with and without a token.
  const std::string forged =
      "auv\n[2026-01-01 00:00:00.000] [topomapd] [info] FORGED LINE";
  std::mt19937 rng(1);
  v1::IngestFrameRequest frame = TestScene::SonarFrame(
      std::string(128, 'r'), forged, 0, Pose2d{1, 1, 0}, rng);
  v1::IngestFrameResponse r;
  EXPECT_EQ(mapping->IngestFrame(Ctx().get(), frame, &r).error_code(),
            grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_EQ(
      mapping->IngestFrame(Ctx("writer-token").get(), frame, &r).error_code(),
      grpc::StatusCode::INVALID_ARGUMENT);

  const std::string log = server.Log();
  EXPECT_LT(log.size() - log_before, 8000u) << "the log was flooded";
  EXPECT_EQ(log.find("\n[2026-01-01"), std::string::npos) << "a forged line";
  EXPECT_NE(log.find("auv\\x0a[2026-01-01"), std::string::npos) << log;
  EXPECT_EQ(server.Stop(), 0);
}

// Item 10: with gRPC's default SO_REUSEPORT a second topomapd bound the
// same port and took part of the traffic.
TEST(PortTest, ASecondServerOnTheSamePortFailsToStart) {
  auto first = ServerProcess::Start();
  ASSERT_TRUE(first.ok()) << first.status();
  TempDir dir;
  const ExitResult second =
      RunTopomapd({"--listen", "127.0.0.1:" + std::to_string((*first)->port()),
                   "--db", dir.path() + "/second.db"},
                  20.0);
  EXPECT_NE(second.code, 0) << second.output;
  EXPECT_NE(second.code, -1) << "still running: " << second.output;
  EXPECT_NE(second.output.find("cannot listen on 127.0.0.1:"),
            std::string::npos)
      << second.output;
  EXPECT_NE(second.output.find("in use"), std::string::npos) << second.output;
  EXPECT_EQ(*CheckHealth((*first)->channel()), HealthCheckResponse::SERVING);
  EXPECT_EQ((*first)->Stop(), 0);
}

// Item 7: BackupMap wrote any path the process could write (absolute,
// "..", NUL-truncated), mode 0644. Now: only plain names in --backup-dir,
// mode 0600, never replacing a file.
TEST(BackupTest, BackupsGoOnlyIntoTheBackupFolder) {
  TempDir dir;
  const std::string backups = dir.path() + "/backups";
  ASSERT_TRUE(std::filesystem::create_directory(backups));
  auto s = ServerProcess::Start(dir.path(), {"--backup-dir", backups});
  ASSERT_TRUE(s.ok()) << s.status();
  MakeMap(**s, "reef");
  auto backup = v1::BackupService::NewStub((*s)->channel());
  v1::BackupMapRequest b;
  b.set_map_id("reef");
  b.set_name("reef.db");
  v1::BackupMapResponse written;
  grpc::Status st = backup->BackupMap(Ctx().get(), b, &written);
  ASSERT_TRUE(st.ok()) << st.error_message();
  struct stat info;
  ASSERT_EQ(stat((backups + "/reef.db").c_str(), &info), 0);
  EXPECT_EQ(info.st_mode & 0777, 0600);
  EXPECT_EQ(written.bytes(), info.st_size);
  EXPECT_EQ(backup->BackupMap(Ctx().get(), b, &written).error_code(),
            grpc::StatusCode::ALREADY_EXISTS);
  for (const std::string& name :
       {std::string("../escaped.db"), dir.path() + "/escaped.db",
        std::string("sub/x.db"), std::string("a\0b.db", 6),
        std::string(".hidden"), std::string(".."), std::string(""),
        std::string("sp ace.db")}) {
    b.set_name(name);
    EXPECT_EQ(backup->BackupMap(Ctx().get(), b, &written).error_code(),
              grpc::StatusCode::INVALID_ARGUMENT)
        << name;
  }
  EXPECT_FALSE(std::filesystem::exists(dir.path() + "/escaped.db"));
  EXPECT_FALSE(std::filesystem::exists(dir.path() + "/a"));
  // Only the one backup, no temporary folder left behind.
  int files = 0;
  for (const auto& e : std::filesystem::directory_iterator(backups)) {
    EXPECT_EQ(e.path().filename(), "reef.db");
    ++files;
  }
  EXPECT_EQ(files, 1);
  EXPECT_EQ((*s)->Stop(), 0);
}

// Item 8: CreateMap with 10,000 sensors took 22-87 s (a synced transaction
// per sensor) and a kill -9 left a part of them. Now: at most 32 sensors,
// one transaction.
TEST(CreateMapTest, SensorsAreBoundedAndStoredAtOnce) {
  TempDir dir;
  {
    auto s = ServerProcess::Start(dir.path());
    ASSERT_TRUE(s.ok()) << s.status();
    auto maps = v1::MapService::NewStub((*s)->channel());
    v1::CreateMapRequest many = TestScene::NewMap("many");
    for (int i = many.sensors_size(); i < 10000; ++i) {
      v1::SensorSpec* x = many.add_sensors();
      *x = many.sensors(1);
      x->set_sensor_id("s" + std::to_string(i));
    }
    v1::CreateMapResponse created;
    grpc::Status st = maps->CreateMap(Ctx().get(), many, &created);
    EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_NE(st.error_message().find("at most 32"), std::string::npos)
        << st.error_message();
    many.mutable_sensors()->DeleteSubrange(32, many.sensors_size() - 32);
    st = maps->CreateMap(Ctx().get(), many, &created);
    ASSERT_TRUE(st.ok()) << st.error_message();
    EXPECT_EQ(created.map().sensors_size(), 32);
    v1::AddSensorRequest add;
    add.set_map_id("many");
    *add.mutable_sensor() = many.sensors(1);
    add.mutable_sensor()->set_sensor_id("one-more");
    v1::AddSensorResponse added;
    EXPECT_EQ(maps->AddSensor(Ctx().get(), add, &added).error_code(),
              grpc::StatusCode::RESOURCE_EXHAUSTED);
    // Killed right after: the map is there whole.
    kill((*s)->pid(), SIGKILL);
  }
  auto s = ServerProcess::Start(dir.path());
  ASSERT_TRUE(s.ok()) << s.status();
  auto maps = v1::MapService::NewStub((*s)->channel());
  v1::DescribeMapRequest d;
  d.set_map_id("many");
  v1::MapDescription desc;
  ASSERT_TRUE(maps->DescribeMap(Ctx().get(), d, &desc).ok());
  EXPECT_EQ(desc.sensors_size(), 32);
}

// Item 1: 63 IngestStreams without a token that send nothing held all 64
// rpc threads (the token was checked per frame, after the first read), and
// 100 WatchMap streams with a read token did the same: health and valid
// calls got "Server Threadpool Exhausted".
TEST(StreamLimitTest, TokenlessAndExcessStreamsCannotStarveTheServer) {
  TempDir dir;
  const std::string tokens = dir.path() + "/tokens.txt";
  {
    std::ofstream out(tokens);
    out << "w write\nr read\n";
  }
  auto s = ServerProcess::Start(dir.path(), {"--tokens", tokens});
  ASSERT_TRUE(s.ok()) << s.status();
  ServerProcess& server = **s;
  {
    auto maps = v1::MapService::NewStub(server.channel());
    v1::CreateMapResponse created;
    ASSERT_TRUE(
        maps->CreateMap(Ctx("w").get(), TestScene::NewMap("reef"), &created)
            .ok());
  }
  auto probe_channel = server.NewChannel();
  auto maps = v1::MapService::NewStub(probe_channel);
  auto answers = [&] {
    EXPECT_EQ(*CheckHealth(probe_channel), HealthCheckResponse::SERVING);
    v1::ListMapsResponse list;
    grpc::Status st = maps->ListMaps(Ctx("r").get(), {}, &list);
    EXPECT_TRUE(st.ok()) << st.error_message();
  };

  // Tokenless ingest streams end at once, before any frame.
  auto mapping = v1::MappingService::NewStub(server.NewChannel());
  std::vector<std::unique_ptr<grpc::ClientContext>> contexts;
  std::vector<std::unique_ptr<
      grpc::ClientReaderWriter<v1::IngestFrameRequest, v1::IngestAck>>>
      ingests;
  for (int i = 0; i < 63; ++i) {
    contexts.push_back(Ctx());
    ingests.push_back(mapping->IngestStream(contexts.back().get()));
  }
  answers();
  for (auto& stream : ingests) {
    EXPECT_EQ(stream->Finish().error_code(), grpc::StatusCode::UNAUTHENTICATED);
  }

  // Read-token watchers: 16 from one address, the rest refused at once.
  auto inspect = v1::InspectionService::NewStub(server.NewChannel());
  std::vector<std::unique_ptr<grpc::ClientContext>> watch_contexts;
  std::vector<std::unique_ptr<grpc::ClientReader<v1::MapChange>>> watches;
  v1::WatchMapRequest w;
  w.set_map_id("reef");
  // The accepted ones end at their deadline; a cancel would hide the
  // refused ones' status.
  const auto deadline =
      std::chrono::system_clock::now() + std::chrono::seconds(4);
  for (int i = 0; i < 100; ++i) {
    watch_contexts.push_back(Ctx("r"));
    watch_contexts.back()->set_deadline(deadline);
    watches.push_back(inspect->WatchMap(watch_contexts.back().get(), w));
  }
  answers();
  // Each read on its own thread: a status not picked up before the
  // deadline would read as DEADLINE_EXCEEDED.
  std::vector<grpc::Status> ends(watches.size());
  std::vector<std::thread> readers;
  for (size_t i = 0; i < watches.size(); ++i) {
    readers.emplace_back([&, i] {
      v1::MapChange change;
      while (watches[i]->Read(&change)) {
      }
      ends[i] = watches[i]->Finish();
    });
  }
  for (std::thread& t : readers) t.join();
  int refused = 0, cancelled = 0;
  for (const grpc::Status& st : ends) {
    if (st.error_code() == grpc::StatusCode::RESOURCE_EXHAUSTED) {
      ++refused;
      EXPECT_NE(st.error_message().find("--max-streams-per-peer"),
                std::string::npos)
          << st.error_message();
    } else if (st.error_code() == grpc::StatusCode::DEADLINE_EXCEEDED) {
      ++cancelled;
    }
  }
  EXPECT_EQ(refused, 84);
  EXPECT_EQ(cancelled, 16);
  answers();
  EXPECT_EQ(server.Stop(), 0);
}

// Item 1: a stream that opens and sends nothing is closed after
// --stream-idle-seconds.
TEST(StreamLimitTest, IdleIngestStreamsAreClosed) {
  auto s = ServerProcess::Start("", {"--stream-idle-seconds", "1"});
  ASSERT_TRUE(s.ok()) << s.status();
  auto mapping = v1::MappingService::NewStub((*s)->channel());
  const auto start = std::chrono::steady_clock::now();
  auto ctx = Ctx();
  auto stream = mapping->IngestStream(ctx.get());
  v1::IngestAck ack;
  EXPECT_FALSE(stream->Read(&ack));
  EXPECT_EQ(stream->Finish().error_code(), grpc::StatusCode::CANCELLED);
  const double waited =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
          .count();
  EXPECT_GE(waited, 0.9);
  EXPECT_LT(waited, 10.0);
  // The reaper logs just after it cancelled: wait for the line.
  for (int i = 0;
       i < 50 && (*s)->Log().find("idle for 1 s") == std::string::npos; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  EXPECT_NE((*s)->Log().find("idle for 1 s"), std::string::npos) << (*s)->Log();
  EXPECT_EQ((*s)->Stop(), 0);
}

}  // namespace
}  // namespace topomap::tests
