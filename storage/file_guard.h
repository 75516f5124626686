#ifndef TOPOMAP_STORAGE_FILE_GUARD_H_
#define TOPOMAP_STORAGE_FILE_GUARD_H_

#include <sys/types.h>

#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace topomap::storage {

// Remembers which files (device and inode) a database's paths named when
// it was opened, and tells whether they still do (issue 14 item 3).
//
// A process that has a file open keeps reading and writing it after the
// file was unlinked, renamed or replaced by another file at the same path:
// SQLite then commits (and topomapd acknowledges) frames into a file that
// nobody will open again, and a restart loses them. SqliteStore checks its
// guard before every commit and backup, and the health probe every second,
// so that such writes are refused instead.
//
// Guarded are the database file itself and, when they exist at Create,
// its "-wal" and "-shm" files (SQLite keeps both while a WAL connection is
// open, and removes them only when the last connection closes).
//
// Thread-safe: immutable after Create; Check() only calls stat(2).
class FileGuard {
 public:
  // Records the files now at `db_path`, `db_path`-wal and `db_path`-shm.
  // `db_path` must be a file name, not a URI (sqlite3_db_filename gives
  // it). NotFound when `db_path` names no file.
  static absl::StatusOr<FileGuard> Create(const std::string& db_path);

  // OK while every recorded path still names the file recorded there.
  // Otherwise Unavailable, saying which path and what it names now (no
  // file, or another file), that writes are refused and that topomapd must
  // be restarted. A file moved away and back again passes again.
  absl::Status Check() const;

  // OK while the database file and its folder can be written (access(2)
  // W_OK: permissions, and a read-only mount, which stops root too), as
  // the health probe requires. Otherwise Unavailable: the file or folder
  // became read-only while topomapd ran, say by a read-only remount, which
  // leaves the files topomapd has open writable; writes are refused until
  // it is writable again, so that health and writes agree.
  absl::Status CheckWritable() const;

  const std::string& db_path() const { return db_path_; }

 private:
  struct Entry {
    std::string path;
    dev_t device;
    ino_t inode;
  };
  FileGuard(std::string db_path, std::vector<Entry> entries)
      : db_path_(std::move(db_path)), entries_(std::move(entries)) {}

  std::string db_path_;
  std::vector<Entry> entries_;
};

}  // namespace topomap::storage

#endif  // TOPOMAP_STORAGE_FILE_GUARD_H_
