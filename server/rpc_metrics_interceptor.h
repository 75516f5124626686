#ifndef TOPOMAP_SERVER_RPC_METRICS_INTERCEPTOR_H_
#define TOPOMAP_SERVER_RPC_METRICS_INTERCEPTOR_H_

#include <grpcpp/support/server_interceptor.h>

#include <memory>

#include "server/server_metrics.h"

namespace topomap::server {

// A server interceptor that counts every rpc by service, method and the
// status code it sent, and times it from dispatch until that status is sent
// (ServerMetrics::ObserveRpc). A call that ends without a status sent (the
// client went away) counts as CANCELLED. `metrics` must outlive the server.
std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface>
RpcMetricsInterceptorFactory(ServerMetrics* metrics);

}  // namespace topomap::server

#endif  // TOPOMAP_SERVER_RPC_METRICS_INTERCEPTOR_H_
