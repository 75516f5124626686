#ifndef TOPOMAP_SERVER_SERVICE_CONTEXT_H_
#define TOPOMAP_SERVER_SERVICE_CONTEXT_H_

#include <atomic>
#include <functional>
#include <memory>
#include <string>

#include "absl/status/status.h"
#include "core/engine/map_engine.h"
#include "server/map_frames.h"
#include "server/open_streams.h"
#include "server/proto_conversion.h"
#include "server/server_metrics.h"
#include "server/stream_limiter.h"
#include "server/token_authorizer.h"
#include "server/watch_hub.h"
#include "spdlog/logger.h"

namespace topomap::server {

class MapOwnership;  // server/map_ownership.h

// Bounds the ingests being processed at once, so overload answers
// RESOURCE_EXHAUSTED at once instead of queueing without end.
// Thread-safe.
class InflightLimiter {
 public:
  explicit InflightLimiter(int max) : max_(max) {}
  // True when a slot was taken; Release() it afterwards.
  bool TryAcquire() {
    int n = count_.load();
    while (n < max_) {
      if (count_.compare_exchange_weak(n, n + 1)) return true;
    }
    return false;
  }
  void Release() { count_.fetch_sub(1); }

 private:
  const int max_;
  std::atomic<int> count_{0};
};

// What every handler shares; owned by TopomapServer, which outlives the
// services. Members are thread-safe objects or immutable after start-up.
struct ServiceContext {
  engine::MapEngine* engine = nullptr;
  WatchHub* hub = nullptr;
  const TokenAuthorizer* authorizer = nullptr;
  std::shared_ptr<spdlog::logger> logger;
  RequestLimits limits;
  InflightLimiter* ingest_limiter = nullptr;
  // Open IngestStreams, ended at shutdown; null = not tracked (tests).
  OpenStreams* streams = nullptr;
  // Caps on open long-lived calls; null = none (tests).
  StreamLimiter* stream_limiter = nullptr;
  // Writes a consistent snapshot of one map to a file; null without a
  // database (BackupMap is then FAILED_PRECONDITION).
  std::function<absl::Status(const MapId&, const std::string&)> backup_map;
  // Called after a map was deleted (health of the maps that failed to
  // load); null = nothing to do.
  std::function<void()> on_maps_changed;
  // Prometheus metrics (--metrics-listen); null = off.
  ServerMetrics* metrics = nullptr;
  // A replica's maps (--replica-id): every call naming a map is served
  // only once this replica holds the map's lease; null = one server that
  // serves every map of its store.
  MapOwnership* ownership = nullptr;
  // Each map's API world frame (MapOptions.world_frame); null = every map
  // in the image frame (tests).
  MapFrames* frames = nullptr;
};

// The API frame of `map` (MapFrames::Get), for converting a call's poses
// (server/world_frame.h); the image frame when ctx.frames is null.
inline absl::StatusOr<engine::ApiFrame> FrameOf(const ServiceContext& ctx,
                                                const MapId& map) {
  if (ctx.frames == nullptr) return engine::ApiFrame::kImage;
  return ctx.frames->Get(map);
}

}  // namespace topomap::server

#endif  // TOPOMAP_SERVER_SERVICE_CONTEXT_H_
