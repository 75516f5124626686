#ifndef TOPOMAP_SERVER_BACKUP_SERVICE_H_
#define TOPOMAP_SERVER_BACKUP_SERVICE_H_

#include <atomic>
#include <string>
#include <string_view>

#include "server/service_context.h"
#include "topomap/v1/topomap.grpc.pb.h"

namespace topomap::server {

// OK for a BackupMap file name: an id (CheckId) without '/' that does not
// start with '.'; InvalidArgument "name: ..." otherwise.
absl::Status CheckBackupName(absl::string_view name);

// topomap.v1.BackupService over ServiceContext::backup_map (the store's
// consistent per-map snapshot). DownloadBackup writes the snapshot to a
// temporary file beside the database, streams it and removes it.
// Thread-safe.
class BackupService final : public v1::BackupService::Service {
 public:
  // `scratch_dir` holds DownloadBackup's temporary files; BackupMap writes
  // only into `backup_dir` (ServerOptions::backup_dir), and is
  // FAILED_PRECONDITION when it is empty.
  BackupService(const ServiceContext& ctx, std::string scratch_dir,
                std::string backup_dir)
      : ctx_(ctx),
        scratch_dir_(std::move(scratch_dir)),
        backup_dir_(std::move(backup_dir)) {}

  grpc::Status BackupMap(grpc::ServerContext* context,
                         const v1::BackupMapRequest* request,
                         v1::BackupMapResponse* response) override;
  grpc::Status DownloadBackup(
      grpc::ServerContext* context, const v1::DownloadBackupRequest* request,
      grpc::ServerWriter<v1::BackupChunk>* writer) override;

 private:
  absl::Status Snapshot(const std::string& map_id, const std::string& path);

  const ServiceContext& ctx_;
  const std::string scratch_dir_;
  const std::string backup_dir_;
};

}  // namespace topomap::server

#endif  // TOPOMAP_SERVER_BACKUP_SERVICE_H_
