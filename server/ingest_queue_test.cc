#include "server/ingest_queue.h"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <thread>

namespace topomap::server {
namespace {

std::unique_ptr<PendingFrame> Frame(int64_t sequence) {
  auto f = std::make_unique<PendingFrame>();
  f->sequence = sequence;
  return f;
}

TEST(IngestQueueTest, FramesComeOutInOrderThenNull) {
  IngestQueue queue(nullptr, 4);
  for (int64_t s : {3, 4, 5}) {
    auto f = Frame(s);
    ASSERT_TRUE(queue.Push(f));
    EXPECT_EQ(f, nullptr);  // moved into the queue
  }
  queue.Done();
  EXPECT_TRUE(queue.reader_done());
  for (int64_t s : {3, 4, 5}) {
    auto f = queue.Pop();
    ASSERT_NE(f, nullptr);
    EXPECT_EQ(f->sequence, s);
  }
  EXPECT_EQ(queue.Pop(), nullptr);
}

TEST(IngestQueueTest, TheLastFrameEndsTheReaderWithIt) {
  IngestQueue queue(nullptr, 2);
  auto f = Frame(9);
  ASSERT_TRUE(queue.Push(f, /*last=*/true));
  // Done in the same step: the writer knows no Read() is pending.
  EXPECT_TRUE(queue.reader_done());
  auto popped = queue.Pop();
  ASSERT_NE(popped, nullptr);
  EXPECT_EQ(popped->sequence, 9);
  EXPECT_EQ(queue.Pop(), nullptr);
}

TEST(IngestQueueTest, AStreamTakesOneSlotWhateverItsReadAhead) {
  InflightLimiter limiter(1);
  IngestQueue a(&limiter, 2), b(&limiter, 2);
  // Stream a's frames in flight share its one slot.
  EXPECT_TRUE(a.Enter());
  EXPECT_TRUE(a.Enter());
  EXPECT_TRUE(a.Enter());
  // Another stream finds the limit taken.
  EXPECT_FALSE(b.Enter());
  a.Leave();
  a.Leave();
  EXPECT_FALSE(b.Enter());  // a still has a frame in flight
  a.Leave();
  EXPECT_TRUE(b.Enter());  // a gave its slot back
  EXPECT_FALSE(a.Enter());
  b.Leave();
  EXPECT_TRUE(limiter.TryAcquire());  // nothing leaked
  limiter.Release();
}

TEST(IngestQueueTest, EndingWithFramesInFlightGivesTheSlotBack) {
  InflightLimiter limiter(1);
  {
    IngestQueue queue(&limiter, 1);
    ASSERT_TRUE(queue.Enter());
    EXPECT_FALSE(limiter.TryAcquire());
  }
  EXPECT_TRUE(limiter.TryAcquire());
  limiter.Release();
}

TEST(IngestQueueTest, PushWaitsWhileFull) {
  IngestQueue queue(nullptr, 1);
  auto first = Frame(0);
  ASSERT_TRUE(queue.Push(first));
  std::atomic<bool> second_queued{false};
  std::thread reader([&] {
    auto second = Frame(1);
    EXPECT_TRUE(queue.Push(second));
    second_queued = true;
  });
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  EXPECT_FALSE(second_queued);  // still waiting for room
  auto popped = queue.Pop();
  ASSERT_NE(popped, nullptr);
  EXPECT_EQ(popped->sequence, 0);
  reader.join();
  EXPECT_TRUE(second_queued);
  auto next = queue.Pop();
  ASSERT_NE(next, nullptr);
  EXPECT_EQ(next->sequence, 1);
}

TEST(IngestQueueTest, AbandonReturnsTheQueuedFramesAndRefusesMore) {
  IngestQueue queue(nullptr, 1);
  auto f = Frame(7);
  ASSERT_TRUE(queue.Push(f));
  // A reader waiting for room is released by Abandon, its frame kept.
  std::atomic<bool> refused{false};
  std::unique_ptr<PendingFrame> kept;
  std::thread reader([&] {
    auto g = Frame(8);
    refused = !queue.Push(g);
    kept = std::move(g);
  });
  std::this_thread::sleep_for(std::chrono::milliseconds(50));
  auto left = queue.Abandon();
  reader.join();
  ASSERT_EQ(left.size(), 1u);
  EXPECT_EQ(left.front()->sequence, 7);
  EXPECT_TRUE(refused);
  ASSERT_NE(kept, nullptr);
  EXPECT_EQ(kept->sequence, 8);
}

}  // namespace
}  // namespace topomap::server
