#ifndef TOPOMAP_SERVER_HEAP_RELEASER_H_
#define TOPOMAP_SERVER_HEAP_RELEASER_H_

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <mutex>
#include <thread>

namespace topomap::server {

// Gives freed heap back to the system after large frees, such as the
// queues of watchers that left (issue 14 item 4: "memory returns after
// they leave"). glibc keeps freed blocks for reuse, and topomapd keeps up
// to 256 MiB of free heap top on purpose (core/features/allocator_tuning.h),
// so without this a burst of slow watchers leaves the server at its peak
// resident size. A release is glibc's malloc_trim(0), which hands back
// every free page of every arena, holding each arena's lock in turn; so
// it runs on a thread of its own, never on an rpc thread or under the
// map's write lock, and at most once per `min_interval`: a request made
// sooner is kept and runs when the interval ends, and the requests that
// arrive while one is pending are merged into it.
//
// Thread-safe: Request() may be called from any thread, at any time, also
// under other locks (it only takes a mutex of its own and notifies).
class HeapReleaser {
 public:
  // `release` does the work (TrimHeap by default; tests count calls).
  explicit HeapReleaser(std::chrono::milliseconds min_interval,
                        std::function<void()> release = TrimHeap);
  // Stops the thread; a pending request is dropped (the process is
  // stopping or the owner is done).
  ~HeapReleaser();

  HeapReleaser(const HeapReleaser&) = delete;
  HeapReleaser& operator=(const HeapReleaser&) = delete;

  // Asks for a release; returns at once.
  void Request();

  // malloc_trim(0) where the C library is glibc; nothing elsewhere.
  static void TrimHeap();
  // This process's resident bytes (/proc/self/statm); -1 if unknown.
  static int64_t ResidentBytes();

 private:
  void Run();

  const std::chrono::milliseconds min_interval_;
  const std::function<void()> release_;
  std::mutex mu_;  // guards the two below
  std::condition_variable cv_;
  bool pending_ = false;
  bool stopping_ = false;
  std::thread thread_;  // last: starts once the members above exist
};

}  // namespace topomap::server

#endif  // TOPOMAP_SERVER_HEAP_RELEASER_H_
