// storage_crash_child DB_PATH|POSTGRES_URI FIRST_SEQUENCE
//
// Opens the store (SqliteStore on a path, PostgresStore on a
// postgresql:// URI) (creating map "m" with sensor "cam" if needed) and commits
// frames FIRST_SEQUENCE, FIRST_SEQUENCE + 1, ... forever, printing
// "ACK <seq>" and flushing after each CommitFrame that returned OK (or
// AlreadyExists: that frame is durable from an earlier run). Every 16th
// frame it also writes the next small checkpoint through it
// (storage::testing::CrashCheckpoint: a delta over the stored one, every
// 4th a full one), so kills land inside both kinds of checkpoint too. The
// parent (crash_safety_test) SIGKILLs it at random.
#include <cstdio>
#include <cstdlib>
#include <string>

#include "absl/strings/match.h"
#include "storage/postgres_store.h"
#include "storage/sqlite_store.h"
#include "storage/test_frames.h"

namespace {

int Fail(const char* what, const absl::Status& status) {
  std::fprintf(stderr, "%s: %s\n", what, status.ToString().c_str());
  return 2;
}

}  // namespace

int main(int argc, char** argv) {
  using namespace topomap;
  if (argc != 3) {
    std::fprintf(stderr, "usage: %s DB_PATH FIRST_SEQUENCE\n", argv[0]);
    return 1;
  }
  absl::StatusOr<std::unique_ptr<engine::MapStore>> store;
  if (absl::StartsWith(argv[1], "postgresql://")) {
    store = storage::PostgresStore::Open({.uri = argv[1]});
  } else {
    storage::StoreOptions options;
    options.path = argv[1];
    store = storage::SqliteStore::Open(options);
  }
  if (!store.ok()) return Fail("open", store.status());
  const MapId map("m");
  absl::Status status = (*store)->CreateMap(map, {});
  if (!status.ok() && !absl::IsAlreadyExists(status)) {
    return Fail("create", status);
  }
  status = (*store)->AddSensor(
      map, engine::SensorConfig::Descriptors(SensorId("cam"), 128, 1.0));
  if (!status.ok() && !absl::IsAlreadyExists(status)) {
    return Fail("sensor", status);
  }
  const VehicleId vehicle("auv");
  // The stored checkpoint's number (storage::testing::CrashCheckpoint).
  absl::StatusOr<engine::StoredMap> stored = (*store)->LoadMap(map);
  if (!stored.ok()) return Fail("load", stored.status());
  int64_t checkpoint = stored->checkpoint ? stored->checkpoint->frames : 0;
  for (int64_t seq = std::atoll(argv[2]);; ++seq) {
    storage::testing::TestFrame t =
        storage::testing::MakeFrame(map, vehicle, seq, 100);
    absl::StatusOr<int64_t> log_id =
        (*store)->CommitFrame(map, t.frame, t.perceptions, t.result);
    if (!log_id.ok() && !absl::IsAlreadyExists(log_id.status())) {
      return Fail("commit", log_id.status());
    }
    std::printf("ACK %lld\n", static_cast<long long>(seq));
    std::fflush(stdout);
    if (log_id.ok() && seq % 16 == 15) {
      // The next checkpoint after the stored one: a delta over it, or the
      // whole map for the first and every 4th.
      const int64_t next = checkpoint + 1;
      status =
          checkpoint == 0 || next % 4 == 0
              ? (*store)->WriteCheckpoint(
                    storage::testing::CrashCheckpoint(map, next), *log_id)
              : (*store)->WriteCheckpointDelta(
                    storage::testing::CrashCheckpointDelta(map, next), *log_id);
      if (!status.ok()) return Fail("checkpoint", status);
      checkpoint = next;
    }
  }
}
