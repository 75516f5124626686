#include "server/health_service.h"

#include <chrono>

namespace topomap::server {

using grpc::health::v1::HealthCheckRequest;
using grpc::health::v1::HealthCheckResponse;

HealthService::HealthService(StreamLimiter* limiter) : limiter_(limiter) {
  statuses_[""] = HealthCheckResponse::SERVING;
}

void HealthService::SetServingStatus(const std::string& service, bool serving) {
  {
    std::lock_guard lock(mu_);
    if (shut_down_) return;
    statuses_[service] = serving ? HealthCheckResponse::SERVING
                                 : HealthCheckResponse::NOT_SERVING;
    ++version_;
  }
  changed_.notify_all();
}

void HealthService::SetServingStatus(bool serving) {
  {
    std::lock_guard lock(mu_);
    if (shut_down_) return;
    for (auto& [name, status] : statuses_) {
      if (pinned_.count(name) != 0) continue;
      status = serving ? HealthCheckResponse::SERVING
                       : HealthCheckResponse::NOT_SERVING;
    }
    ++version_;
  }
  changed_.notify_all();
}

void HealthService::Pin(const std::string& service, bool serving) {
  {
    std::lock_guard lock(mu_);
    if (shut_down_) return;
    pinned_.insert(service);
    statuses_[service] = serving ? HealthCheckResponse::SERVING
                                 : HealthCheckResponse::NOT_SERVING;
    ++version_;
  }
  changed_.notify_all();
}

void HealthService::Shutdown() {
  {
    std::lock_guard lock(mu_);
    if (shut_down_) return;
    shut_down_ = true;
    for (auto& [name, status] : statuses_) {
      status = HealthCheckResponse::NOT_SERVING;
    }
    ++version_;
  }
  changed_.notify_all();
}

grpc::Status HealthService::Check(grpc::ServerContext* context,
                                  const HealthCheckRequest* request,
                                  HealthCheckResponse* response) {
  std::lock_guard lock(mu_);
  auto it = statuses_.find(request->service());
  if (it == statuses_.end()) {
    return grpc::Status(grpc::StatusCode::NOT_FOUND,
                        "unknown service " + request->service());
  }
  response->set_status(it->second);
  return grpc::Status::OK;
}

grpc::Status HealthService::Watch(
    grpc::ServerContext* context, const HealthCheckRequest* request,
    grpc::ServerWriter<HealthCheckResponse>* writer) {
  // A Watch holds an rpc thread while open: counted against the stream
  // caps, so watchers cannot take the threads Check needs.
  std::unique_ptr<StreamLimiter::Slot> slot;
  if (limiter_ != nullptr) {
    const std::string peer = context->peer();
    auto acquired = limiter_->Acquire(peer, "");
    if (!acquired.ok()) {
      return grpc::Status(grpc::StatusCode::RESOURCE_EXHAUSTED,
                          std::string(acquired.status().message()));
    }
    slot = *std::move(acquired);
  }
  std::unique_lock lock(mu_);
  uint64_t seen = version_ - 1;  // forces the first send
  int sent = -1;
  while (true) {
    if (seen != version_) {
      seen = version_;
      auto it = statuses_.find(request->service());
      const Status now = it == statuses_.end()
                             ? HealthCheckResponse::SERVICE_UNKNOWN
                             : it->second;
      const bool done = shut_down_;
      // Only changes go out (the spec's "whenever the status changes").
      if (static_cast<int>(now) != sent) {
        HealthCheckResponse r;
        r.set_status(now);
        lock.unlock();
        const bool ok = writer->Write(r);
        lock.lock();
        if (!ok) return grpc::Status(grpc::StatusCode::CANCELLED, "gone");
        sent = now;
      }
      if (done) {
        return grpc::Status(grpc::StatusCode::UNAVAILABLE,
                            "server shutting down");
      }
    }
    // The timeout only notices a client that went away.
    changed_.wait_for(lock, std::chrono::milliseconds(200),
                      [&] { return seen != version_; });
    if (context->IsCancelled()) {
      return grpc::Status(grpc::StatusCode::CANCELLED, "cancelled");
    }
  }
}

}  // namespace topomap::server
