// An fsync that fails at a frame's commit (EIO from fdatasync, as a failing
// disk or a full thin-provisioned volume gives): what is on disk then?
// A SQLite VFS that wraps the default one and fails the WAL's sync on
// demand stands in for the disk. The answer (issue 14 item 11): the
// commit's pages were written to the WAL before the sync failed, so the
// frame can be there after a restart although the call failed. Callers
// must therefore be told "may or may not have been stored", never
// "nothing was stored" (server/observed_store.cc).
#include <gtest/gtest.h>
#include <sqlite3.h>

#include <atomic>
#include <cstring>

#include "storage/sqlite_store.h"
#include "storage/test_dir.h"
#include "storage/test_frames.h"

namespace topomap::storage {
namespace {

using testing::MakeFrame;
using testing::TempDir;
using testing::TestFrame;

std::atomic<bool> fail_wal_sync{false};
std::atomic<int> failed_syncs{0};

// A file of the "faulty" VFS: our header, then the real file.
struct FaultyFile {
  sqlite3_file base;
  bool is_wal;
  sqlite3_file* real() { return reinterpret_cast<sqlite3_file*>(this + 1); }
};

FaultyFile* F(sqlite3_file* f) { return reinterpret_cast<FaultyFile*>(f); }
sqlite3_file* R(sqlite3_file* f) { return F(f)->real(); }

int Close(sqlite3_file* f) { return R(f)->pMethods->xClose(R(f)); }
int Read(sqlite3_file* f, void* b, int n, sqlite3_int64 o) {
  return R(f)->pMethods->xRead(R(f), b, n, o);
}
int Write(sqlite3_file* f, const void* b, int n, sqlite3_int64 o) {
  return R(f)->pMethods->xWrite(R(f), b, n, o);
}
int Truncate(sqlite3_file* f, sqlite3_int64 n) {
  return R(f)->pMethods->xTruncate(R(f), n);
}
int Sync(sqlite3_file* f, int flags) {
  if (F(f)->is_wal && fail_wal_sync) {
    ++failed_syncs;
    return SQLITE_IOERR_FSYNC;
  }
  return R(f)->pMethods->xSync(R(f), flags);
}
int FileSize(sqlite3_file* f, sqlite3_int64* n) {
  return R(f)->pMethods->xFileSize(R(f), n);
}
int Lock(sqlite3_file* f, int l) { return R(f)->pMethods->xLock(R(f), l); }
int Unlock(sqlite3_file* f, int l) { return R(f)->pMethods->xUnlock(R(f), l); }
int CheckReservedLock(sqlite3_file* f, int* out) {
  return R(f)->pMethods->xCheckReservedLock(R(f), out);
}
int FileControl(sqlite3_file* f, int op, void* arg) {
  return R(f)->pMethods->xFileControl(R(f), op, arg);
}
int SectorSize(sqlite3_file* f) { return R(f)->pMethods->xSectorSize(R(f)); }
int DeviceCharacteristics(sqlite3_file* f) {
  return R(f)->pMethods->xDeviceCharacteristics(R(f));
}
int ShmMap(sqlite3_file* f, int pg, int sz, int extend, void volatile** p) {
  return R(f)->pMethods->xShmMap(R(f), pg, sz, extend, p);
}
int ShmLock(sqlite3_file* f, int offset, int n, int flags) {
  return R(f)->pMethods->xShmLock(R(f), offset, n, flags);
}
void ShmBarrier(sqlite3_file* f) { R(f)->pMethods->xShmBarrier(R(f)); }
int ShmUnmap(sqlite3_file* f, int del) {
  return R(f)->pMethods->xShmUnmap(R(f), del);
}
int Fetch(sqlite3_file* f, sqlite3_int64 o, int n, void** p) {
  return R(f)->pMethods->xFetch(R(f), o, n, p);
}
int Unfetch(sqlite3_file* f, sqlite3_int64 o, void* p) {
  return R(f)->pMethods->xUnfetch(R(f), o, p);
}

// In sqlite3_io_methods' order (version 3: with shared memory and mmap).
const sqlite3_io_methods kMethods = {3,
                                     Close,
                                     Read,
                                     Write,
                                     Truncate,
                                     Sync,
                                     FileSize,
                                     Lock,
                                     Unlock,
                                     CheckReservedLock,
                                     FileControl,
                                     SectorSize,
                                     DeviceCharacteristics,
                                     ShmMap,
                                     ShmLock,
                                     ShmBarrier,
                                     ShmUnmap,
                                     Fetch,
                                     Unfetch};

sqlite3_vfs faulty_vfs;
sqlite3_vfs* real_vfs = nullptr;

int Open(sqlite3_vfs*, sqlite3_filename name, sqlite3_file* f, int flags,
         int* out_flags) {
  FaultyFile* ff = F(f);
  std::memset(ff, 0, sizeof(FaultyFile));
  ff->is_wal = (flags & SQLITE_OPEN_WAL) != 0;
  const int rc = real_vfs->xOpen(real_vfs, name, ff->real(), flags, out_flags);
  // pMethods must stay null when the real open failed (no xClose then).
  if (ff->real()->pMethods != nullptr) ff->base.pMethods = &kMethods;
  return rc;
}

void RegisterFaultyVfs() {
  if (real_vfs != nullptr) return;
  real_vfs = sqlite3_vfs_find(nullptr);
  faulty_vfs = *real_vfs;
  faulty_vfs.zName = "faulty";
  faulty_vfs.szOsFile = sizeof(FaultyFile) + real_vfs->szOsFile;
  faulty_vfs.xOpen = Open;
  faulty_vfs.pNext = nullptr;
  ASSERT_EQ(sqlite3_vfs_register(&faulty_vfs, 0), SQLITE_OK);
}

const MapId kMap("m");

absl::Status Commit(SqliteStore& store, int64_t seq) {
  TestFrame f = MakeFrame(kMap, VehicleId("v"), seq, 20);
  return store.CommitFrame(kMap, f.frame, f.perceptions, f.result).status();
}

TEST(FsyncFaultTest, AFailedSyncAtCommitMayLeaveTheFrameStored) {
  RegisterFaultyVfs();
  TempDir dir;
  const std::string path = dir.File("s.db");
  {
    StoreOptions options;
    options.path = "file:" + path + "?vfs=faulty";
    auto store = SqliteStore::Open(options);
    ASSERT_TRUE(store.ok()) << store.status();
    ASSERT_TRUE((*store)->CreateMap(kMap, {}).ok());
    ASSERT_TRUE(Commit(**store, 0).ok());
    fail_wal_sync = true;
    const absl::Status failed = Commit(**store, 1);
    fail_wal_sync = false;
    ASSERT_GT(failed_syncs.load(), 0);
    // SQLite's "disk I/O error": Internal here, Unavailable with "may or
    // may not have been stored" at the server's edge.
    EXPECT_FALSE(failed.ok());
    EXPECT_NE(failed.message().find("disk I/O error"), std::string::npos)
        << failed;
    // The process that saw the failure does not see the frame...
    absl::StatusOr<engine::StoredMap> m = (*store)->LoadMap(kMap);
    ASSERT_TRUE(m.ok()) << m.status();
    EXPECT_EQ(m->replay.size(), 1u);
    // ...but its pages reached the WAL, and a crash now (the files as they
    // are, without SQLite's checkpoint at close) brings it back: what a
    // restart after a SIGKILL or a power cut that kept the page cache sees.
    std::filesystem::copy_file(path, dir.File("crash.db"));
    std::filesystem::copy_file(path + "-wal", dir.File("crash.db-wal"));
    {
      StoreOptions crashed;
      crashed.path = dir.File("crash.db");
      auto after_crash = SqliteStore::Open(crashed);
      ASSERT_TRUE(after_crash.ok()) << after_crash.status();
      absl::StatusOr<engine::StoredMap> c = (*after_crash)->LoadMap(kMap);
      ASSERT_TRUE(c.ok()) << c.status();
      EXPECT_EQ(c->replay.size(), 2u);
      // A resend there is refused as already logged, which the engine
      // answers with the stored result (duplicate = true).
      EXPECT_TRUE(absl::IsAlreadyExists(Commit(**after_crash, 1)));
    }
    // Resent to the store that failed, the frame is stored once.
    EXPECT_TRUE(Commit(**store, 1).ok());
  }
  StoreOptions options;
  options.path = path;
  auto store = SqliteStore::Open(options);
  ASSERT_TRUE(store.ok()) << store.status();
  absl::StatusOr<engine::StoredMap> m = (*store)->LoadMap(kMap);
  ASSERT_TRUE(m.ok()) << m.status();
  ASSERT_EQ(m->replay.size(), 2u);
  EXPECT_EQ(m->replay[1].frame.sequence, 1);
}

}  // namespace
}  // namespace topomap::storage
