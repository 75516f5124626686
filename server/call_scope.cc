#include "server/call_scope.h"

#include "absl/strings/str_cat.h"
#include "core/common/status_macros.h"
#include "server/log_safe.h"
#include "server/map_ownership.h"
#include "server/proto_conversion.h"
#include "server/status_conversion.h"

namespace topomap::server {

CallScope::CallScope(const ServiceContext& ctx, grpc::ServerContext* context,
                     std::string_view method, Access access)
    : ctx_(ctx),
      context_(context),
      method_(method),
      access_(access),
      start_(std::chrono::steady_clock::now()) {}

CallScope::~CallScope() {
  const double ms = std::chrono::duration<double, std::milli>(
                        std::chrono::steady_clock::now() - start_)
                        .count();
  const auto level = status_.ok() ? (quiet_success_ ? spdlog::level::debug
                                                    : spdlog::level::info)
                     : (status_.code() == absl::StatusCode::kInternal ||
                        status_.code() == absl::StatusCode::kUnknown)
                         ? spdlog::level::err
                         : spdlog::level::warn;
  ctx_.logger->log(
      level, "{} map={} vehicle={} status={}{}{} {:.1f}ms", method_,
      map_.empty() ? "-" : map_, vehicle_.empty() ? "-" : vehicle_,
      absl::StatusCodeToString(status_.code()), status_.ok() ? "" : ": ",
      LogSafe(status_.message(), 512), ms);
}

void CallScope::set_map(std::string_view map) {
  const absl::string_view id(map.data(), map.size());
  map_ = LogSafe(id);
  map_id_.assign(map.data(), map.size());
  if (ids_.ok()) ids_ = CheckId("map_id", id);
}

void CallScope::set_vehicle(std::string_view vehicle) {
  const absl::string_view id(vehicle.data(), vehicle.size());
  vehicle_ = LogSafe(id);
  if (ids_.ok()) ids_ = CheckId("frame.vehicle_id", id);
}

absl::Status CallScope::Begin() {
  const auto& md = context_->client_metadata();
  std::optional<std::string_view> auth;
  if (auto it = md.find("authorization"); it != md.end()) {
    auth = std::string_view(it->second.data(), it->second.size());
  }
  if (absl::Status s = ctx_.authorizer->Check(auth, access_); !s.ok()) {
    return s;
  }
  TOPOMAP_RETURN_IF_ERROR(ids_);
  TOPOMAP_RETURN_IF_ERROR(Live());
  if (ctx_.ownership != nullptr && !map_id_.empty() && !creates_map_) {
    return ctx_.ownership->Serve(MapId(map_id_));
  }
  return absl::OkStatus();
}

absl::Status CallScope::Explain(absl::Status status) const {
  if (ctx_.ownership == nullptr || map_id_.empty()) return status;
  return ctx_.ownership->Explain(MapId(map_id_), std::move(status));
}

absl::Status CallScope::OpenStream(std::unique_ptr<StreamLimiter::Slot>* slot) {
  if (ctx_.stream_limiter == nullptr) return absl::OkStatus();
  std::string token;
  if (ctx_.authorizer->enabled()) {
    const auto& md = context_->client_metadata();
    if (auto it = md.find("authorization"); it != md.end()) {
      token.assign(it->second.data(), it->second.size());
    }
  }
  const std::string peer = context_->peer();
  TOPOMAP_ASSIGN_OR_RETURN(
      *slot, ctx_.stream_limiter->Acquire(absl::string_view(peer), token));
  return absl::OkStatus();
}

absl::Status CallScope::Live() const {
  if (context_->deadline() <= std::chrono::system_clock::now()) {
    return absl::DeadlineExceededError("deadline passed before processing");
  }
  if (context_->IsCancelled()) {
    return absl::CancelledError("call cancelled by the client");
  }
  return absl::OkStatus();
}

grpc::Status CallScope::Finish(const absl::Status& status) {
  status_ = Explain(status);
  return ToGrpcStatus(status_);
}

}  // namespace topomap::server
