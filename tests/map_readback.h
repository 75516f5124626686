#ifndef TOPOMAP_TESTS_MAP_READBACK_H_
#define TOPOMAP_TESTS_MAP_READBACK_H_

#include <grpcpp/grpcpp.h>

#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/statusor.h"

namespace topomap::tests {

// What a server holds of one map, read back over the API, so that tests
// can check that every acknowledged frame is there exactly once.
struct StoredFrames {
  int64_t frames = 0;  // DescribeMap's count, all vehicles
  // Per vehicle, the sequences of its trajectory in the order returned.
  std::map<std::string, std::vector<int64_t>> sequences;
};

// DescribeMap plus GetMapGraph with trajectories. `token` may be empty.
absl::StatusOr<StoredFrames> ReadStoredFrames(
    const std::shared_ptr<grpc::Channel>& channel, const std::string& map,
    const std::string& token = "");

}  // namespace topomap::tests

#endif  // TOPOMAP_TESTS_MAP_READBACK_H_
