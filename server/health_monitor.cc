#include "server/health_monitor.h"

#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>

#include "absl/strings/str_cat.h"

namespace topomap::server {

HealthMonitor::HealthMonitor(grpc::HealthCheckServiceInterface* health,
                             std::function<absl::Status()> probe,
                             std::vector<std::string> services,
                             std::shared_ptr<spdlog::logger> logger,
                             std::chrono::milliseconds period)
    : health_(health),
      probe_(std::move(probe)),
      services_(std::move(services)),
      logger_(std::move(logger)),
      period_(period) {
  Set(probe_());
  thread_ = std::thread([this] { Run(); });
}

HealthMonitor::~HealthMonitor() { Stop(); }

absl::Status HealthMonitor::DatabaseWritable(const std::string& db_path) {
  // SQLite writes the file itself and its journal / WAL files beside it.
  // access() also fails with EROFS on a read-only mount, even for root.
  const std::filesystem::path p = std::filesystem::absolute(db_path);
  if (access(p.parent_path().c_str(), W_OK) != 0) {
    return absl::UnavailableError(absl::StrCat(
        "folder ", p.parent_path().string(), ": ", std::strerror(errno)));
  }
  std::error_code ec;
  if (std::filesystem::exists(p, ec) && access(p.c_str(), W_OK) != 0) {
    return absl::UnavailableError(
        absl::StrCat(p.string(), ": ", std::strerror(errno)));
  }
  return absl::OkStatus();
}

void HealthMonitor::Set(const absl::Status& probed) {
  const bool serving = probed.ok();
  int before;
  {
    std::lock_guard lock(mu_);
    before = last_;
    if (before == static_cast<int>(serving)) return;
    last_ = serving;
  }
  if (serving) {
    if (before == 0) logger_->info("database writable again: SERVING");
  } else {
    logger_->error("database cannot be written: NOT_SERVING ({})",
                   std::string(probed.message()));
  }
  health_->SetServingStatus(serving);
  for (const std::string& s : services_) health_->SetServingStatus(s, serving);
}

void HealthMonitor::Run() {
  std::unique_lock lock(mu_);
  while (!stop_) {
    cv_.wait_for(lock, period_, [&] { return stop_ || poked_; });
    if (stop_) break;
    poked_ = false;
    lock.unlock();
    Set(probe_());
    lock.lock();
  }
}

void HealthMonitor::Poke() {
  {
    std::lock_guard lock(mu_);
    poked_ = true;
  }
  cv_.notify_all();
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
