#include "storage/file_guard.h"

#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>

#include "absl/strings/str_cat.h"

namespace topomap::storage {

absl::StatusOr<FileGuard> FileGuard::Create(const std::string& db_path) {
  std::vector<Entry> entries;
  for (const char* suffix : {"", "-wal", "-shm"}) {
    const std::string path = absl::StrCat(db_path, suffix);
    struct stat st;
    if (::stat(path.c_str(), &st) != 0) {
      if (*suffix != '\0' && errno == ENOENT) continue;  // not in WAL mode
      return absl::NotFoundError(
          absl::StrCat("cannot stat ", path, ": ", std::strerror(errno)));
    }
    entries.push_back({path, st.st_dev, st.st_ino});
  }
  return FileGuard(db_path, std::move(entries));
}

absl::Status FileGuard::CheckWritable() const {
  const std::filesystem::path file = std::filesystem::absolute(db_path_);
  for (const std::filesystem::path& p : {file.parent_path(), file}) {
    if (::access(p.c_str(), W_OK) != 0) {
      return absl::UnavailableError(absl::StrCat(
          p == file ? "the database file " : "the database folder ", p.string(),
          " cannot be written now (", std::strerror(errno),
          "); writes are refused until it is writable again (remount it "
          "read-write or fix its permissions)"));
    }
  }
  return absl::OkStatus();
}

absl::Status FileGuard::Check() const {
  for (const Entry& e : entries_) {
    struct stat st;
    std::string now;
    if (::stat(e.path.c_str(), &st) != 0) {
      now = absl::StrCat("the path now names no file: ", std::strerror(errno));
    } else if (st.st_dev != e.device || st.st_ino != e.inode) {
      now = "the path now names another file";
    } else {
      continue;
    }
    return absl::UnavailableError(absl::StrCat(
        "the database file ", e.path,
        " was removed or moved away while topomapd ran (", now,
        "); writes are refused, since what they stored would be lost with "
        "the file topomapd still has open; restart topomapd"));
  }
  return absl::OkStatus();
}

}  // namespace topomap::storage
