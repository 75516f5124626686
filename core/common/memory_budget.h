#ifndef TOPOMAP_CORE_COMMON_MEMORY_BUDGET_H_
#define TOPOMAP_CORE_COMMON_MEMORY_BUDGET_H_

#include <cstdint>
#include <mutex>
#include <string>
#include <utility>

#include "absl/status/statusor.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/string_view.h"

namespace topomap {

// A number of bytes that callers reserve before they allocate and give back
// when they are done, so that work whose memory grows with its input (an
// image decoded and run through SIFT) is refused up front instead of taking
// the machine's memory. It counts, it does not allocate: it holds only as
// far as every large allocation reserves first.
//
// Never blocks: a reservation that does not fit now is refused at once
// (ResourceExhausted), so a flood of requests costs nothing but refusals.
//
// Thread-safe: every method may be called from any thread. The budget must
// outlive its reservations.
class MemoryBudget {
 public:
  // Bytes held until destroyed (or moved from). Move-only.
  class Reservation {
   public:
    Reservation() = default;
    Reservation(Reservation&& other) noexcept
        : budget_(std::exchange(other.budget_, nullptr)),
          bytes_(std::exchange(other.bytes_, 0)) {}
    Reservation& operator=(Reservation&& other) noexcept {
      if (this != &other) {
        Release();
        budget_ = std::exchange(other.budget_, nullptr);
        bytes_ = std::exchange(other.bytes_, 0);
      }
      return *this;
    }
    Reservation(const Reservation&) = delete;
    Reservation& operator=(const Reservation&) = delete;
    ~Reservation() { Release(); }

    int64_t bytes() const { return bytes_; }
    // Gives the bytes back now (idempotent).
    void Release() {
      if (budget_ != nullptr) budget_->Give(bytes_);
      budget_ = nullptr;
      bytes_ = 0;
    }

   private:
    friend class MemoryBudget;
    Reservation(MemoryBudget* budget, int64_t bytes)
        : budget_(budget), bytes_(bytes) {}
    MemoryBudget* budget_ = nullptr;
    int64_t bytes_ = 0;
  };

  // `capacity`: bytes that may be reserved at once, >= 0. `name` says what
  // the budget is in refusals ("the perception memory budget").
  explicit MemoryBudget(int64_t capacity, std::string name = "the budget")
      : capacity_(capacity), name_(std::move(name)) {}
  MemoryBudget(const MemoryBudget&) = delete;
  MemoryBudget& operator=(const MemoryBudget&) = delete;

  // Reserves `bytes` (>= 0) if they fit beside what is reserved now.
  // ResourceExhausted otherwise, the message naming `what` (e.g. "a 4096 x
  // 4096 frame"), the bytes asked for, those in use, the capacity and the
  // budget's name, and saying whether a retry can succeed (it cannot when
  // `bytes` exceeds the capacity).
  absl::StatusOr<Reservation> TryReserve(int64_t bytes,
                                         absl::string_view what) {
    if (bytes < 0) bytes = 0;
    std::lock_guard lock(mu_);
    if (bytes > capacity_) {
      return absl::ResourceExhaustedError(
          absl::StrCat(what, " needs ", Mib(bytes), " MiB, more than all of ",
                       name_, " (", Mib(capacity_), " MiB)"));
    }
    if (bytes > capacity_ - used_) {
      return absl::ResourceExhaustedError(absl::StrCat(
          what, " needs ", Mib(bytes), " MiB and ", Mib(used_), " of the ",
          Mib(capacity_), " MiB of ", name_, " are in use; retry later"));
    }
    used_ += bytes;
    return Reservation(this, bytes);
  }

  int64_t capacity() const { return capacity_; }
  // Bytes reserved now.
  int64_t used() const {
    std::lock_guard lock(mu_);
    return used_;
  }

 private:
  // Whole MiB, rounded up, so that a small ask never reads as "0 MiB".
  static int64_t Mib(int64_t bytes) { return (bytes + (1 << 20) - 1) >> 20; }
  void Give(int64_t bytes) {
    std::lock_guard lock(mu_);
    used_ -= bytes;
  }

  const int64_t capacity_;
  const std::string name_;
  mutable std::mutex mu_;
  int64_t used_ = 0;  // guarded by mu_
};

}  // namespace topomap

#endif  // TOPOMAP_CORE_COMMON_MEMORY_BUDGET_H_
