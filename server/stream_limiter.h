#ifndef TOPOMAP_SERVER_STREAM_LIMITER_H_
#define TOPOMAP_SERVER_STREAM_LIMITER_H_

#include <map>
#include <memory>
#include <mutex>
#include <string>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

namespace topomap::server {

// Caps on long-lived calls (IngestStream, WatchMap, GetMapGraph,
// DownloadBackup, health Watch). With gRPC's sync API each open stream
// holds one rpc thread for as long as it is open, so without caps a few
// clients could hold every thread and starve health and unary calls
// (issue 14 item 1). 0 = no cap of that kind.
struct StreamLimits {
  int max_streams = 32;            // all peers together; < the rpc threads
  int max_streams_per_peer = 16;   // per client address (IP, no port)
  int max_streams_per_token = 16;  // per bearer token (with --tokens)
};

// Counts open streams overall, per peer and per token. Thread-safe.
class StreamLimiter {
 public:
  // One open stream; releases its counts when destroyed.
  class Slot {
   public:
    ~Slot();
    Slot(const Slot&) = delete;
    Slot& operator=(const Slot&) = delete;

   private:
    friend class StreamLimiter;
    Slot(StreamLimiter* owner, std::string peer, std::string token)
        : owner_(owner), peer_(std::move(peer)), token_(std::move(token)) {}
    StreamLimiter* const owner_;
    const std::string peer_, token_;
  };

  explicit StreamLimiter(const StreamLimits& limits) : limits_(limits) {}

  // A slot for a stream from `peer` (grpc::ServerContext::peer(), e.g.
  // "ipv4:10.0.0.7:51234"; the port is dropped) with `token` (empty: no
  // per-token count), or ResourceExhausted naming the cap that was hit.
  absl::StatusOr<std::unique_ptr<Slot>> Acquire(absl::string_view peer,
                                                absl::string_view token);

  // "ipv4:10.0.0.7:51234" -> "ipv4:10.0.0.7", "ipv6:[::1]:5" ->
  // "ipv6:[::1]"; anything without a port unchanged.
  static std::string PeerHost(absl::string_view peer);

  int open() const;

 private:
  void Release(const std::string& peer, const std::string& token);

  const StreamLimits limits_;
  mutable std::mutex mu_;
  int open_ = 0;                          // guarded by mu_
  std::map<std::string, int> per_peer_;   // guarded by mu_
  std::map<std::string, int> per_token_;  // guarded by mu_
};

}  // namespace topomap::server

#endif  // TOPOMAP_SERVER_STREAM_LIMITER_H_
