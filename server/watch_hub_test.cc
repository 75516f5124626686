#include "server/watch_hub.h"

#include <gtest/gtest.h>

#include <thread>

namespace topomap::server {
namespace {

using Next = WatchHub::Watcher::Next;
constexpr std::chrono::milliseconds kShort(10);

v1::MapChange Change(int64_t seq) {
  v1::MapChange c;
  c.set_sequence(seq);
  return c;
}

TEST(WatchHubTest, DeliversInOrderToEveryWatcherOfTheMap) {
  WatchHub hub(16);
  auto a = hub.Subscribe(MapId("m"));
  auto b = hub.Subscribe(MapId("m"));
  auto other = hub.Subscribe(MapId("n"));
  hub.Publish(MapId("m"), Change(1));
  hub.Publish(MapId("m"), Change(2));
  for (auto& w : {a, b}) {
    v1::MapChange c;
    ASSERT_EQ(w->Wait(kShort, &c), Next::kChange);
    EXPECT_EQ(c.sequence(), 1);
    ASSERT_EQ(w->Wait(kShort, &c), Next::kChange);
    EXPECT_EQ(c.sequence(), 2);
    EXPECT_EQ(w->Wait(kShort, &c), Next::kTimeout);
  }
  v1::MapChange c;
  EXPECT_EQ(other->Wait(kShort, &c), Next::kTimeout);
}

// Issue 18: a replica that stops serving a map ends its watchers, after
// what they have queued, with the reason; the map's later watchers, and
// other maps', are not affected.
TEST(WatchHubTest, EndMapDeliversWhatIsQueuedThenSaysWhy) {
  WatchHub hub(16);
  auto w = hub.Subscribe(MapId("m"));
  auto other = hub.Subscribe(MapId("n"));
  hub.Publish(MapId("m"), Change(7));
  hub.EndMap(MapId("m"), "lease lost");
  v1::MapChange c;
  ASSERT_EQ(w->Wait(kShort, &c), Next::kChange);
  EXPECT_EQ(c.sequence(), 7);
  EXPECT_EQ(w->Wait(kShort, &c), Next::kMoved);
  EXPECT_EQ(w->moved_reason(), "lease lost");
  EXPECT_FALSE(hub.HasWatchers(MapId("m")));
  EXPECT_EQ(other->Wait(kShort, &c), Next::kTimeout);
  // A watcher that comes after (the map served here again) is a new one.
  auto again = hub.Subscribe(MapId("m"));
  hub.Publish(MapId("m"), Change(8));
  ASSERT_EQ(again->Wait(kShort, &c), Next::kChange);
  EXPECT_EQ(c.sequence(), 8);
  hub.Unsubscribe(MapId("m"), w);  // after EndMap: harmless
}

TEST(WatchHubTest, OverflowIsReportedNotDropped) {
  WatchHub hub(2);
  auto w = hub.Subscribe(MapId("m"));
  for (int i = 0; i < 3; ++i) hub.Publish(MapId("m"), Change(i));
  v1::MapChange c;
  EXPECT_EQ(w->Wait(kShort, &c), Next::kOverflow);
}

// Issue 14 item 4: the queue was bounded in changes only (100,000 of up
// to ~60 KB each), so watchers that never read grew the server by
// gigabytes. Bounded in bytes too; a reader that keeps up never overflows.
TEST(WatchHubTest, QueueIsBoundedInBytes) {
  v1::MapChange big = Change(1);
  big.set_vehicle_id(std::string(10000, 'v'));
  const size_t size = big.ByteSizeLong();
  WatchHub hub(100000, 5 * size);
  auto slow = hub.Subscribe(MapId("m"));
  auto quick = hub.Subscribe(MapId("m"));
  v1::MapChange c;
  for (int i = 0; i < 50; ++i) {
    hub.Publish(MapId("m"), big);
    ASSERT_EQ(quick->Wait(kShort, &c), Next::kChange) << i;
  }
  EXPECT_EQ(slow->Wait(kShort, &c), Next::kOverflow);
  EXPECT_EQ(quick->Wait(kShort, &c), Next::kTimeout);
}

// Issue 14 item 4, opt-in: a watcher that asked to resync is not ended
// when it falls behind. Its queue is freed, it reads one gap marker, then
// the changes published after the drop, and it can fall behind again.
TEST(WatchHubTest, ResyncOnGapDropsTheQueueAndMarksTheGap) {
  WatchHub hub(2);
  auto resync = hub.Subscribe(MapId("m"), /*resync_on_gap=*/true);
  auto plain = hub.Subscribe(MapId("m"));
  // The third overflows the queue of 2: changes 0-2 are dropped.
  for (int i = 0; i < 3; ++i) hub.Publish(MapId("m"), Change(i));
  hub.Publish(MapId("m"), Change(3));
  hub.Publish(MapId("m"), Change(4));
  v1::MapChange c;
  ASSERT_EQ(resync->Wait(kShort, &c), Next::kChange);
  EXPECT_TRUE(c.gap());
  EXPECT_EQ(c.map_id(), "m");
  EXPECT_EQ(c.sequence(), 0);
  for (int seq : {3, 4}) {
    ASSERT_EQ(resync->Wait(kShort, &c), Next::kChange);
    EXPECT_FALSE(c.gap());
    EXPECT_EQ(c.sequence(), seq);
  }
  EXPECT_EQ(resync->Wait(kShort, &c), Next::kTimeout);
  EXPECT_EQ(plain->Wait(kShort, &c), Next::kOverflow);  // as before

  // Behind twice before reading: one marker covers both drops.
  for (int i = 5; i < 12; ++i) hub.Publish(MapId("m"), Change(i));
  ASSERT_EQ(resync->Wait(kShort, &c), Next::kChange);
  EXPECT_TRUE(c.gap());
  ASSERT_EQ(resync->Wait(kShort, &c), Next::kChange);
  EXPECT_FALSE(c.gap());
  EXPECT_GT(c.sequence(), 5);
}

// The gap frees the bytes too: a resyncing watcher that never reads holds
// at most one queue's worth, however much is published.
TEST(WatchHubTest, ResyncingWatcherStaysWithinItsBytes) {
  v1::MapChange big = Change(1);
  big.set_vehicle_id(std::string(10000, 'v'));
  const size_t size = big.ByteSizeLong();
  WatchHub hub(100000, 5 * size);
  auto slow = hub.Subscribe(MapId("m"), /*resync_on_gap=*/true);
  for (int i = 0; i < 1000; ++i) hub.Publish(MapId("m"), big);
  v1::MapChange c;
  ASSERT_EQ(slow->Wait(kShort, &c), Next::kChange);
  EXPECT_TRUE(c.gap());
  int queued = 0;
  while (slow->Wait(kShort, &c) == Next::kChange) {
    EXPECT_FALSE(c.gap());
    ++queued;
  }
  EXPECT_LE(queued, 5);
}

// Issue 14 item 4, "memory returns after they leave": the queue of a
// watcher that leaves is freed then (not when its last reference goes),
// and so is an overflowed one; each time what was freed reaches
// `release_bytes` the hub says so, for the server to give it back.
TEST(WatchHubTest, FreedQueuesAreReportedOncePerReleaseBytes) {
  v1::MapChange big = Change(1);
  big.set_vehicle_id(std::string(1000, 'v'));
  const size_t size = big.ByteSizeLong();
  int reports = 0;
  WatchHub hub(
      10, 100 * size, [&] { ++reports; }, 15 * size);
  // Another map's watcher stays throughout, so only the threshold counts.
  auto stays = hub.Subscribe(MapId("n"));
  auto a = hub.Subscribe(MapId("m"));
  auto b = hub.Subscribe(MapId("m"));
  for (int i = 0; i < 8; ++i) hub.Publish(MapId("m"), big);
  hub.Unsubscribe(MapId("m"), a);  // 8 freed: not yet
  EXPECT_EQ(reports, 0);
  v1::MapChange c;
  EXPECT_EQ(a->Wait(kShort, &c), Next::kTimeout);  // its queue is empty
  hub.Unsubscribe(MapId("m"), b);                  // 16 >= 15
  EXPECT_EQ(reports, 1);

  // The count starts again at 0 with each report. An overflow frees the
  // 10 queued.
  auto slow = hub.Subscribe(MapId("m"));
  for (int i = 0; i < 11; ++i) hub.Publish(MapId("m"), big);
  EXPECT_EQ(slow->Wait(kShort, &c), Next::kOverflow);
  EXPECT_EQ(reports, 1);              // 10 < 15
  hub.Unsubscribe(MapId("m"), slow);  // nothing more to free
  auto d = hub.Subscribe(MapId("m"));
  for (int i = 0; i < 5; ++i) hub.Publish(MapId("m"), big);
  hub.Unsubscribe(MapId("m"), d);  // 10 + 5
  EXPECT_EQ(reports, 2);

  // The last watcher of all leaving reports whatever was freed since.
  auto e = hub.Subscribe(MapId("m"));
  hub.Publish(MapId("m"), big);
  hub.Unsubscribe(MapId("m"), e);  // 1 < 15, but "n" is still watched
  EXPECT_EQ(reports, 2);
  hub.Unsubscribe(MapId("n"), stays);  // none left
  EXPECT_EQ(reports, 3);
  auto f = hub.Subscribe(MapId("m"));
  hub.Unsubscribe(MapId("m"), f);  // none left, but nothing was freed
  EXPECT_EQ(reports, 3);
}

TEST(WatchHubTest, CloseMapSendsDeletionThenCloses) {
  WatchHub hub(4);
  auto w = hub.Subscribe(MapId("m"));
  EXPECT_TRUE(hub.HasWatchers(MapId("m")));
  hub.CloseMap(MapId("m"));
  EXPECT_FALSE(hub.HasWatchers(MapId("m")));
  v1::MapChange c;
  ASSERT_EQ(w->Wait(kShort, &c), Next::kChange);
  EXPECT_TRUE(c.map_deleted());
  EXPECT_EQ(w->Wait(kShort, &c), Next::kClosed);
}

TEST(WatchHubTest, ShutdownWakesAWaitingWatcher) {
  WatchHub hub(4);
  auto w = hub.Subscribe(MapId("m"));
  std::thread t([&] { hub.Shutdown(); });
  v1::MapChange c;
  EXPECT_EQ(w->Wait(std::chrono::seconds(30), &c), Next::kClosed);
  t.join();
  EXPECT_EQ(hub.Subscribe(MapId("m"))->Wait(kShort, &c), Next::kClosed);
}

}  // namespace
}  // namespace topomap::server
