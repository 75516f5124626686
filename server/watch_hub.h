#ifndef TOPOMAP_SERVER_WATCH_HUB_H_
#define TOPOMAP_SERVER_WATCH_HUB_H_

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <set>
#include <string>

#include "core/common/ids.h"
#include "topomap/v1/topomap.pb.h"

namespace topomap::server {

// Fans committed map changes out to WatchMap streams. The engine's change
// listener publishes under the map's write lock, so Publish() only copies
// the change into each watcher's queue and never blocks on a slow console.
// A watcher whose queue is full (in changes or in bytes) has its queue
// freed at once, rather than silently missing a change or holding memory
// without bound for a client that does not read (issue 14 item 4); then
//  * by default it is marked overflowed and its stream ends with
//    RESOURCE_EXHAUSTED;
//  * if it subscribed with `resync_on_gap`, its next change is a gap
//    marker (MapChange.gap, map_id set, nothing else) and it goes on
//    with the changes published after the drop; if it falls behind again
//    before reading the marker, one marker still covers both drops.
// A watcher's queue is freed too when it leaves (Unsubscribe). Freed
// memory stays with the allocator, so the hub reports what it freed: each
// time the queues freed since the last report reach `release_bytes`, and
// when the last watcher of all leaves having freed anything since, it
// calls `on_freed` (the server's HeapReleaser::Request, which gives it
// back to the system; "memory returns after they leave").
//
// Thread-safe: every method may be called from any thread.
class WatchHub {
 public:
  class Watcher {
   public:
    enum class Next { kChange, kTimeout, kClosed, kOverflow, kMoved };
    // Waits up to `timeout` for the next change (moved into *out; a gap
    // marker is a kChange too). kClosed once the map was deleted (after
    // its map_deleted change was delivered) or the hub shut down;
    // kOverflow, for good, once a watcher without resync_on_gap fell
    // behind; kMoved, for good, once the map stopped being served here
    // (EndMap; after the changes queued before it), with the reason in
    // moved_reason().
    Next Wait(std::chrono::milliseconds timeout, v1::MapChange* out);
    // Why the map stopped being served here, once Wait said kMoved.
    std::string moved_reason() const;

   private:
    friend class WatchHub;
    mutable std::mutex mu;
    std::condition_variable cv;
    std::deque<v1::MapChange> queue;
    size_t bytes = 0;  // serialized size of what `queue` holds
    MapId map;
    bool resync_on_gap = false;  // set at Subscribe
    bool closed = false;
    bool overflow = false;  // without resync_on_gap: the stream must end
    bool gap = false;       // with it: the marker is due before `queue`
    std::optional<std::string> moved;  // EndMap's reason
  };

  // `max_queue`: changes buffered per watcher before it overflows (> 0);
  // `max_bytes`: their serialized bytes likewise. `on_freed` (may be
  // empty) is called from the thread that freed the queues, perhaps
  // under the map's write lock, so it must return at once.
  explicit WatchHub(size_t max_queue, size_t max_bytes = 8 << 20,
                    std::function<void()> on_freed = nullptr,
                    size_t release_bytes = 1 << 20)
      : max_queue_(max_queue),
        max_bytes_(max_bytes),
        on_freed_(std::move(on_freed)),
        release_bytes_(release_bytes) {}

  // A new watcher of `map`; Unsubscribe it when the stream ends (that
  // frees its queue; it must not Wait after). With `resync_on_gap` it gets
  // a gap marker instead of an overflow when it falls behind.
  std::shared_ptr<Watcher> Subscribe(const MapId& map,
                                     bool resync_on_gap = false);
  void Unsubscribe(const MapId& map, const std::shared_ptr<Watcher>& w);

  // True when someone watches `map` (lets the listener skip converting).
  bool HasWatchers(const MapId& map) const;
  // Watchers of every map together (metrics).
  int WatcherCount() const;
  void Publish(const MapId& map, const v1::MapChange& change);
  // Delivers a map_deleted change and closes the map's watchers.
  void CloseMap(const MapId& map);
  // Ends the map's watchers, after what they have queued, with `reason`:
  // the map is no longer served here (a replica lost its lease or
  // released it), though it still exists; their streams end UNAVAILABLE
  // so that clients watch again where it is served now.
  void EndMap(const MapId& map, const std::string& reason);
  // Closes every watcher, now and later (server shutting down).
  void Shutdown();

 private:
  // Adds to freed_ the serialized bytes of a queue just freed, and calls
  // on_freed_ once they reach release_bytes_, or with `flush` (no watcher
  // is left) once they are more than 0.
  void NoteFreed(size_t bytes, bool flush);

  const size_t max_queue_;
  const size_t max_bytes_;
  const std::function<void()> on_freed_;
  const size_t release_bytes_;
  std::atomic<size_t> freed_{0};  // since on_freed_ was last called
  mutable std::mutex mu_;         // guards watchers_, shut_down_
  std::map<MapId, std::set<std::shared_ptr<Watcher>>> watchers_;
  bool shut_down_ = false;
};

}  // namespace topomap::server

#endif  // TOPOMAP_SERVER_WATCH_HUB_H_
