#ifndef TOPOMAP_SERVER_INGEST_SUMMARY_H_
#define TOPOMAP_SERVER_INGEST_SUMMARY_H_

#include <chrono>
#include <condition_variable>
#include <map>
#include <memory>
#include <mutex>
#include <set>
#include <thread>

#include "core/common/ids.h"
#include "core/engine/engine_types.h"
#include "spdlog/logger.h"

namespace topomap::server {

// The periodic per-map line at info that replaces one info line per frame
// (frames are logged at debug): every `period`, for each map that took
// frames since the last line,
//   map reef: 120 frames in 60.0 s (2.0/s) from 2 vehicle(s), 96 localised,
//   3 new place(s), 1 revisit(s), 0 frame(s) lost
// Thread-safe: Record runs on rpc threads (the engine's listener), the
// lines are written by a thread of its own.
class IngestSummary {
 public:
  // period > 0.
  IngestSummary(std::shared_ptr<spdlog::logger> logger,
                std::chrono::milliseconds period);
  // Stops the thread; what was recorded since the last line is logged.
  ~IngestSummary();

  // A committed frame; duplicates are not counted.
  void Record(const MapId& map, const VehicleId& vehicle,
              const engine::IngestResult& result);
  // Logs the lines now and starts a new period.
  void Flush();

 private:
  struct Counts {
    int64_t frames = 0, localized = 0, places = 0, revisits = 0, lost = 0;
    std::set<std::string> vehicles;
  };
  void Run();

  const std::shared_ptr<spdlog::logger> logger_;
  const std::chrono::milliseconds period_;
  std::mutex mu_;
  std::condition_variable cv_;
  std::map<std::string, Counts> counts_;         // by map; guarded by mu_
  std::chrono::steady_clock::time_point since_;  // guarded by mu_
  bool stop_ = false;                            // guarded by mu_
  std::thread thread_;
};

}  // namespace topomap::server

#endif  // TOPOMAP_SERVER_INGEST_SUMMARY_H_
