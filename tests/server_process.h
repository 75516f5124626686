#ifndef TOPOMAP_TESTS_SERVER_PROCESS_H_
#define TOPOMAP_TESTS_SERVER_PROCESS_H_

#include <grpcpp/grpcpp.h>
#include <sys/types.h>

#include <atomic>
#include <cstdint>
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
  struct Options {
    // The folder for the database and the log; empty = a new temporary
    // folder, removed by the destructor.
    std::string dir;
    // When true the command line starts with --listen 127.0.0.1:0, --db
    // <dir>/topomap.db, --log-level info and --drain-seconds below; when
    // false only `args` are passed (e.g. a --config test).
    bool default_args = true;
    // topomapd's own default: open streams and idle clients must not hold
    // a stop (shutdown_test), so tests need no short drain to stay fast.
    double drain_seconds = 10.0;
    // Appended to the command line.
    std::vector<std::string> args;
    // How the test connects (the health probe included); null = insecure.
    std::shared_ptr<grpc::ChannelCredentials> credentials;
    // Non-zero: the port the server was told to use; otherwise it is read
    // from the "listening on ... (port N)" log line.
    int port = 0;
    // Non-zero: the soft RLIMIT_FSIZE of the child in bytes, so that writes
    // beyond it fail (with EFBIG when the server ignores SIGXFSZ). The hard
    // limit stays unlimited: prlimit() may raise it again.
    int64_t file_size_limit = 0;
    // Start() waits for health SERVING; false: for any health answer (a
    // server on a read-only database is up but NOT_SERVING).
    bool wait_for_serving = true;
  };

  static absl::StatusOr<std::unique_ptr<ServerProcess>> Start(
      const Options& options);
  // Start({.dir = dir, .args = extra_args}).
  static absl::StatusOr<std::unique_ptr<ServerProcess>> Start(
      const std::string& dir = "",
      const std::vector<std::string>& extra_args = {});
  // Kills the server if still running (SIGKILL) and removes an owned
  // temporary folder.
  ~ServerProcess();

  const std::string& address() const { return address_; }
  int port() const { return port_; }
  pid_t pid() const { return pid_.load(); }
  const std::string& dir() const { return dir_; }
  std::string db_path() const { return dir_ + "/topomap.db"; }
  std::shared_ptr<grpc::Channel> channel() const { return channel_; }
  // A fresh channel (its own connection), e.g. one per vehicle, with the
  // credentials the server was started with.
  std::shared_ptr<grpc::Channel> NewChannel() const;
  // A fresh channel with other credentials (e.g. TLS tests).
  std::shared_ptr<grpc::Channel> NewChannel(
      const std::shared_ptr<grpc::ChannelCredentials>& credentials) const;

  // SIGTERM, then waits for the exit; returns the exit code (-1 if it was
  // killed by a signal or did not stop within `timeout_s`, then SIGKILL).
  int Stop(double timeout_s = 30.0);
  // True while the process runs.
  bool Running();
  // The server's log so far.
  std::string Log() const;

 private:
  ServerProcess() = default;
  // Atomic: tests call Stop() on one thread while another polls Running()
  // or opens channels (ThreadSanitizer, scripts/sanitize.sh thread-server).
  std::atomic<pid_t> pid_{-1};
  std::string dir_;
  bool own_dir_ = false;
  std::string address_;
  int port_ = 0;
  std::shared_ptr<grpc::ChannelCredentials> credentials_;
  std::shared_ptr<grpc::Channel> channel_;
  mutable std::atomic<int> channels_{0};
};

// How a topomapd run that was expected to stop by itself ended.
struct ExitResult {
  int code = -1;       // exit code; -1 if killed by a signal or timed out
  std::string output;  // stdout and stderr together
};

// Runs topomapd with exactly `args` (no defaults) until it exits, for
// start-up checks (bad flags, bad files). Kills it after `timeout_s`.
ExitResult RunTopomapd(const std::vector<std::string>& args,
                       double timeout_s = 60.0);

// A loopback TCP port that was free a moment ago (bound to port 0, then
// closed), for tests that must name the port up front.
int FreePort();

// Health of the whole server ("" service): SERVING, NOT_SERVING, ...; an
// error status when it does not answer.
absl::StatusOr<int> CheckHealth(const std::shared_ptr<grpc::Channel>& channel);

// Polls CheckHealth until it answers `want` (the server's probe runs every
// second); false after `timeout_s`.
bool WaitForHealth(const std::shared_ptr<grpc::Channel>& channel, int want,
                   double timeout_s = 15.0);

}  // namespace topomap::tests

#endif  // TOPOMAP_TESTS_SERVER_PROCESS_H_
