#ifndef TOPOMAP_SERVER_INGEST_QUEUE_H_
#define TOPOMAP_SERVER_INGEST_QUEUE_H_

#include <condition_variable>
#include <deque>
#include <memory>
#include <mutex>
#include <optional>

#include "absl/status/status.h"
#include "core/engine/map_engine.h"
#include "server/call_scope.h"
#include "server/service_context.h"

namespace topomap::server {

// One frame of an ingest call between the engine's Prepare and Commit.
struct PendingFrame {
  std::unique_ptr<CallScope> call;  // logs the frame when destroyed
  int64_t sequence = 0;
  // Not OK: the frame failed before its commit (the ack carries this).
  absl::Status status;
  std::optional<engine::MapEngine::PreparedFrame> prepared;
  // The map's API world frame, which the result is given in.
  engine::ApiFrame world = engine::ApiFrame::kImage;
  // Counted in flight (IngestQueue::Enter, or a slot of the limiter for
  // IngestFrame): to be given back after the commit.
  bool entered = false;
};

// The frames of one IngestStream between its reader thread, which reads and
// prepares (decodes, runs SIFT), and its writer thread, which commits in
// order and acknowledges. With the next frame perceived while the previous
// one is applied, one vehicle uses two cores.
//
// The in-flight limit counts streams, not frames: a stream takes one slot
// of the server's InflightLimiter while it has frames in flight, so its own
// read-ahead never makes it refuse its own frames.
//
// Thread-safe; meant for exactly one reader and one writer thread.
class IngestQueue {
 public:
  // `limiter` may be null (no limit). `capacity` >= 1 frames wait at most.
  IngestQueue(InflightLimiter* limiter, int capacity);
  ~IngestQueue();

  IngestQueue(const IngestQueue&) = delete;
  IngestQueue& operator=(const IngestQueue&) = delete;

  // Reader: one more frame in flight. False when it would take a new slot
  // of the limiter and none is free (the frame is then refused).
  bool Enter();
  // Reader: queues a frame (moving from `frame`), waiting while `capacity`
  // frames wait; with `last`, also Done() in the same step, so the writer
  // never sees the reader's last frame without knowing it is the last.
  // False, with `frame` left as it was, once the writer called Abandon().
  bool Push(std::unique_ptr<PendingFrame>& frame, bool last = false);
  // Reader: no more frames will come.
  void Done();

  // Writer: the next frame in order, waiting for one; null once the reader
  // is Done() and every frame was taken.
  std::unique_ptr<PendingFrame> Pop();
  // Writer: one frame that Entered is no longer in flight.
  void Leave();
  // Writer: it stops taking frames; Push() refuses from now on and the
  // frames still queued are returned (to be finished with a status).
  std::deque<std::unique_ptr<PendingFrame>> Abandon();
  // Whether the reader called Done().
  bool reader_done() const;

 private:
  InflightLimiter* const limiter_;
  const size_t capacity_;
  mutable std::mutex mu_;
  std::condition_variable changed_;
  std::deque<std::unique_ptr<PendingFrame>> frames_;  // guarded by mu_
  int in_flight_ = 0;                                 // guarded by mu_
  bool done_ = false;                                 // guarded by mu_
  bool abandoned_ = false;                            // guarded by mu_
};

}  // namespace topomap::server

#endif  // TOPOMAP_SERVER_INGEST_QUEUE_H_
