#include "storage/file_guard.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "storage/test_dir.h"

namespace topomap::storage {
namespace {

using testing::TempDir;

void Touch(const std::string& path, const std::string& content = "x") {
  std::ofstream(path, std::ios::binary) << content;
}

bool Mentions(const absl::Status& s, const std::string& what) {
  return s.message().find(what) != absl::string_view::npos;
}

TEST(FileGuardTest, NoFileIsNotFound) {
  TempDir dir;
  EXPECT_TRUE(absl::IsNotFound(FileGuard::Create(dir.File("none")).status()));
}

TEST(FileGuardTest, MovedAwayAndBackAgain) {
  TempDir dir;
  const std::string db = dir.File("a.db");
  Touch(db);
  absl::StatusOr<FileGuard> guard = FileGuard::Create(db);
  ASSERT_TRUE(guard.ok()) << guard.status();
  EXPECT_TRUE(guard->Check().ok());
  std::filesystem::rename(db, dir.File("b.db"));
  const absl::Status moved = guard->Check();
  EXPECT_TRUE(absl::IsUnavailable(moved)) << moved;
  EXPECT_TRUE(Mentions(moved, db)) << moved;
  EXPECT_TRUE(Mentions(moved, "names no file")) << moved;
  EXPECT_TRUE(Mentions(moved, "restart topomapd")) << moved;
  std::filesystem::rename(dir.File("b.db"), db);
  EXPECT_TRUE(guard->Check().ok());
}

TEST(FileGuardTest, ReplacedByAnotherFile) {
  TempDir dir;
  const std::string db = dir.File("a.db");
  Touch(db);
  absl::StatusOr<FileGuard> guard = FileGuard::Create(db);
  ASSERT_TRUE(guard.ok());
  // Same content, same name, another inode: a copy renamed over it.
  Touch(dir.File("copy"));
  std::filesystem::rename(dir.File("copy"), db);
  const absl::Status replaced = guard->Check();
  EXPECT_TRUE(absl::IsUnavailable(replaced)) << replaced;
  EXPECT_TRUE(Mentions(replaced, "another file")) << replaced;
}

TEST(FileGuardTest, TheWalAndShmFilesAreGuardedWhenTheyExist) {
  TempDir dir;
  const std::string db = dir.File("a.db");
  Touch(db);
  Touch(db + "-wal");
  Touch(db + "-shm");
  absl::StatusOr<FileGuard> guard = FileGuard::Create(db);
  ASSERT_TRUE(guard.ok());
  std::filesystem::remove(db + "-shm");
  const absl::Status gone = guard->Check();
  EXPECT_TRUE(absl::IsUnavailable(gone)) << gone;
  EXPECT_TRUE(Mentions(gone, db + "-shm")) << gone;

  // Without -wal/-shm at Create (not in WAL mode), only the file counts.
  TempDir other;
  const std::string plain = other.File("p.db");
  Touch(plain);
  absl::StatusOr<FileGuard> plain_guard = FileGuard::Create(plain);
  ASSERT_TRUE(plain_guard.ok());
  Touch(plain + "-wal");
  EXPECT_TRUE(plain_guard->Check().ok());
  std::filesystem::remove(plain);
  EXPECT_TRUE(absl::IsUnavailable(plain_guard->Check()));
}

}  // namespace
}  // namespace topomap::storage
