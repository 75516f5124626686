#include "server/call_scope.h"

#include "absl/strings/str_cat.h"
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
  const auto level = status_.ok() ? spdlog::level::info
                     : (status_.code() == absl::StatusCode::kInternal ||
                        status_.code() == absl::StatusCode::kUnknown)
                         ? spdlog::level::err
                         : spdlog::level::warn;
  ctx_.logger->log(
      level, "{} map={} vehicle={} status={}{}{} {:.1f}ms", method_,
      map_.empty() ? "-" : map_, vehicle_.empty() ? "-" : vehicle_,
      absl::StatusCodeToString(status_.code()), status_.ok() ? "" : ": ",
      std::string(status_.message()), ms);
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
  return Live();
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
  status_ = status;
  return ToGrpcStatus(status);
}

}  // namespace topomap::server
