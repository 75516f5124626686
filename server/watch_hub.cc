#include "server/watch_hub.h"

namespace topomap::server {

WatchHub::Watcher::Next WatchHub::Watcher::Wait(
    std::chrono::milliseconds timeout, v1::MapChange* out) {
  std::unique_lock lock(mu);
  cv.wait_for(lock, timeout, [&] {
    return !queue.empty() || closed || overflow || gap || moved.has_value();
  });
  if (overflow) return Next::kOverflow;
  if (gap) {
    gap = false;
    out->Clear();
    out->set_map_id(map.value());
    out->set_gap(true);
    return Next::kChange;
  }
  if (!queue.empty()) {
    *out = std::move(queue.front());
    queue.pop_front();
    const size_t size = out->ByteSizeLong();
    bytes = bytes > size ? bytes - size : 0;
    return Next::kChange;
  }
  if (moved) return Next::kMoved;
  return closed ? Next::kClosed : Next::kTimeout;
}

std::string WatchHub::Watcher::moved_reason() const {
  std::lock_guard lock(mu);
  return moved.value_or("");
}

std::shared_ptr<WatchHub::Watcher> WatchHub::Subscribe(const MapId& map,
                                                       bool resync_on_gap) {
  auto w = std::make_shared<Watcher>();
  w->map = map;
  w->resync_on_gap = resync_on_gap;
  std::lock_guard lock(mu_);
  if (shut_down_) {
    w->closed = true;
  } else {
    watchers_[map].insert(w);
  }
  return w;
}

void WatchHub::Unsubscribe(const MapId& map,
                           const std::shared_ptr<Watcher>& w) {
  bool last = false;
  {
    std::lock_guard lock(mu_);
    auto it = watchers_.find(map);
    if (it != watchers_.end()) {
      it->second.erase(w);
      if (it->second.empty()) watchers_.erase(it);
    }
    last = watchers_.empty();
  }
  // Free what it never read now, not whenever its last reference goes,
  // so that on_freed_ comes after the memory is back with the allocator.
  size_t bytes = 0;
  {
    std::deque<v1::MapChange> queue;
    std::lock_guard wl(w->mu);
    queue.swap(w->queue);
    bytes = w->bytes;
    w->bytes = 0;
  }
  NoteFreed(bytes, last);
}

void WatchHub::NoteFreed(size_t bytes, bool flush) {
  if (!on_freed_) return;
  size_t total = freed_.fetch_add(bytes) + bytes;
  if (total == 0 || (total < release_bytes_ && !flush)) return;
  // One caller of those that cross the threshold together resets it.
  if (freed_.compare_exchange_strong(total, 0)) on_freed_();
}

bool WatchHub::HasWatchers(const MapId& map) const {
  std::lock_guard lock(mu_);
  return watchers_.count(map) > 0;
}

void WatchHub::Publish(const MapId& map, const v1::MapChange& change) {
  const size_t size = change.ByteSizeLong();
  size_t freed = 0;
  {
    std::lock_guard lock(mu_);
    auto it = watchers_.find(map);
    if (it == watchers_.end()) return;
    for (const auto& w : it->second) {
      std::lock_guard wl(w->mu);
      if (w->closed || w->overflow) continue;
      if (w->queue.size() >= max_queue_ || w->bytes + size > max_bytes_) {
        // This change is dropped with the queue: a watcher that resyncs
        // re-reads the map, which has it.
        (w->resync_on_gap ? w->gap : w->overflow) = true;
        std::deque<v1::MapChange>().swap(w->queue);  // frees it now
        freed += w->bytes;
        w->bytes = 0;
      } else {
        w->queue.push_back(change);
        w->bytes += size;
      }
      w->cv.notify_one();
    }
  }
  NoteFreed(freed, /*flush=*/false);
}

void WatchHub::CloseMap(const MapId& map) {
  v1::MapChange gone;
  gone.set_map_id(map.value());
  gone.set_map_deleted(true);
  std::lock_guard lock(mu_);
  auto it = watchers_.find(map);
  if (it == watchers_.end()) return;
  for (const auto& w : it->second) {
    std::lock_guard wl(w->mu);
    // The deletion notice goes through even to a full queue: it is the
    // last thing the watcher will receive.
    w->queue.push_back(gone);
    w->closed = true;
    w->cv.notify_one();
  }
  watchers_.erase(it);
}

void WatchHub::EndMap(const MapId& map, const std::string& reason) {
  std::lock_guard lock(mu_);
  auto it = watchers_.find(map);
  if (it == watchers_.end()) return;
  for (const auto& w : it->second) {
    std::lock_guard wl(w->mu);
    w->moved = reason;
    w->cv.notify_one();
  }
  watchers_.erase(it);
}

void WatchHub::Shutdown() {
  std::lock_guard lock(mu_);
  shut_down_ = true;
  for (auto& [map, set] : watchers_) {
    for (const auto& w : set) {
      std::lock_guard wl(w->mu);
      w->closed = true;
      w->cv.notify_one();
    }
  }
  watchers_.clear();
}

int WatchHub::WatcherCount() const {
  std::lock_guard lock(mu_);
  size_t n = 0;
  for (const auto& [map, set] : watchers_) n += set.size();
  return static_cast<int>(n);
}

}  // namespace topomap::server
