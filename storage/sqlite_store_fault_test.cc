// Failures are statuses, never crashes: a locked database, a read-only one,
// a full disk.
#include <gtest/gtest.h>
#include <sys/mount.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <fstream>

#include "storage/sqlite_db.h"
#include "storage/sqlite_store.h"
#include "storage/test_dir.h"
#include "storage/test_frames.h"

namespace topomap::storage {
namespace {

using testing::MakeFrame;
using testing::TempDir;
using testing::TestFrame;

const MapId kMap("m");

absl::Status Commit(SqliteStore& store, int64_t seq, int rows = 50) {
  TestFrame f = MakeFrame(kMap, VehicleId("v"), seq, rows);
  return store.CommitFrame(kMap, f.frame, f.perceptions, f.result).status();
}

TEST(SqliteStoreFaultTest, LockedDatabaseIsUnavailableAfterTheTimeout) {
  TempDir dir;
  StoreOptions options;
  options.path = dir.File("s.db");
  options.busy_timeout_ms = 100;
  auto store = SqliteStore::Open(options);
  ASSERT_TRUE(store.ok()) << store.status();
  ASSERT_TRUE((*store)->CreateMap(kMap, {}).ok());
  ASSERT_TRUE(Commit(**store, 0).ok());

  absl::StatusOr<Database> other = Database::Open(options.path, {});
  ASSERT_TRUE(other.ok());
  ASSERT_TRUE(other->Exec("BEGIN EXCLUSIVE").ok());
  const absl::Status busy = Commit(**store, 1);
  EXPECT_TRUE(absl::IsUnavailable(busy)) << busy;
  EXPECT_TRUE(absl::IsUnavailable((*store)->CreateMap(MapId("x"), {})));
  // WAL readers are not blocked by a writer.
  EXPECT_TRUE((*store)->LoadMap(kMap).ok());
  ASSERT_TRUE(other->Exec("COMMIT").ok());
  EXPECT_TRUE(Commit(**store, 1).ok());
  EXPECT_EQ((*store)->LoadMap(kMap)->replay.size(), 2u);
}

TEST(SqliteStoreFaultTest, ReadOnlyRefusesWritesButReads) {
  TempDir dir;
  StoreOptions options;
  options.path = dir.File("s.db");
  {
    auto store = SqliteStore::Open(options);
    ASSERT_TRUE(store.ok());
    ASSERT_TRUE((*store)->CreateMap(kMap, {}).ok());
    ASSERT_TRUE(Commit(**store, 0).ok());
  }
  StoreOptions ro = options;
  ro.read_only = true;
  StoreOptions uri = options;
  uri.path = absl::StrCat("file:", options.path, "?mode=ro");
  for (const StoreOptions& o : {ro, uri}) {
    SCOPED_TRACE(o.path);
    auto store = SqliteStore::Open(o);
    ASSERT_TRUE(store.ok()) << store.status();
    EXPECT_TRUE(absl::IsFailedPrecondition(Commit(**store, 1)));
    EXPECT_TRUE(
        absl::IsFailedPrecondition((*store)->CreateMap(MapId("x"), {})));
    EXPECT_TRUE(absl::IsFailedPrecondition((*store)->DeleteMap(kMap)));
    EXPECT_TRUE(absl::IsFailedPrecondition((*store)->AddSensor(
        kMap, engine::SensorConfig::Descriptors(SensorId("s"), 3, 1))));
    absl::StatusOr<engine::StoredMap> m = (*store)->LoadMap(kMap);
    ASSERT_TRUE(m.ok()) << m.status();
    EXPECT_EQ(m->replay.size(), 1u);
    EXPECT_EQ(*(*store)->ListMaps(), std::vector<MapId>{kMap});
    EXPECT_TRUE(
        (*store)->Backup(dir.File(absl::StrCat("b", o.read_only, ".db"))).ok());
  }
  // A read-only open of a missing file does not create it.
  StoreOptions missing = ro;
  missing.path = dir.File("missing.db");
  EXPECT_FALSE(SqliteStore::Open(missing).ok());
  EXPECT_FALSE(std::filesystem::exists(missing.path));
}

// The database deleted under a running store (issue 14 item 3): SQLite
// would go on committing into the unlinked file, and a restart would lose
// all of it. Every write is refused instead; reads keep working.
TEST(SqliteStoreFaultTest, WritesAreRefusedOnceTheFileIsGone) {
  TempDir dir;
  StoreOptions options;
  options.path = dir.File("s.db");
  auto store = SqliteStore::Open(options);
  ASSERT_TRUE(store.ok()) << store.status();
  ASSERT_TRUE((*store)->CreateMap(kMap, {}).ok());
  ASSERT_TRUE(Commit(**store, 0).ok());
  EXPECT_TRUE((*store)->CheckFiles().ok());
  for (const char* suffix : {"", "-wal", "-shm"}) {
    ASSERT_TRUE(std::filesystem::remove(options.path + suffix)) << suffix;
  }
  const absl::Status gone = (*store)->CheckFiles();
  EXPECT_TRUE(absl::IsUnavailable(gone)) << gone;
  const absl::Status commit = Commit(**store, 1);
  EXPECT_TRUE(absl::IsUnavailable(commit)) << commit;
  EXPECT_NE(commit.message().find("removed or moved away"), std::string::npos)
      << commit;
  EXPECT_TRUE(absl::IsUnavailable((*store)->CreateMap(MapId("x"), {})));
  EXPECT_TRUE(absl::IsUnavailable((*store)->DeleteMap(kMap)));
  EXPECT_TRUE(absl::IsUnavailable((*store)->Backup(dir.File("b.db"))));
  EXPECT_TRUE(absl::IsUnavailable((*store)->BackupMap(kMap, dir.File("c.db"))));
  EXPECT_FALSE(std::filesystem::exists(dir.File("b.db")));
  // The refused commit rolled back: the open file still has one frame.
  absl::StatusOr<engine::StoredMap> m = (*store)->LoadMap(kMap);
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(m->replay.size(), 1u);
  EXPECT_EQ(*(*store)->ListMaps(), std::vector<MapId>{kMap});
}

// A read-only mount (what stops root too; issue 14 item 11). At open the
// store falls back to read-only and serves reads; a folder that becomes
// read-only under an open store (a read-only bind mount, which leaves the
// open files writable) stops its writes until it is writable again, as
// health says. Needs root (CI runs tests as root).
TEST(SqliteStoreFaultTest, AReadOnlyMountIsReadOnlyForWritesToo) {
  if (geteuid() != 0) GTEST_SKIP() << "needs root to mount a tmpfs";
  TempDir dir;
  const std::string mnt = dir.File("mnt");
  std::filesystem::create_directory(mnt);
  if (mount("tmpfs", mnt.c_str(), "tmpfs", 0, "size=4m") != 0) {
    GTEST_SKIP() << "cannot mount a tmpfs: " << std::strerror(errno);
  }
  struct Unmount {
    std::string path;
    ~Unmount() {
      while (umount2(path.c_str(), MNT_DETACH) == 0) {
      }
    }
  } unmount{mnt};
  StoreOptions options;
  options.path = mnt + "/s.db";
  {
    auto store = SqliteStore::Open(options);
    ASSERT_TRUE(store.ok()) << store.status();
    ASSERT_TRUE((*store)->CreateMap(kMap, {}).ok());
    ASSERT_TRUE(Commit(**store, 0).ok());
    ASSERT_EQ(mount(mnt.c_str(), mnt.c_str(), nullptr, MS_BIND, nullptr), 0)
        << std::strerror(errno);
    ASSERT_EQ(mount(nullptr, mnt.c_str(), nullptr,
                    MS_REMOUNT | MS_BIND | MS_RDONLY, nullptr),
              0)
        << std::strerror(errno);
    const absl::Status refused = Commit(**store, 1);
    EXPECT_TRUE(absl::IsUnavailable(refused)) << refused;
    EXPECT_NE(refused.message().find("cannot be written now"),
              std::string::npos)
        << refused;
    EXPECT_TRUE(absl::IsUnavailable((*store)->CheckFiles()));
    EXPECT_EQ((*store)->LoadMap(kMap)->replay.size(), 1u);
    ASSERT_EQ(umount2(mnt.c_str(), 0), 0) << std::strerror(errno);
    EXPECT_TRUE((*store)->CheckFiles().ok());
    EXPECT_TRUE(Commit(**store, 1).ok());
  }
  // Closed cleanly (no -wal left), then the whole mount read-only.
  ASSERT_EQ(
      mount(nullptr, mnt.c_str(), nullptr, MS_REMOUNT | MS_RDONLY, nullptr), 0)
      << std::strerror(errno);
  auto store = SqliteStore::Open(options);
  ASSERT_TRUE(store.ok()) << store.status();
  absl::StatusOr<engine::StoredMap> m = (*store)->LoadMap(kMap);
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(m->replay.size(), 2u);
  const absl::Status write = Commit(**store, 2);
  EXPECT_TRUE(absl::IsFailedPrecondition(write)) << write;
  EXPECT_NE(write.message().find("read-only"), std::string::npos) << write;
  EXPECT_TRUE((*store)->Backup(dir.File("b.db")).ok());
}

// Fills a 1 MiB tmpfs. Needs root (CI runs tests as root).
TEST(SqliteStoreFaultTest, FullDiskIsResourceExhaustedAndTheDatabaseSurvives) {
  if (geteuid() != 0) GTEST_SKIP() << "needs root to mount a tmpfs";
  TempDir dir;
  const std::string mnt = dir.File("mnt");
  std::filesystem::create_directory(mnt);
  if (mount("tmpfs", mnt.c_str(), "tmpfs", 0, "size=1m") != 0) {
    GTEST_SKIP() << "cannot mount a tmpfs: " << std::strerror(errno);
  }
  struct Unmount {
    std::string path;
    ~Unmount() { umount2(path.c_str(), MNT_DETACH); }
  } unmount{mnt};

  StoreOptions options;
  options.path = mnt + "/s.db";
  int committed = 0;
  {
    auto store = SqliteStore::Open(options);
    ASSERT_TRUE(store.ok()) << store.status();
    ASSERT_TRUE((*store)->CreateMap(kMap, {}).ok());
    for (; committed < 3; ++committed) {
      ASSERT_TRUE(Commit(**store, committed).ok());
    }
    // Take what is left with a filler file.
    {
      std::FILE* filler = std::fopen((mnt + "/filler").c_str(), "wb");
      ASSERT_NE(filler, nullptr);
      const std::string block(4096, 'f');
      while (std::fwrite(block.data(), 1, block.size(), filler) ==
                 block.size() &&
             std::fflush(filler) == 0) {
      }
      std::fclose(filler);
    }
    absl::Status full;
    for (int i = 0; i < 20 && full.ok(); ++i) {
      full = Commit(**store, committed, 500);
      if (full.ok()) ++committed;
    }
    EXPECT_TRUE(absl::IsResourceExhausted(full)) << full;
    // Reads still work on the same connection.
    absl::StatusOr<engine::StoredMap> m = (*store)->LoadMap(kMap);
    ASSERT_TRUE(m.ok()) << m.status();
    EXPECT_EQ(m->replay.size(), static_cast<size_t>(committed));
    std::filesystem::remove(mnt + "/filler");
    // With space again, the same store writes again.
    EXPECT_TRUE(Commit(**store, committed).ok());
    ++committed;
  }
  absl::StatusOr<Database> db = Database::Open(options.path, {});
  ASSERT_TRUE(db.ok());
  EXPECT_EQ(*db->QueryTexts("PRAGMA integrity_check"),
            std::vector<std::string>{"ok"});
  EXPECT_EQ(*db->QueryInt("SELECT count(*) FROM frames"), committed);
}

}  // namespace
}  // namespace topomap::storage
