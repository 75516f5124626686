#ifndef TOPOMAP_SERVER_CALL_COUNTER_H_
#define TOPOMAP_SERVER_CALL_COUNTER_H_

#include <grpcpp/support/server_interceptor.h>

#include <chrono>
#include <condition_variable>
#include <memory>
#include <mutex>

namespace topomap::server {

// How many calls the server has in flight, every service included, from
// when gRPC dispatches a call until its ServerContext is released (after
// the status was sent). Shutdown uses it to know when the drain is over
// without waiting for gRPC, which also waits for every client connection
// to close (see TopomapServer::Shutdown).
//
// Counted by a server interceptor: install InterceptorFactory() in the
// ServerBuilder. Thread-safe; must outlive the server.
class CallCounter {
 public:
  std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface>
  InterceptorFactory();

  int active() const;
  // Waits up to `timeout` for no call to be in flight; true if none is.
  bool WaitIdle(std::chrono::milliseconds timeout);

 private:
  class Interceptor;
  class Factory;
  void Enter();
  void Exit();

  mutable std::mutex mu_;
  std::condition_variable idle_;
  int active_ = 0;  // guarded by mu_
};

}  // namespace topomap::server

#endif  // TOPOMAP_SERVER_CALL_COUNTER_H_
