#ifndef TOPOMAP_SERVER_MAP_OWNERSHIP_H_
#define TOPOMAP_SERVER_MAP_OWNERSHIP_H_

#include <chrono>
#include <condition_variable>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/time/time.h"
#include "core/engine/map_engine.h"
#include "core/engine/map_leases.h"
#include "core/engine/map_store.h"
#include "spdlog/logger.h"

namespace topomap::server {

struct MapOwnershipOptions {
  // The replica's name in messages (--replica-id).
  std::string replica_id;
  // How long a lease lasts without renewal (--lease-ttl-seconds): the
  // longest a killed replica's maps stay unserved. > 0; longer than the
  // load of the largest map (a load that outlasts it is refused).
  absl::Duration lease_ttl = absl::Seconds(10);
  // Leases are renewed this often; in (0, lease_ttl / 2].
  absl::Duration renew_interval = absl::Seconds(3);
  // A map with no call for this long is unloaded and its lease released
  // (--lease-idle-seconds), so that the replica the front door routes it
  // to now (a replica back after a failover) can take it; > 0.
  absl::Duration idle_release = absl::Seconds(30);
  // Optional. A map for which `in_use` is true is never idle (the server:
  // it has watchers, whose stream named it once, at its start).
  std::function<bool(const MapId&)> in_use;
  // Optional. Called when a map stops being served here while it still
  // exists (its lease was lost or released), with why; not after
  // Deleted. Called with the map's own lock held (serialised with its
  // Serve) but no other, so it must not call back into MapOwnership.
  std::function<void(const MapId&, const std::string& why)> on_dropped;

  // InvalidArgument naming the first bad field.
  absl::Status Validate() const;
};

// Which maps this replica serves (issue 18 item 1): a map is loaded into
// the engine only while the replica holds its lease in the shared store.
//
//  * Serve(map), before every call that names a map: when the map is not
//    served here, takes its lease (MapLeases::AcquireLease) and loads it
//    from the store (MapEngine::LoadMap). Unavailable, naming the holder,
//    while another replica holds the lease: the client retries (through
//    the front door, which routes the map here once that replica is gone).
//  * A thread renews every served map's lease each renew_interval. When a
//    renewal fails (the lease was taken over, or the store is unreachable)
//    the map is unloaded at once: nothing is served from it any more, and
//    its writes are refused by the store's fencing anyway (a write of a
//    replica that lost the lease is FailedPrecondition, nothing stored).
//    A map idle for idle_release is unloaded and its lease released (a
//    watched map is not idle: in_use). Either way the map's watchers are
//    told (on_dropped): the map still exists, served elsewhere or nowhere
//    until the next call names it.
//  * Explain(map, status) turns what a call on a map that moved away gets
//    (NotFound from the engine after the unload, FailedPrecondition from a
//    fenced write) into Unavailable, so clients retry instead of giving up.
//
// The store's frame log makes a takeover lossless: the new holder replays
// every acknowledged frame, and a client's retry of a frame the old one
// acknowledged (or wrote without answering) is answered from the stored
// result as a duplicate.
//
// Threading: every method is thread-safe. Serve of one map is serialised
// (one load); different maps load in parallel. `leases`, `catalog` and
// `engine` must outlive this object.
class MapOwnership {
 public:
  MapOwnership(engine::MapLeases* leases, engine::MapStore* catalog,
               engine::MapEngine* engine, MapOwnershipOptions options,
               std::shared_ptr<spdlog::logger> logger);
  // Stop().
  ~MapOwnership();

  // Starts the renewal thread (once).
  void Start();
  // Stops the renewal thread and releases every lease held, so that
  // another replica can take the maps at once (call after the engine's
  // last checkpoint, at shutdown). The maps stay loaded. Idempotent.
  void Stop();

  // OK once this replica serves `map` (see above). Unavailable while another
  // replica holds it; NotFound for a map the store does not hold; the
  // store's or engine's status otherwise.
  absl::Status Serve(const MapId& map);
  // Creates a map: takes the lease of its id (Unavailable when another
  // replica holds it), runs `create` (MapEngine::CreateMap) and serves the
  // map when it returns OK; releases the lease otherwise.
  absl::Status Create(const MapId& map,
                      const std::function<absl::Status()>& create);
  // After a DeleteMap that returned OK: the lease is released.
  void Deleted(const MapId& map);
  // A call's status made retryable when the map is no longer (or never
  // was) served here: see above. Other statuses unchanged.
  absl::Status Explain(const MapId& map, absl::Status status);

  // Every map of the shared store (for ListMaps), served here or not.
  absl::StatusOr<std::vector<MapId>> Catalog() const;
  // The maps served here now, in id order.
  std::vector<MapId> Served() const;
  // The name this replica's leases are held by: replica_id, pid and start
  // time, so that a restarted replica is a new holder.
  static std::string LeaseOwnerName(const std::string& replica_id);

 private:
  struct Entry {
    std::mutex load_mu;   // one Serve/Create/drop of this map at a time
    bool served = false;  // under MapOwnership::mu_
    std::chrono::steady_clock::time_point last_use;  // under mu_
  };
  std::shared_ptr<Entry> EntryFor(const MapId& map);
  // Takes `map`'s lease; a lease another replica holds is UNAVAILABLE
  // naming it, so the client retries (through nginx, on the holder).
  absl::StatusOr<int64_t> Acquire(const MapId& map);
  bool Serving(const MapId& map) const;
  // With entry.load_mu held: unloads the map and forgets it; releases the
  // lease when `release`.
  void DropLocked(const MapId& map, Entry& entry, bool release,
                  const std::string& why);
  void RenewLoop();
  void RenewOnce();

  engine::MapLeases* const leases_;
  engine::MapStore* const catalog_;
  engine::MapEngine* const engine_;
  const MapOwnershipOptions options_;
  const std::shared_ptr<spdlog::logger> logger_;

  mutable std::mutex mu_;
  std::map<MapId, std::shared_ptr<Entry>> entries_;  // guarded by mu_
  std::condition_variable stop_cv_;
  bool stopping_ = false;  // guarded by mu_
  std::thread renewer_;
};

}  // namespace topomap::server

#endif  // TOPOMAP_SERVER_MAP_OWNERSHIP_H_
