#include "client/ingest_stream.h"

#include <algorithm>

#include "absl/strings/str_cat.h"

namespace topomap::client {
namespace {

// A broken stream worth reopening: the server or the network went away
// (UNAVAILABLE), the server's stream caps were full (RESOURCE_EXHAUSTED), or
// the server cancelled it (shutdown, --stream-idle-seconds; the caller's
// own Cancel() never gets here).
bool Reopens(const grpc::Status& s) {
  return s.error_code() == grpc::StatusCode::UNAVAILABLE ||
         s.error_code() == grpc::StatusCode::RESOURCE_EXHAUSTED ||
         s.error_code() == grpc::StatusCode::CANCELLED;
}

absl::Status ToAbsl(const grpc::Status& s) {
  if (s.ok()) return absl::OkStatus();
  return absl::Status(static_cast<absl::StatusCode>(s.error_code()),
                      s.error_message());
}

}  // namespace

absl::Status IngestStreamOptions::Validate() const {
  if (window < 1) return absl::InvalidArgumentError("window: must be >= 1");
  if (deadline.count() < 0) {
    return absl::InvalidArgumentError("deadline: must be >= 0");
  }
  if (max_retries < 0) {
    return absl::InvalidArgumentError("max_retries: must be >= 0");
  }
  if (initial_backoff.count() < 0 || max_backoff < initial_backoff) {
    return absl::InvalidArgumentError(
        "initial_backoff, max_backoff: need 0 <= initial_backoff <= "
        "max_backoff");
  }
  if (ack_timeout.count() < 0) {
    return absl::InvalidArgumentError("ack_timeout: must be >= 0");
  }
  return absl::OkStatus();
}

IngestStream::IngestStream(
    std::shared_ptr<grpc::Channel> channel, std::string map_id,
    std::vector<std::pair<std::string, std::string>> metadata,
    const IngestStreamOptions& options, AckCallback on_ack)
    : channel_(std::move(channel)),
      stub_(v1::MappingService::NewStub(channel_)),
      map_id_(std::move(map_id)),
      metadata_(std::move(metadata)),
      options_(options),
      on_ack_(std::move(on_ack)),
      deadline_(options.deadline.count() > 0
                    ? std::chrono::system_clock::now() + options.deadline
                    : std::chrono::system_clock::time_point::max()) {
  thread_ = std::thread(&IngestStream::Run, this);
}

IngestStream::~IngestStream() {
  {
    std::lock_guard<std::mutex> l(mu_);
    if (!done_) {
      cancelled_ = true;
      if (ctx_ != nullptr) ctx_->TryCancel();
    }
    closing_ = true;
    changed_.notify_all();
  }
  if (thread_.joinable()) thread_.join();
}

void IngestStream::Cancel() {
  std::lock_guard<std::mutex> l(mu_);
  if (done_) return;
  cancelled_ = true;
  if (ctx_ != nullptr) ctx_->TryCancel();
  changed_.notify_all();
}

void IngestStream::DeliverAcks(std::unique_lock<std::mutex>& lock) {
  while (!acks_.empty()) {
    std::deque<FrameAck> ready;
    ready.swap(acks_);
    lock.unlock();
    if (on_ack_) {
      for (const FrameAck& a : ready) on_ack_(a);
    }
    lock.lock();
  }
}

absl::Status IngestStream::Write(v1::Frame frame) {
  std::unique_lock<std::mutex> lock(mu_);
  if (closing_) {
    return absl::FailedPreconditionError("IngestStream: Write after Finish");
  }
  for (;;) {
    DeliverAcks(lock);
    if (cancelled_) return absl::CancelledError("ingest stream cancelled");
    if (done_) return final_;
    if (pending_.size() < static_cast<size_t>(options_.window)) break;
    changed_.wait(lock);
  }
  Pending p;
  p.request.set_map_id(map_id_);
  *p.request.mutable_frame() = std::move(frame);
  pending_.push_back(std::move(p));
  changed_.notify_all();
  return absl::OkStatus();
}

absl::Status IngestStream::Finish(IngestStreamSummary* summary) {
  std::unique_lock<std::mutex> lock(mu_);
  closing_ = true;
  changed_.notify_all();
  for (;;) {
    DeliverAcks(lock);
    if (done_ && acks_.empty()) break;
    changed_.wait(lock);
  }
  absl::Status status =
      cancelled_ ? absl::CancelledError("ingest stream cancelled") : final_;
  if (summary != nullptr) {
    *summary = summary_;
    summary->unacknowledged.clear();
    for (const Pending& p : pending_) {
      summary->unacknowledged.push_back(p.request.frame());
    }
  }
  lock.unlock();
  if (thread_.joinable()) thread_.join();
  return status;
}

void IngestStream::Run() {
  int retries = 0;
  auto backoff = options_.initial_backoff;
  std::unique_lock<std::mutex> lock(mu_);
  for (;;) {
    // A stream is opened only when there is something to send, so an idle
    // writer holds no server stream and a break while idle costs no retry.
    changed_.wait(lock,
                  [&] { return cancelled_ || closing_ || !pending_.empty(); });
    if (cancelled_) {
      final_ = absl::CancelledError("ingest stream cancelled");
      break;
    }
    if (pending_.empty()) break;  // closing, everything acknowledged
    lock.unlock();
    bool progress = false;
    const grpc::Status s = Attempt(&progress);
    lock.lock();
    if (progress) {
      retries = 0;
      backoff = options_.initial_backoff;
    }
    if (cancelled_) {
      final_ = absl::CancelledError("ingest stream cancelled");
      break;
    }
    // Nothing unacknowledged: whatever ended the stream cost no frame; the
    // next Write opens another.
    if (pending_.empty()) continue;
    // A stream the server ended OK with frames unacknowledged is a break.
    const bool reopen = s.ok() || Reopens(s);
    if (!reopen || retries >= options_.max_retries ||
        std::chrono::system_clock::now() >= deadline_) {
      final_ = s.ok() ? absl::UnavailableError(
                            "the server ended the ingest stream with frames "
                            "unacknowledged")
                      : ToAbsl(s);
      if (reopen && retries >= options_.max_retries) {
        final_ = absl::Status(
            final_.code(),
            absl::StrCat(final_.message(), " (ingest stream reopened ", retries,
                         " times without an ack)"));
      }
      break;
    }
    ++retries;
    ++summary_.reconnects;
    lock.unlock();
    WaitBeforeReopening(backoff);
    lock.lock();
    backoff = std::min(backoff * 2, options_.max_backoff);
  }
  done_ = true;
  changed_.notify_all();
}

void IngestStream::WaitBeforeReopening(std::chrono::milliseconds backoff) {
  const auto until = std::chrono::steady_clock::now() + backoff;
  const auto cancelled = [&] {
    std::lock_guard<std::mutex> l(mu_);
    return cancelled_;
  };
  if (channel_->GetState(false) == GRPC_CHANNEL_READY) {
    // Connected, yet refused (the stream caps): wait the whole backoff.
    std::unique_lock<std::mutex> lock(mu_);
    changed_.wait_until(lock, until, [&] { return cancelled_; });
    return;
  }
  // Disconnected. The channel remembers the refused connections and would
  // fail a stream at once for its own reconnect backoff (seconds, growing),
  // long after the server is back: reconnect now, and go on as soon as it
  // connects (or the backoff is over), checking for Cancel() every 100 ms.
  grpc::experimental::ChannelResetConnectionBackoff(channel_.get());
  while (!cancelled()) {
    const auto now = std::chrono::steady_clock::now();
    if (now >= until) return;
    const auto step = std::min<std::chrono::steady_clock::duration>(
        until - now, std::chrono::milliseconds(100));
    if (channel_->WaitForConnected(std::chrono::system_clock::now() + step)) {
      return;
    }
  }
}

grpc::Status IngestStream::Attempt(bool* progress) {
  grpc::ClientContext ctx;
  for (const auto& [key, value] : metadata_) ctx.AddMetadata(key, value);
  if (deadline_ != std::chrono::system_clock::time_point::max()) {
    ctx.set_deadline(deadline_);
  }
  std::unique_lock<std::mutex> lock(mu_);
  if (cancelled_) return grpc::Status::CANCELLED;
  ctx_ = &ctx;
  attempt_broken_ = false;
  sent_ = 0;  // every unacknowledged frame goes out again
  last_ack_ = std::chrono::steady_clock::now();
  lock.unlock();

  std::unique_ptr<
      grpc::ClientReaderWriter<v1::IngestFrameRequest, v1::IngestAck>>
      stream = stub_->IngestStream(&ctx);
  grpc::Status reader_error;  // set by the reader before it ends
  std::thread reader([&] { Reader(stream.get(), progress, &reader_error); });

  bool writes_done = false;
  bool timed_out = false;
  lock.lock();
  for (;;) {
    auto ready = [&] {
      return attempt_broken_ || cancelled_ || sent_ < pending_.size() ||
             (closing_ && !writes_done);
    };
    if (options_.ack_timeout.count() > 0 && sent_ > 0) {
      const auto since = std::max(last_ack_, pending_.front().sent_at);
      if (!changed_.wait_until(lock, since + options_.ack_timeout, ready)) {
        if (sent_ > 0 && std::chrono::steady_clock::now() >=
                             std::max(last_ack_, pending_.front().sent_at) +
                                 options_.ack_timeout) {
          timed_out = true;
          break;
        }
        continue;
      }
    } else {
      changed_.wait(lock, ready);
    }
    if (attempt_broken_ || cancelled_) break;
    if (sent_ < pending_.size()) {
      // Deque elements stay put while others are pushed or popped, and this
      // one cannot be acknowledged before it is written.
      Pending& p = pending_[sent_++];
      p.sent_at = std::chrono::steady_clock::now();
      const v1::IngestFrameRequest* request = &p.request;
      lock.unlock();
      const bool ok = stream->Write(*request);
      lock.lock();
      if (!ok) break;  // broken: the reader sees the end and Finish says why
      continue;
    }
    // Closing, and every frame went out: half-close, then wait for the acks.
    lock.unlock();
    stream->WritesDone();
    lock.lock();
    writes_done = true;
  }
  const bool cancel = timed_out || !reader_error.ok();
  lock.unlock();
  if (cancel) ctx.TryCancel();
  reader.join();
  grpc::Status status = stream->Finish();
  lock.lock();
  ctx_ = nullptr;
  lock.unlock();
  if (timed_out) {
    return grpc::Status(
        grpc::StatusCode::DEADLINE_EXCEEDED,
        absl::StrCat("no ack for ", options_.ack_timeout.count(),
                     " ms with frames in flight"));
  }
  if (!reader_error.ok()) return reader_error;
  return status;
}

void IngestStream::Reader(
    grpc::ClientReaderWriter<v1::IngestFrameRequest, v1::IngestAck>* stream,
    bool* progress, grpc::Status* error) {
  v1::IngestAck ack;
  while (stream->Read(&ack)) {
    std::lock_guard<std::mutex> l(mu_);
    if (sent_ == 0 || pending_.empty() ||
        ack.sequence() != pending_.front().request.frame().sequence()) {
      // Acks come in the order sent; anything else is a broken server.
      *error = grpc::Status(
          grpc::StatusCode::INTERNAL,
          absl::StrCat(
              "ingest stream: an ack for sequence ", ack.sequence(),
              sent_ == 0
                  ? " with no frame in flight"
                  : absl::StrCat(", expected ",
                                 pending_.front().request.frame().sequence())));
      if (ctx_ != nullptr) ctx_->TryCancel();
      break;
    }
    const v1::Frame& f = pending_.front().request.frame();
    FrameAck a;
    a.run = f.run();
    a.sequence = f.sequence();
    if (ack.code() != 0) {
      a.status = absl::Status(static_cast<absl::StatusCode>(ack.code()),
                              ack.message());
      ++summary_.errors;
    } else {
      a.result = std::move(*ack.mutable_result());
      summary_.duplicates += a.result.duplicate();
    }
    ++summary_.acknowledged;
    pending_.pop_front();
    --sent_;
    acks_.push_back(std::move(a));
    last_ack_ = std::chrono::steady_clock::now();
    *progress = true;
    changed_.notify_all();
  }
  std::lock_guard<std::mutex> l(mu_);
  attempt_broken_ = true;
  changed_.notify_all();
}

}  // namespace topomap::client
