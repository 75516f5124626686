#ifndef TOPOMAP_SERVER_HEALTH_MONITOR_H_
#define TOPOMAP_SERVER_HEALTH_MONITOR_H_

#include <grpcpp/health_check_service_interface.h>

#include <chrono>
#include <condition_variable>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "spdlog/logger.h"

namespace topomap::server {

// Keeps grpc.health.v1 in step with whether the database can be written:
// SERVING while the database file (or, before it exists, its folder) is
// writable, NOT_SERVING otherwise. Probes at start and every `period`.
//
// Thread-safe; Stop() (or the destructor) joins the probing thread.
class HealthMonitor {
 public:
  // `health` must outlive the monitor; `services` are the fully qualified
  // service names reported besides the overall "" entry.
  HealthMonitor(grpc::HealthCheckServiceInterface* health, std::string db_path,
                std::vector<std::string> services,
                std::shared_ptr<spdlog::logger> logger,
                std::chrono::milliseconds period);
  ~HealthMonitor();

  // Reports NOT_SERVING for everything and stops probing (shutdown).
  void Stop();
  // One probe: true when the database can be written.
  static bool DatabaseWritable(const std::string& db_path);

 private:
  void Set(bool serving);
  void Run();

  grpc::HealthCheckServiceInterface* const health_;
  const std::string db_path_;
  const std::vector<std::string> services_;
  const std::shared_ptr<spdlog::logger> logger_;
  const std::chrono::milliseconds period_;
  std::mutex mu_;
  std::condition_variable cv_;
  bool stop_ = false;  // guarded by mu_
  int last_ = -1;      // last reported state, guarded by mu_
  std::thread thread_;
};

}  // namespace topomap::server

#endif  // TOPOMAP_SERVER_HEALTH_MONITOR_H_
