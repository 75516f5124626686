#ifndef TOPOMAP_SERVER_HEALTH_MONITOR_H_
#define TOPOMAP_SERVER_HEALTH_MONITOR_H_

#include <grpcpp/health_check_service_interface.h>

#include <chrono>
#include <condition_variable>
#include <functional>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "absl/status/status.h"
#include "spdlog/logger.h"

namespace topomap::server {

// Keeps grpc.health.v1 in step with whether the database can be written:
// SERVING while `probe` returns OK, NOT_SERVING (with the reason in the
// log) otherwise. Probes at start, every `period`, and at once after
// Poke(). topomapd's probe combines DatabaseWritable() below with the
// outcome of the newest real write (ObservedStore), because only the
// latter sees a full disk, a file-size limit or an I/O error.
//
// NOT_SERVING is advice to clients and load balancers, not a gate: calls
// keep being served, so the first write that succeeds once the disk is
// fixed brings SERVING back.
//
// Thread-safe; Stop() (or the destructor) joins the probing thread.
class HealthMonitor {
 public:
  // `health` must outlive the monitor; `services` are the fully qualified
  // service names reported besides the overall "" entry. `probe` is called
  // on the monitor's thread (and once in the constructor).
  HealthMonitor(grpc::HealthCheckServiceInterface* health,
                std::function<absl::Status()> probe,
                std::vector<std::string> services,
                std::shared_ptr<spdlog::logger> logger,
                std::chrono::milliseconds period);
  ~HealthMonitor();

  // Asks for a probe now; returns at once (any thread; no-op after Stop).
  void Poke();
  // Reports NOT_SERVING for everything and stops probing (shutdown).
  void Stop();
  // OK when the database file (or, before it exists, its folder) is
  // writable by permissions and the file system is not read-only; the
  // reason otherwise.
  static absl::Status DatabaseWritable(const std::string& db_path);

 private:
  void Set(const absl::Status& probed);
  void Run();

  grpc::HealthCheckServiceInterface* const health_;
  const std::function<absl::Status()> probe_;
  const std::vector<std::string> services_;
  const std::shared_ptr<spdlog::logger> logger_;
  const std::chrono::milliseconds period_;
  std::mutex mu_;
  std::condition_variable cv_;
  bool stop_ = false;   // guarded by mu_
  bool poked_ = false;  // guarded by mu_
  int last_ = -1;       // last reported state, guarded by mu_
  std::thread thread_;
};

}  // namespace topomap::server

#endif  // TOPOMAP_SERVER_HEALTH_MONITOR_H_
