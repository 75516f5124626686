#include "server/backup_service.h"

#include <fcntl.h>
#include <stdio.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>

#include "absl/strings/str_cat.h"
#include "core/common/status_macros.h"
#include "server/call_scope.h"

namespace topomap::server {
namespace {

// A fresh folder of mode 0700 inside `parent` (mkdtemp), removed with
// everything in it when the object goes: a snapshot is written there
// before it is moved into place, so nobody else can read it half-made.
class PrivateDir {
 public:
  static absl::StatusOr<PrivateDir> Make(const std::string& parent) {
    std::string tmpl = absl::StrCat(parent, "/.topomap-snapshot-XXXXXX");
    if (mkdtemp(tmpl.data()) == nullptr) {
      return absl::InternalError(absl::StrCat(
          "cannot make a folder in ", parent, ": ", std::strerror(errno)));
    }
    return PrivateDir(std::move(tmpl));
  }
  PrivateDir(PrivateDir&& other) noexcept : path_(std::move(other.path_)) {
    other.path_.clear();
  }
  PrivateDir& operator=(PrivateDir&&) = delete;
  ~PrivateDir() {
    if (path_.empty()) return;
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
  const std::string& path() const { return path_; }

 private:
  explicit PrivateDir(std::string path) : path_(std::move(path)) {}
  std::string path_;
};

}  // namespace

absl::Status CheckBackupName(absl::string_view name) {
  TOPOMAP_RETURN_IF_ERROR(CheckId("name", name));
  if (name.find('/') != absl::string_view::npos) {
    return absl::InvalidArgumentError(
        "name: must be a plain file name, without '/'");
  }
  if (name.front() == '.') {
    return absl::InvalidArgumentError("name: must not start with '.'");
  }
  return absl::OkStatus();
}

absl::Status BackupService::Snapshot(const std::string& map_id,
                                     const std::string& path) {
  if (map_id.empty()) return absl::InvalidArgumentError("map_id: is empty");
  // NotFound for an unknown map before touching the disk.
  TOPOMAP_RETURN_IF_ERROR(ctx_.engine->Describe(MapId(map_id)).status());
  if (!ctx_.backup_map) {
    return absl::FailedPreconditionError(
        "this server keeps its maps in memory only: nothing to back up");
  }
  return ctx_.backup_map(MapId(map_id), path);
}

grpc::Status BackupService::BackupMap(grpc::ServerContext* context,
                                      const v1::BackupMapRequest* request,
                                      v1::BackupMapResponse* response) {
  CallScope call(ctx_, context, "BackupMap", Access::kWrite);
  call.set_map(request->map_id());
  auto run = [&]() -> absl::Status {
    TOPOMAP_RETURN_IF_ERROR(call.Begin());
    if (backup_dir_.empty()) {
      return absl::FailedPreconditionError(
          "server-side backups are off (start topomapd with --backup-dir); "
          "DownloadBackup fetches the same snapshot");
    }
    TOPOMAP_RETURN_IF_ERROR(CheckBackupName(request->name()));
    const std::string target = absl::StrCat(backup_dir_, "/", request->name());
    // Refused early; the rename below is what guarantees it.
    if (std::filesystem::symlink_status(target).type() !=
        std::filesystem::file_type::not_found) {
      return absl::AlreadyExistsError(
          absl::StrCat("a file named ", request->name(),
                       " exists in the backup folder; choose another name"));
    }
    TOPOMAP_ASSIGN_OR_RETURN(PrivateDir dir, PrivateDir::Make(backup_dir_));
    const std::string made = dir.path() + "/snapshot.db";
    TOPOMAP_RETURN_IF_ERROR(Snapshot(request->map_id(), made));
    if (chmod(made.c_str(), 0600) != 0) {
      return absl::InternalError(
          absl::StrCat("chmod of the backup failed: ", std::strerror(errno)));
    }
    std::error_code ec;
    const int64_t bytes = std::filesystem::file_size(made, ec);
    if (ec) return absl::InternalError("backup file missing after writing");
    // Never replaces a file, whatever appeared meanwhile.
    if (renameat2(AT_FDCWD, made.c_str(), AT_FDCWD, target.c_str(),
                  RENAME_NOREPLACE) != 0) {
      if (errno == EEXIST) {
        return absl::AlreadyExistsError(
            absl::StrCat("a file named ", request->name(),
                         " exists in the backup folder; choose another name"));
      }
      return absl::InternalError(absl::StrCat(
          "cannot move the backup into place: ", std::strerror(errno)));
    }
    response->set_bytes(bytes);
    return absl::OkStatus();
  };
  return call.Finish(run());
}

grpc::Status BackupService::DownloadBackup(
    grpc::ServerContext* context, const v1::DownloadBackupRequest* request,
    grpc::ServerWriter<v1::BackupChunk>* writer) {
  CallScope call(ctx_, context, "DownloadBackup", Access::kRead);
  call.set_map(request->map_id());
  std::unique_ptr<StreamLimiter::Slot> slot;  // a slow reader holds a thread
  auto run = [&]() -> absl::Status {
    TOPOMAP_RETURN_IF_ERROR(call.Begin());
    TOPOMAP_RETURN_IF_ERROR(call.OpenStream(&slot));
    const int chunk =
        request->chunk_bytes() == 0 ? (1 << 20) : request->chunk_bytes();
    if (chunk < 1024 || chunk > (4 << 20)) {
      return absl::InvalidArgumentError(
          "chunk_bytes: must be in [1 KiB, 4 MiB]");
    }
    // In a folder only this process can enter, removed afterwards.
    TOPOMAP_ASSIGN_OR_RETURN(PrivateDir dir, PrivateDir::Make(scratch_dir_));
    const std::string path = dir.path() + "/snapshot.db";
    TOPOMAP_RETURN_IF_ERROR(Snapshot(request->map_id(), path));
    std::ifstream in(path, std::ios::binary);
    if (!in) return absl::InternalError("cannot read the snapshot back");
    const int64_t total = std::filesystem::file_size(path);
    std::string buffer(chunk, '\0');
    int64_t offset = 0;
    do {
      in.read(buffer.data(), chunk);
      const std::streamsize n = in.gcount();
      v1::BackupChunk c;
      c.set_offset(offset);
      c.set_data(buffer.data(), n);
      c.set_total_bytes(total);
      offset += n;
      c.set_last(offset >= total);
      if (!writer->Write(c)) return absl::CancelledError("client went away");
    } while (offset < total);
    return absl::OkStatus();
  };
  return call.Finish(run());
}

}  // namespace topomap::server
