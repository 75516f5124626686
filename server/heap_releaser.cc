#include "server/heap_releaser.h"

#include <unistd.h>

#include <cstdlib>  // defines __GLIBC__ on glibc
#include <fstream>

#if defined(__GLIBC__)
#include <malloc.h>
#endif

namespace topomap::server {

HeapReleaser::HeapReleaser(std::chrono::milliseconds min_interval,
                           std::function<void()> release)
    : min_interval_(min_interval),
      release_(std::move(release)),
      thread_([this] { Run(); }) {}

HeapReleaser::~HeapReleaser() {
  {
    std::lock_guard lock(mu_);
    stopping_ = true;
  }
  cv_.notify_one();
  thread_.join();
}

void HeapReleaser::Request() {
  {
    std::lock_guard lock(mu_);
    pending_ = true;
  }
  cv_.notify_one();
}

void HeapReleaser::TrimHeap() {
#if defined(__GLIBC__)
  malloc_trim(0);
#endif
}

int64_t HeapReleaser::ResidentBytes() {
  std::ifstream statm("/proc/self/statm");
  int64_t size = 0, resident = 0;
  if (!(statm >> size >> resident)) return -1;
  return resident * sysconf(_SC_PAGESIZE);
}

void HeapReleaser::Run() {
  std::unique_lock lock(mu_);
  // So that the first request runs at once.
  auto next_allowed = std::chrono::steady_clock::now() - min_interval_;
  while (true) {
    cv_.wait(lock, [&] { return pending_ || stopping_; });
    if (stopping_) return;
    // Wait out the interval since the last release; requests meanwhile
    // only set pending_ again.
    if (cv_.wait_until(lock, next_allowed, [&] { return stopping_; })) {
      return;
    }
    pending_ = false;
    lock.unlock();
    release_();
    lock.lock();
    next_allowed = std::chrono::steady_clock::now() + min_interval_;
  }
}

}  // namespace topomap::server
