#include "server/observed_store.h"

#include <gtest/gtest.h>

#include <deque>

namespace topomap::server {
namespace {

// Answers each write with the next scripted status (OK once they run out)
// and counts the calls, so the tests see what reached the real store.
class ScriptedStore final : public engine::MapStore {
 public:
  explicit ScriptedStore(std::deque<absl::Status> script)
      : script_(std::move(script)) {}
  absl::Status CreateMap(const MapId&, const engine::MapOptions&) override {
    return Next();
  }
  absl::Status AddSensor(const MapId&, const engine::SensorConfig&) override {
    return Next();
  }
  absl::Status CreateMapWithSensors(
      const MapId&, const engine::MapOptions&,
      const std::vector<engine::SensorConfig>&) override {
    return Next();
  }
  absl::Status DeleteMap(const MapId&) override { return Next(); }
  absl::StatusOr<int64_t> CommitFrame(const MapId&, const engine::FrameInput&,
                                      const std::vector<engine::Perception>&,
                                      const engine::IngestResult&) override {
    absl::Status s = Next();
    if (!s.ok()) return s;
    return ++log_id_;
  }
  absl::Status WriteCheckpoint(const engine::MapSnapshot&, int64_t) override {
    return Next();
  }
  absl::Status WriteCheckpointDelta(const engine::MapDelta&, int64_t) override {
    return Next();
  }
  absl::StatusOr<std::vector<MapId>> ListMaps() override {
    return std::vector<MapId>{MapId("reef")};
  }
  absl::StatusOr<engine::StoredMap> LoadMap(const MapId& id) override {
    return absl::NotFoundError("no map");
  }

 private:
  absl::Status Next() {
    if (script_.empty()) return absl::OkStatus();
    absl::Status s = script_.front();
    script_.pop_front();
    return s;
  }
  std::deque<absl::Status> script_;
  int64_t log_id_ = 0;
};

absl::StatusOr<int64_t> Commit(ObservedStore& store) {
  return store.CommitFrame(MapId("reef"), engine::FrameInput{}, {},
                           engine::IngestResult{});
}

TEST(ObservedStoreTest, AnIoErrorIsRememberedUntilAWriteSucceeds) {
  ObservedStore store(std::make_unique<ScriptedStore>(std::deque<absl::Status>{
      absl::OkStatus(),
      absl::InternalError("commit frame: disk I/O error (sqlite 778)")}));
  int changes = 0;
  store.set_on_change([&] { ++changes; });
  ASSERT_TRUE(Commit(store).ok());
  EXPECT_TRUE(store.last_write_failure().ok());

  absl::StatusOr<int64_t> failed = Commit(store);
  // INTERNAL would tell the client not to retry; this is retryable.
  EXPECT_EQ(failed.status().code(), absl::StatusCode::kUnavailable);
  EXPECT_NE(failed.status().message().find("disk I/O error"),
            std::string::npos);
  // The commit may have reached the disk before the error: the client is
  // told so, and to resend (storage/fsync_fault_test.cc shows it happen).
  EXPECT_NE(failed.status().message().find("may or may not have been stored"),
            std::string::npos)
      << failed.status();
  EXPECT_EQ(failed.status().message().find("nothing of this call"),
            std::string::npos)
      << failed.status();
  EXPECT_EQ(store.last_write_failure().code(), absl::StatusCode::kUnavailable);
  EXPECT_EQ(changes, 1);

  // Reads neither fail nor heal.
  EXPECT_TRUE(store.ListMaps().ok());
  EXPECT_FALSE(store.last_write_failure().ok());

  absl::StatusOr<int64_t> next = Commit(store);
  ASSERT_TRUE(next.ok());
  EXPECT_EQ(*next, 2);
  EXPECT_TRUE(store.last_write_failure().ok());
  EXPECT_EQ(changes, 2);
}

TEST(ObservedStoreTest, ADiskFullKeepsItsCode) {
  ObservedStore store(std::make_unique<ScriptedStore>(std::deque<absl::Status>{
      absl::ResourceExhaustedError("database or disk is full")}));
  absl::Status s = store.WriteCheckpoint(engine::MapSnapshot{}, 1);
  EXPECT_EQ(s.code(), absl::StatusCode::kResourceExhausted);
  // SQLite rolled the transaction back: nothing reached the database.
  EXPECT_NE(s.message().find("nothing of this call was stored"),
            std::string::npos)
      << s;
  EXPECT_EQ(store.last_write_failure().code(),
            absl::StatusCode::kResourceExhausted);
}

TEST(ObservedStoreTest, RequestErrorsAreNotDatabaseFailures) {
  ObservedStore store(std::make_unique<ScriptedStore>(
      std::deque<absl::Status>{absl::UnavailableError("database is locked"),
                               absl::AlreadyExistsError("map reef exists"),
                               absl::NotFoundError("no map nowhere")}));
  int changes = 0;
  store.set_on_change([&] { ++changes; });
  EXPECT_EQ(store.CreateMap(MapId("a"), {}).code(),
            absl::StatusCode::kUnavailable);
  // Passed through unchanged, and the earlier failure stays: they say
  // nothing about whether the database can be written.
  absl::Status exists = store.CreateMap(MapId("reef"), {});
  EXPECT_EQ(exists.code(), absl::StatusCode::kAlreadyExists);
  EXPECT_EQ(exists.message(), "map reef exists");
  EXPECT_EQ(store.DeleteMap(MapId("nowhere")).code(),
            absl::StatusCode::kNotFound);
  EXPECT_EQ(store.last_write_failure().code(), absl::StatusCode::kUnavailable);
  EXPECT_EQ(changes, 1);
  EXPECT_TRUE(store.AddSensor(MapId("reef"), {}).ok());
  EXPECT_TRUE(store.last_write_failure().ok());
  EXPECT_EQ(changes, 2);
}

}  // namespace
}  // namespace topomap::server
