#include "server/backup_service.h"

#include <unistd.h>

#include <filesystem>
#include <fstream>

#include "absl/strings/str_cat.h"
#include "core/common/status_macros.h"
#include "server/call_scope.h"

namespace topomap::server {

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
    const std::filesystem::path path(request->path());
    if (!path.is_absolute()) {
      return absl::InvalidArgumentError("path: must be absolute");
    }
    if (!std::filesystem::is_directory(path.parent_path())) {
      return absl::InvalidArgumentError("path: its folder does not exist");
    }
    TOPOMAP_RETURN_IF_ERROR(Snapshot(request->map_id(), request->path()));
    std::error_code ec;
    response->set_bytes(std::filesystem::file_size(path, ec));
    if (ec) return absl::InternalError("backup file missing after writing");
    return absl::OkStatus();
  };
  return call.Finish(run());
}

grpc::Status BackupService::DownloadBackup(
    grpc::ServerContext* context, const v1::DownloadBackupRequest* request,
    grpc::ServerWriter<v1::BackupChunk>* writer) {
  CallScope call(ctx_, context, "DownloadBackup", Access::kRead);
  call.set_map(request->map_id());
  auto run = [&]() -> absl::Status {
    TOPOMAP_RETURN_IF_ERROR(call.Begin());
    const int chunk =
        request->chunk_bytes() == 0 ? (1 << 20) : request->chunk_bytes();
    if (chunk < 1024 || chunk > (4 << 20)) {
      return absl::InvalidArgumentError(
          "chunk_bytes: must be in [1 KiB, 4 MiB]");
    }
    const std::string path =
        absl::StrCat(scratch_dir_, "/.topomap-download-", getpid(), "-",
                     downloads_.fetch_add(1), ".db");
    struct Remove {
      std::string p;
      ~Remove() {
        std::error_code ec;
        std::filesystem::remove(p, ec);
      }
    } remove{path};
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
