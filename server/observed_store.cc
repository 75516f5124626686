#include "server/observed_store.h"

#include <utility>

#include "absl/strings/str_cat.h"

namespace topomap::server {
namespace {

bool IsDatabaseFailure(absl::StatusCode code) {
  switch (code) {
    case absl::StatusCode::kUnavailable:
    case absl::StatusCode::kResourceExhausted:
    case absl::StatusCode::kDataLoss:
    case absl::StatusCode::kInternal:
    case absl::StatusCode::kUnknown:
      return true;
    default:
      return false;
  }
}

}  // namespace

const char ObservedStore::kNothingStored[] =
    "database write failed, nothing of this call was stored: ";
const char ObservedStore::kMaybeStored[] =
    "database write failed; this call may or may not have been stored "
    "(send it again: a frame stored already is answered with duplicate = "
    "true, a map created already with ALREADY_EXISTS): ";

ObservedStore::ObservedStore(std::unique_ptr<engine::MapStore> store)
    : store_(std::move(store)) {}

absl::Status ObservedStore::last_write_failure() const {
  std::lock_guard lock(mu_);
  return failure_;
}

void ObservedStore::set_on_change(std::function<void()> on_change) {
  std::lock_guard lock(mu_);
  on_change_ = std::move(on_change);
}

absl::Status ObservedStore::Observe(const absl::Status& status) {
  const bool failed = IsDatabaseFailure(status.code());
  if (!status.ok() && !failed) return status;
  absl::Status out = status;
  if (failed) {
    // Only a refusal before anything was written (a lock held elsewhere, a
    // full disk, the file gone: SQLite rolls those back) is known to have
    // stored nothing. After an I/O error the commit's pages may have
    // reached the WAL before, say, its fsync failed, and a restart then
    // recovers them (storage/fsync_fault_test.cc): say so, and that a
    // resend is safe.
    const bool io_error = status.code() == absl::StatusCode::kInternal ||
                          status.code() == absl::StatusCode::kUnknown ||
                          status.code() == absl::StatusCode::kDataLoss;
    const absl::StatusCode code =
        status.code() == absl::StatusCode::kInternal ||
                status.code() == absl::StatusCode::kUnknown
            ? absl::StatusCode::kUnavailable
            : status.code();
    out = absl::Status(code,
                       absl::StrCat(io_error ? kMaybeStored : kNothingStored,
                                    status.message()));
  }
  std::function<void()> notify;
  {
    std::lock_guard lock(mu_);
    const bool changed = failure_.ok() != out.ok();
    failure_ = out;
    if (changed) notify = on_change_;
  }
  if (notify) notify();
  return out;
}

absl::Status ObservedStore::CreateMap(const MapId& id,
                                      const engine::MapOptions& options) {
  return Observe(store_->CreateMap(id, options));
}

absl::Status ObservedStore::CreateMapWithSensors(
    const MapId& id, const engine::MapOptions& options,
    const std::vector<engine::SensorConfig>& sensors) {
  return Observe(store_->CreateMapWithSensors(id, options, sensors));
}

absl::Status ObservedStore::AddSensor(const MapId& id,
                                      const engine::SensorConfig& config) {
  return Observe(store_->AddSensor(id, config));
}

absl::Status ObservedStore::DeleteMap(const MapId& id) {
  return Observe(store_->DeleteMap(id));
}

absl::StatusOr<int64_t> ObservedStore::CommitFrame(
    const MapId& id, const engine::FrameInput& frame,
    const std::vector<engine::Perception>& perceptions,
    const engine::IngestResult& result) {
  absl::StatusOr<int64_t> log_id =
      store_->CommitFrame(id, frame, perceptions, result);
  absl::Status s = Observe(log_id.status());
  if (!s.ok()) return s;
  return log_id;
}

absl::Status ObservedStore::WriteCheckpoint(const engine::MapSnapshot& snapshot,
                                            int64_t through_log_id) {
  return Observe(store_->WriteCheckpoint(snapshot, through_log_id));
}

absl::Status ObservedStore::WriteCheckpointDelta(const engine::MapDelta& delta,
                                                 int64_t through_log_id) {
  return Observe(store_->WriteCheckpointDelta(delta, through_log_id));
}

absl::StatusOr<std::vector<MapId>> ObservedStore::ListMaps() {
  return store_->ListMaps();
}

absl::StatusOr<engine::StoredMap> ObservedStore::LoadMap(const MapId& id) {
  return store_->LoadMap(id);
}

}  // namespace topomap::server
