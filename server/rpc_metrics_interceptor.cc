#include "server/rpc_metrics_interceptor.h"

#include <chrono>
#include <string>

namespace topomap::server {
namespace {

using grpc::experimental::InterceptionHookPoints;

// Lives exactly as long as its call; changes nothing in it.
class RpcMetricsInterceptor final : public grpc::experimental::Interceptor {
 public:
  RpcMetricsInterceptor(ServerMetrics* metrics, const char* method)
      : metrics_(metrics),
        method_(method == nullptr ? "" : method),
        start_(std::chrono::steady_clock::now()) {}
  // A call whose status was never sent (the client went away first).
  ~RpcMetricsInterceptor() override {
    if (!observed_) Observe(grpc::StatusCode::CANCELLED);
  }
  void Intercept(grpc::experimental::InterceptorBatchMethods* m) override {
    // Counted before the status leaves, so a client that saw its answer
    // finds the call in the next scrape.
    if (m->QueryInterceptionHookPoint(
            InterceptionHookPoints::PRE_SEND_STATUS) &&
        !observed_) {
      Observe(m->GetSendStatus().error_code());
    }
    m->Proceed();
  }

 private:
  ServerMetrics* const metrics_;
  const std::string method_;
  const std::chrono::steady_clock::time_point start_;
  bool observed_ = false;

  void Observe(grpc::StatusCode code) {
    observed_ = true;
    metrics_->ObserveRpc(
        method_, code,
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start_)
            .count());
  }
};

class Factory final
    : public grpc::experimental::ServerInterceptorFactoryInterface {
 public:
  explicit Factory(ServerMetrics* metrics) : metrics_(metrics) {}
  grpc::experimental::Interceptor* CreateServerInterceptor(
      grpc::experimental::ServerRpcInfo* info) override {
    return new RpcMetricsInterceptor(metrics_, info->method());
  }

 private:
  ServerMetrics* const metrics_;
};

}  // namespace

std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface>
RpcMetricsInterceptorFactory(ServerMetrics* metrics) {
  return std::make_unique<Factory>(metrics);
}

}  // namespace topomap::server
