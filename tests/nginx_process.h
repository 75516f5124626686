#ifndef TOPOMAP_TESTS_NGINX_PROCESS_H_
#define TOPOMAP_TESTS_NGINX_PROCESS_H_

#include <sys/types.h>

#include <memory>
#include <string>
#include <vector>

#include "absl/status/statusor.h"

namespace topomap::tests {

// Debian's nginx (TOPOMAP_NGINX, found by CMake) as the gRPC front door of
// topomapd replicas on loopback: docker/nginx-cluster.conf.in (the
// template the compose profile `cluster` uses too) filled with the
// replicas' ports and a free port of its own, run in the foreground
// (-g 'daemon off;') with a prefix of its own (a temporary folder holding
// its config, pid file, error and access logs and temp folders). Start()
// returns once it accepts connections.
//
// Not thread-safe; the destructor stops it (SIGQUIT, then SIGKILL) and
// removes the folder.
class NginxProcess {
 public:
  static absl::StatusOr<std::unique_ptr<NginxProcess>> Start(
      const std::vector<int>& replica_ports);
  ~NginxProcess();

  std::string address() const;
  pid_t pid() const { return pid_; }
  std::string ErrorLog() const;
  std::string AccessLog() const;

 private:
  NginxProcess() = default;
  std::string dir_;
  int port_ = 0;
  pid_t pid_ = -1;
};

// The whole contents of a file ("" when it cannot be read).
std::string ReadWholeFile(const std::string& path);

}  // namespace topomap::tests

#endif  // TOPOMAP_TESTS_NGINX_PROCESS_H_
