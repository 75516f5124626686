#ifndef TOPOMAP_TESTS_SERVER_PROCESS_H_
#define TOPOMAP_TESTS_SERVER_PROCESS_H_

#include <grpcpp/grpcpp.h>
#include <sys/types.h>

#include <memory>
#include <string>
#include <vector>

#include "absl/status/statusor.h"

namespace topomap::tests {

// The real topomapd binary (TOPOMAPD_PATH, set by CMake) as a child
// process on a free loopback port with its own temporary folder and
// database. Start() returns once grpc.health.v1 answers SERVING.
//
// One instance per test; not thread-safe (the channels it hands out are).
class ServerProcess {
 public:
  // `dir`: the folder for the database and the log; empty = a new
  // temporary folder, removed by the destructor. `extra_args` are appended
  // to the command line.
  static absl::StatusOr<std::unique_ptr<ServerProcess>> Start(
      const std::string& dir = "",
      const std::vector<std::string>& extra_args = {});
  // Kills the server if still running (SIGKILL) and removes an owned
  // temporary folder.
  ~ServerProcess();

  const std::string& address() const { return address_; }
  const std::string& dir() const { return dir_; }
  std::string db_path() const { return dir_ + "/topomap.db"; }
  std::shared_ptr<grpc::Channel> channel() const { return channel_; }
  // A fresh channel (its own connection), e.g. one per vehicle.
  std::shared_ptr<grpc::Channel> NewChannel() const;

  // SIGTERM, then waits for the exit; returns the exit code (-1 if it was
  // killed by a signal or did not stop within `timeout_s`, then SIGKILL).
  int Stop(double timeout_s = 30.0);
  // True while the process runs.
  bool Running();
  // The server's log so far.
  std::string Log() const;

 private:
  ServerProcess() = default;
  pid_t pid_ = -1;
  std::string dir_;
  bool own_dir_ = false;
  std::string address_;
  std::shared_ptr<grpc::Channel> channel_;
  mutable int channels_ = 0;
};

// Health of the whole server ("" service): SERVING, NOT_SERVING, ...; an
// error status when it does not answer.
absl::StatusOr<int> CheckHealth(const std::shared_ptr<grpc::Channel>& channel);

}  // namespace topomap::tests

#endif  // TOPOMAP_TESTS_SERVER_PROCESS_H_
