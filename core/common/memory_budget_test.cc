#include "core/common/memory_budget.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <atomic>
#include <thread>
#include <vector>

namespace topomap {
namespace {

using ::testing::HasSubstr;

constexpr int64_t kMiB = 1 << 20;

TEST(MemoryBudgetTest, ReservesWhatFitsAndGivesItBack) {
  MemoryBudget budget(100 * kMiB);
  auto a = budget.TryReserve(60 * kMiB, "frame a");
  ASSERT_TRUE(a.ok()) << a.status();
  EXPECT_EQ(a->bytes(), 60 * kMiB);
  EXPECT_EQ(budget.used(), 60 * kMiB);

  auto b = budget.TryReserve(50 * kMiB, "frame b");
  ASSERT_FALSE(b.ok());
  EXPECT_EQ(b.status().code(), absl::StatusCode::kResourceExhausted);
  EXPECT_THAT(b.status().message(), HasSubstr("frame b needs 50 MiB"));
  EXPECT_THAT(b.status().message(),
              HasSubstr("60 of the 100 MiB of the budget are in use"));
  EXPECT_THAT(b.status().message(), HasSubstr("retry later"));
  EXPECT_EQ(budget.used(), 60 * kMiB);  // a refusal holds nothing

  auto c = budget.TryReserve(40 * kMiB, "frame c");  // exactly the rest
  ASSERT_TRUE(c.ok()) << c.status();
  EXPECT_EQ(budget.used(), 100 * kMiB);

  a->Release();
  a->Release();  // idempotent
  EXPECT_EQ(budget.used(), 40 * kMiB);
  { MemoryBudget::Reservation moved = *std::move(c); }
  EXPECT_EQ(budget.used(), 0);
}

TEST(MemoryBudgetTest, MoreThanTheWholeBudgetSaysARetryCannotHelp) {
  MemoryBudget budget(2048 * kMiB, "the perception memory budget");
  auto r = budget.TryReserve(int64_t{4096} * 4096 * 274, "a 4096 x 4096 frame");
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), absl::StatusCode::kResourceExhausted);
  EXPECT_THAT(r.status().message(),
              HasSubstr("a 4096 x 4096 frame needs 4384 MiB, more than all "
                        "of the perception memory budget (2048 MiB)"));
  EXPECT_EQ(budget.used(), 0);
}

TEST(MemoryBudgetTest, MoveAssignmentReleasesWhatWasHeld) {
  MemoryBudget budget(10);
  auto a = budget.TryReserve(4, "a");
  auto b = budget.TryReserve(5, "b");
  ASSERT_TRUE(a.ok() && b.ok());
  *a = *std::move(b);
  EXPECT_EQ(budget.used(), 5);
  EXPECT_EQ(a->bytes(), 5);
}

// However many threads race for it, no more is ever reserved than the
// capacity, and everything comes back.
TEST(MemoryBudgetTest, ConcurrentReservationsNeverExceedTheCapacity) {
  constexpr int64_t kCapacity = 10;
  MemoryBudget budget(kCapacity);
  std::atomic<int64_t> held{0}, peak{0};
  std::atomic<int> granted{0}, refused{0};
  std::vector<std::thread> threads;
  for (int t = 0; t < 8; ++t) {
    threads.emplace_back([&] {
      for (int i = 0; i < 2000; ++i) {
        auto r = budget.TryReserve(3, "x");
        if (!r.ok()) {
          ++refused;
          continue;
        }
        ++granted;
        const int64_t now = held.fetch_add(3) + 3;
        int64_t p = peak.load();
        while (now > p && !peak.compare_exchange_weak(p, now)) {
        }
        held.fetch_sub(3);
      }
    });
  }
  for (auto& t : threads) t.join();
  EXPECT_LE(peak.load(), 9);  // three reservations of 3 fit in 10
  EXPECT_GT(granted.load(), 0);
  EXPECT_EQ(granted.load() + refused.load(), 8 * 2000);
  EXPECT_EQ(budget.used(), 0);
}

}  // namespace
}  // namespace topomap
