#include "server/ingest_queue.h"

namespace topomap::server {

IngestQueue::IngestQueue(InflightLimiter* limiter, int capacity)
    : limiter_(limiter), capacity_(capacity < 1 ? 1 : capacity) {}

IngestQueue::~IngestQueue() {
  // A stream that ended with frames in flight gives its slot back.
  if (in_flight_ > 0 && limiter_ != nullptr) limiter_->Release();
}

bool IngestQueue::Enter() {
  std::lock_guard lock(mu_);
  if (in_flight_ == 0 && limiter_ != nullptr && !limiter_->TryAcquire()) {
    return false;
  }
  ++in_flight_;
  return true;
}

void IngestQueue::Leave() {
  std::lock_guard lock(mu_);
  if (in_flight_ == 0) return;
  if (--in_flight_ == 0 && limiter_ != nullptr) limiter_->Release();
}

bool IngestQueue::Push(std::unique_ptr<PendingFrame>& frame, bool last) {
  std::unique_lock lock(mu_);
  changed_.wait(lock, [&] { return abandoned_ || frames_.size() < capacity_; });
  if (abandoned_) return false;
  frames_.push_back(std::move(frame));
  done_ = done_ || last;
  changed_.notify_all();
  return true;
}

void IngestQueue::Done() {
  std::lock_guard lock(mu_);
  done_ = true;
  changed_.notify_all();
}

std::unique_ptr<PendingFrame> IngestQueue::Pop() {
  std::unique_lock lock(mu_);
  changed_.wait(lock, [&] { return done_ || !frames_.empty(); });
  if (frames_.empty()) return nullptr;
  std::unique_ptr<PendingFrame> frame = std::move(frames_.front());
  frames_.pop_front();
  changed_.notify_all();
  return frame;
}

std::deque<std::unique_ptr<PendingFrame>> IngestQueue::Abandon() {
  std::lock_guard lock(mu_);
  abandoned_ = true;
  changed_.notify_all();
  std::deque<std::unique_ptr<PendingFrame>> left;
  left.swap(frames_);
  return left;
}

bool IngestQueue::reader_done() const {
  std::lock_guard lock(mu_);
  return done_;
}

}  // namespace topomap::server
