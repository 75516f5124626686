#ifndef TOPOMAP_SERVER_STATUS_CONVERSION_H_
#define TOPOMAP_SERVER_STATUS_CONVERSION_H_

#include <grpcpp/support/status.h>

#include "absl/status/status.h"

namespace topomap::server {

// The one place where an absl::Status becomes a grpc::Status: the codes
// share their numbering (both follow google.rpc.Code), the message is kept.
// Thread-safe (pure functions).
grpc::Status ToGrpcStatus(const absl::Status& status);

// The reverse, for tests and for statuses gRPC itself produced.
absl::Status FromGrpcStatus(const grpc::Status& status);

}  // namespace topomap::server

#endif  // TOPOMAP_SERVER_STATUS_CONVERSION_H_
