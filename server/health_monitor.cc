#include "server/health_monitor.h"

#include <unistd.h>

#include <filesystem>

namespace topomap::server {

HealthMonitor::HealthMonitor(grpc::HealthCheckServiceInterface* health,
                             std::string db_path,
                             std::vector<std::string> services,
                             std::shared_ptr<spdlog::logger> logger,
                             std::chrono::milliseconds period)
    : health_(health),
      db_path_(std::move(db_path)),
      services_(std::move(services)),
      logger_(std::move(logger)),
      period_(period) {
  Set(DatabaseWritable(db_path_));
  thread_ = std::thread([this] { Run(); });
}

HealthMonitor::~HealthMonitor() { Stop(); }

bool HealthMonitor::DatabaseWritable(const std::string& db_path) {
  // SQLite writes the file itself and its journal / WAL files beside it.
  const std::filesystem::path p = std::filesystem::absolute(db_path);
  if (access(p.parent_path().c_str(), W_OK) != 0) return false;
  std::error_code ec;
  if (std::filesystem::exists(p, ec) && access(p.c_str(), W_OK) != 0) {
    return false;
  }
  return true;
}

void HealthMonitor::Set(bool serving) {
  {
    std::lock_guard lock(mu_);
    if (last_ == static_cast<int>(serving)) return;
    last_ = serving;
  }
  if (!serving)
    logger_->error("database {} is not writable: NOT_SERVING", db_path_);
  health_->SetServingStatus(serving);
  for (const std::string& s : services_) health_->SetServingStatus(s, serving);
}

void HealthMonitor::Run() {
  std::unique_lock lock(mu_);
  while (!stop_) {
    cv_.wait_for(lock, period_, [&] { return stop_; });
    if (stop_) break;
    lock.unlock();
    Set(DatabaseWritable(db_path_));
    lock.lock();
  }
}

void HealthMonitor::Stop() {
  {
    std::lock_guard lock(mu_);
    if (stop_) return;
    stop_ = true;
  }
  cv_.notify_all();
  if (thread_.joinable()) thread_.join();
  health_->Shutdown();  // every service NOT_SERVING from now on
}

}  // namespace topomap::server
