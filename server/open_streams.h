#ifndef TOPOMAP_SERVER_OPEN_STREAMS_H_
#define TOPOMAP_SERVER_OPEN_STREAMS_H_

#include <grpcpp/server_context.h>

#include <chrono>
#include <map>
#include <memory>
#include <mutex>

namespace topomap::server {

// The client-streaming calls (IngestStream) that are open, so that
// shutdown can end the idle ones. A vehicle keeps its stream open for the
// whole mission; between frames the handler is blocked in Read(), which
// only a cancellation interrupts, so without this an idle vehicle held the
// shutdown for the whole --drain-seconds (shutdown_test).
//
// Shutdown() cancels every stream that is idle (no message in hand); a
// stream that is busy with messages finishes the one being applied, sends
// its ack, and then sees Idle() return false and ends itself. So no frame
// that was being applied loses its ack, and nothing waits for a vehicle
// that has nothing to send. A stream may hold several messages at once
// (IngestStream reads ahead): each Busy() is matched by one Idle().
//
//   auto handle = streams.Open(context);
//   if (handle == nullptr) return <UNAVAILABLE>;  // already stopping
//   while (stream->Read(&msg)) {
//     if (!handle->Busy()) return <UNAVAILABLE>;
//     ... process, write the ack ...
//     if (!handle->Idle()) return <UNAVAILABLE>;
//   }
//
// Thread-safe. A Handle may be used from the call's reader and writer
// threads and must not outlive the call's ServerContext.
class OpenStreams {
 public:
  class Handle {
   public:
    ~Handle();  // unregisters
    // The stream has one more message in hand. False when the server is
    // stopping: the message must not be started (and is not counted).
    bool Busy();
    // Done with one message. False when the server is stopping: end the
    // stream.
    bool Idle();

   private:
    friend class OpenStreams;
    Handle(OpenStreams* owner, grpc::ServerContext* context)
        : owner_(owner), context_(context) {}
    OpenStreams* const owner_;
    grpc::ServerContext* const context_;
  };

  // Registers an open stream, idle; null once Shutdown() was called.
  std::unique_ptr<Handle> Open(grpc::ServerContext* context);
  // From now on: cancels the idle streams, and makes every Busy()/Idle()
  // answer false. Idempotent.
  void Shutdown();
  // Cancels every stream that has had no message in hand for `idle` (a
  // vehicle that went quiet, or a client that opened a stream and sends
  // nothing: each holds an rpc thread). Returns how many it cancelled.
  int CancelIdle(std::chrono::steady_clock::duration idle);

 private:
  struct State {
    int busy = 0;                                 // messages in hand
    std::chrono::steady_clock::time_point since;  // of the last Busy/Idle
  };
  std::mutex mu_;
  // Per open stream; guarded by mu_.
  std::map<grpc::ServerContext*, State> busy_;
  bool stopping_ = false;  // guarded by mu_
};

}  // namespace topomap::server

#endif  // TOPOMAP_SERVER_OPEN_STREAMS_H_
