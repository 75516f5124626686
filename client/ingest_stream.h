#ifndef TOPOMAP_CLIENT_INGEST_STREAM_H_
#define TOPOMAP_CLIENT_INGEST_STREAM_H_

#include <grpcpp/grpcpp.h>

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "absl/status/status.h"
#include "topomap/v1/topomap.grpc.pb.h"

namespace topomap::client {

namespace v1 = ::topomap::v1;

struct IngestStreamOptions {
  // Frames sent and not yet acknowledged, at most; Write() blocks while
  // this many are in flight. >= 1.
  int window = 8;
  // Deadline of the whole stream, reconnections included, from Open;
  // 0 = none (Cancel() still stops it).
  std::chrono::milliseconds deadline{0};
  // A broken stream is reopened this many times in a row without an ack
  // in between (>= 0), waiting initial_backoff, then twice as long each
  // time, at most max_backoff. An ack resets both.
  int max_retries = 8;
  std::chrono::milliseconds initial_backoff{100};
  std::chrono::milliseconds max_backoff{5000};
  // Frames in flight and no ack for this long: the stream ends with
  // DEADLINE_EXCEEDED (final, like a unary call's deadline); 0 = no limit.
  std::chrono::milliseconds ack_timeout{0};

  absl::Status Validate() const;
};

// What the server said about one frame.
struct FrameAck {
  int64_t run = 0;
  int64_t sequence = 0;
  // The frame's own outcome: OK (then `result` is set; `result.duplicate`
  // when it was already ingested, e.g. resent after a reconnection), or the
  // server's error for this frame alone (INVALID_ARGUMENT for a bad image,
  // FAILED_PRECONDITION for a sequence out of order, ...). Final: the frame
  // is not resent, and the frames after it go on.
  absl::Status status;
  v1::IngestResult result;
};

// How a stream ended (Finish).
struct IngestStreamSummary {
  int64_t acknowledged = 0;  // frames with an ack, errors included
  int64_t errors = 0;        // of them, acks with a non-OK status
  int64_t duplicates = 0;    // of them, OK acks with result.duplicate
  int64_t reconnects = 0;    // streams reopened after a break
  // Frames written and never acknowledged (Finish's status says why), in
  // order: each may or may not have been committed; resending them is
  // safe (an ingested one comes back as a duplicate).
  std::vector<v1::Frame> unacknowledged;
};

// One MappingService.IngestStream of frames into one map, kept alive
// across breaks. Frames go out in order with at most `window` of them in
// flight; each gets exactly one FrameAck, in the order written.
//
// When the stream breaks (UNAVAILABLE: the server restarted, was killed or
// shut down, or the network failed; RESOURCE_EXHAUSTED: the server's
// stream caps; CANCELLED by the server: its shutdown or idle limit) it is
// reopened with backoff and every frame not yet acknowledged is sent
// again, in order. A stream is open only while frames are unacknowledged. That
// is safe because the server keys frames by vehicle, run and sequence: a resent
// frame it had already committed is answered with its stored result and
// `duplicate` set, and changes nothing. So after a successful Finish every
// written frame is acknowledged and stored exactly once. Any other end of the
// stream with frames unacknowledged (UNAUTHENTICATED, PERMISSION_DENIED,
// DEADLINE_EXCEEDED, Cancel(), or the retries used up) is final: Write and
// Finish return it.
//
// Threading: Write, Finish and the destructor are called from one thread
// at a time; `on_ack` runs on that thread, inside Write or Finish, never
// concurrently. Cancel() may be called from any thread. Inside, one thread
// writes to the stream and one reads its acks.
class IngestStream {
 public:
  using AckCallback = std::function<void(const FrameAck&)>;

  // Use TopomapClient::OpenIngestStream. `metadata` is added to every
  // attempt's context (the bearer token).
  IngestStream(std::shared_ptr<grpc::Channel> channel, std::string map_id,
               std::vector<std::pair<std::string, std::string>> metadata,
               const IngestStreamOptions& options, AckCallback on_ack);
  // Cancels a stream that was not finished and waits for its threads.
  ~IngestStream();
  IngestStream(const IngestStream&) = delete;
  IngestStream& operator=(const IngestStream&) = delete;

  // Queues `frame` (its vehicle, run and sequence as the server wants
  // them), blocking while `window` frames are in flight, and delivers the
  // acks that arrived meanwhile. OK once queued; otherwise the stream's
  // final status (the frame is not queued), FailedPrecondition after
  // Finish.
  absl::Status Write(v1::Frame frame);

  // No more frames: waits until every frame written is acknowledged (or
  // the stream ends for good), delivering their acks. OK when every frame
  // got its ack (a frame's own error included); otherwise the status that
  // ended the stream, and `summary->unacknowledged` holds the frames that
  // got none. `summary` may be null. Call once.
  absl::Status Finish(IngestStreamSummary* summary = nullptr);

  // Stops the stream from any thread: pending and later Write/Finish
  // return CANCELLED. Frames already sent may still be committed.
  void Cancel();

 private:
  struct Pending {
    v1::IngestFrameRequest request;
    std::chrono::steady_clock::time_point sent_at;  // on this attempt
  };

  void Run();  // the writer thread: attempts until done or final
  // One stream attempt; its final gRPC status. `progress` is set when at
  // least one ack arrived.
  grpc::Status Attempt(bool* progress);
  void Reader(
      grpc::ClientReaderWriter<v1::IngestFrameRequest, v1::IngestAck>* stream,
      bool* progress, grpc::Status* error);
  void DeliverAcks(std::unique_lock<std::mutex>& lock);
  // Called without mu_: waits `backoff`, or less once a lost connection is
  // back, or until Cancel().
  void WaitBeforeReopening(std::chrono::milliseconds backoff);

  const std::shared_ptr<grpc::Channel> channel_;
  const std::unique_ptr<v1::MappingService::Stub> stub_;
  const std::string map_id_;
  const std::vector<std::pair<std::string, std::string>> metadata_;
  const IngestStreamOptions options_;
  const AckCallback on_ack_;
  std::chrono::system_clock::time_point deadline_;  // max() = none

  std::mutex mu_;
  std::condition_variable changed_;
  // Frames written and not acknowledged, in order (guarded by mu_).
  std::deque<Pending> pending_;
  size_t sent_ = 0;              // of pending_, written on the current attempt
  std::deque<FrameAck> acks_;    // received, not yet delivered
  bool closing_ = false;         // Finish was called
  bool attempt_broken_ = false;  // the current attempt's reader ended
  bool done_ = false;            // Run returned
  bool cancelled_ = false;
  std::chrono::steady_clock::time_point last_ack_;
  absl::Status final_;                  // set when done_ with an error
  grpc::ClientContext* ctx_ = nullptr;  // the current attempt's
  IngestStreamSummary summary_;
  std::thread thread_;
};

}  // namespace topomap::client

#endif  // TOPOMAP_CLIENT_INGEST_STREAM_H_
