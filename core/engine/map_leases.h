#ifndef TOPOMAP_CORE_ENGINE_MAP_LEASES_H_
#define TOPOMAP_CORE_ENGINE_MAP_LEASES_H_

#include <cstdint>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/time/time.h"
#include "core/common/ids.h"

namespace topomap::engine {

// Ownership of maps shared by several servers (issue 18): each map is
// served by at most one holder of its lease at a time, and the store that
// implements this refuses a holder's writes once its lease was taken over
// (a fencing token). storage::PostgresStore implements it; the server's
// MapOwnership (server/map_ownership.h) drives it.
//
// Implementations must be safe to call from any thread at once.
class MapLeases {
 public:
  virtual ~MapLeases() = default;

  // Takes the lease of `map` for `ttl` when it is free, expired or already
  // this holder's, with a new fencing token. FailedPrecondition, naming the
  // holder when known, when another one holds it unexpired.
  virtual absl::StatusOr<int64_t> AcquireLease(const MapId& map,
                                               absl::Duration ttl) = 0;
  // Extends this holder's lease to `ttl` from now. FailedPrecondition when
  // it does not hold it any more (it was taken over).
  virtual absl::Status RenewLease(const MapId& map, absl::Duration ttl) = 0;
  // Lets the lease expire now; OK if it was not held.
  virtual absl::Status ReleaseLease(const MapId& map) = 0;
};

}  // namespace topomap::engine

#endif  // TOPOMAP_CORE_ENGINE_MAP_LEASES_H_
