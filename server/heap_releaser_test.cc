#include "server/heap_releaser.h"

#include <gtest/gtest.h>

#include <condition_variable>
#include <mutex>
#include <vector>

namespace topomap::server {
namespace {

using Clock = std::chrono::steady_clock;

// Counts releases and when they ran; Wait blocks until there were `n`.
class Releases {
 public:
  std::function<void()> Fn() {
    return [this] {
      std::lock_guard lock(mu_);
      at_.push_back(Clock::now());
      cv_.notify_all();
    };
  }
  std::vector<Clock::time_point> Wait(size_t n) {
    std::unique_lock lock(mu_);
    cv_.wait(lock, [&] { return at_.size() >= n; });
    return at_;
  }

 private:
  std::mutex mu_;
  std::condition_variable cv_;
  std::vector<Clock::time_point> at_;
};

TEST(HeapReleaserTest, RequestsMadeWithinTheIntervalRunOnceWhenItEnds) {
  Releases releases;
  const auto interval = std::chrono::milliseconds(100);
  HeapReleaser releaser(interval, releases.Fn());
  releaser.Request();
  const auto first = releases.Wait(1)[0];
  releaser.Request();
  releaser.Request();
  releaser.Request();
  const auto second = releases.Wait(2)[1];
  EXPECT_GE(second - first, interval);
}

TEST(HeapReleaserTest, APendingRequestIsDroppedAtDestruction) {
  Releases releases;
  {
    HeapReleaser releaser(std::chrono::hours(1), releases.Fn());
    releaser.Request();
    releases.Wait(1);
    releaser.Request();  // waits for the hour; the destructor ends it
  }
  EXPECT_EQ(releases.Wait(1).size(), 1u);
}

TEST(HeapReleaserTest, NothingRunsWithoutARequest) {
  Releases releases;
  { HeapReleaser releaser(std::chrono::milliseconds(0), releases.Fn()); }
  EXPECT_EQ(releases.Wait(0).size(), 0u);
}

TEST(HeapReleaserTest, TrimHeapAndResidentBytesWork) {
  HeapReleaser::TrimHeap();  // must not crash, whatever the allocator
  EXPECT_GT(HeapReleaser::ResidentBytes(), 0);
}

}  // namespace
}  // namespace topomap::server
