#include "tests/server_process.h"

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <regex>
#include <sstream>
#include <thread>

#include "absl/strings/str_cat.h"
#include "grpc/health/v1/health.grpc.pb.h"

namespace topomap::tests {
namespace {

// Waits for `pid` up to `timeout_s`; its exit code, or -1 when it was
// killed by a signal or had to be killed (SIGKILL) at the timeout.
int WaitExit(pid_t pid, double timeout_s) {
  const auto deadline = std::chrono::steady_clock::now() +
                        std::chrono::milliseconds(int64_t(timeout_s * 1000));
  while (std::chrono::steady_clock::now() < deadline) {
    int status = 0;
    if (waitpid(pid, &status, WNOHANG) == pid) {
      return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  kill(pid, SIGKILL);
  waitpid(pid, nullptr, 0);
  return -1;
}

std::string ReadAll(const std::string& path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

// The argument vector of execv, pointing into `args`.
std::vector<char*> Argv(std::vector<std::string>& args) {
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  return argv;
}

// In the forked child: stdout and stderr to `log`, then exec. The test
// binary may have threads (a fork keeps only this one), so everything here
// is a plain system call: no allocation, no stdio.
[[noreturn]] void ExecChild(const char* log, char** argv,
                            int64_t file_size_limit) {
  const int fd = open(log, O_WRONLY | O_CREAT | O_TRUNC, 0644);
  if (fd >= 0) {
    dup2(fd, STDERR_FILENO);
    dup2(fd, STDOUT_FILENO);
    close(fd);
  }
  if (file_size_limit > 0) {
    // Only the soft limit, so that a test may raise it again (prlimit)
    // without CAP_SYS_RESOURCE.
    rlimit limit{static_cast<rlim_t>(file_size_limit), RLIM_INFINITY};
    setrlimit(RLIMIT_FSIZE, &limit);
  }
  execv(argv[0], argv);
  _exit(127);
}

}  // namespace

absl::StatusOr<int> CheckHealth(const std::shared_ptr<grpc::Channel>& channel) {
  auto stub = grpc::health::v1::Health::NewStub(channel);
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(2));
  grpc::health::v1::HealthCheckRequest req;
  grpc::health::v1::HealthCheckResponse resp;
  grpc::Status s = stub->Check(&ctx, req, &resp);
  if (!s.ok()) {
    return absl::UnavailableError(absl::StrCat("health: ", s.error_message()));
  }
  return static_cast<int>(resp.status());
}

bool WaitForHealth(const std::shared_ptr<grpc::Channel>& channel, int want,
                   double timeout_s) {
  const auto deadline = std::chrono::steady_clock::now() +
                        std::chrono::milliseconds(int64_t(timeout_s * 1000));
  while (std::chrono::steady_clock::now() < deadline) {
    absl::StatusOr<int> h = CheckHealth(channel);
    if (h.ok() && *h == want) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  return false;
}

absl::StatusOr<std::unique_ptr<ServerProcess>> ServerProcess::Start(
    const std::string& dir, const std::vector<std::string>& extra_args) {
  Options o;
  o.dir = dir;
  o.args = extra_args;
  return Start(o);
}

absl::StatusOr<std::unique_ptr<ServerProcess>> ServerProcess::Start(
    const Options& options) {
  std::unique_ptr<ServerProcess> p(new ServerProcess());
  if (options.dir.empty()) {
    std::string tmpl =
        (std::filesystem::temp_directory_path() / "topomapd-test-XXXXXX")
            .string();
    if (mkdtemp(tmpl.data()) == nullptr) {
      return absl::InternalError("mkdtemp failed");
    }
    p->dir_ = tmpl;
    p->own_dir_ = true;
  } else {
    p->dir_ = options.dir;
  }
  p->credentials_ = options.credentials != nullptr
                        ? options.credentials
                        : grpc::InsecureChannelCredentials();
  const std::string log = p->dir_ + "/topomapd.log";
  std::vector<std::string> args = {TOPOMAPD_PATH};
  if (options.default_args) {
    args.insert(args.end(), {"--listen", "127.0.0.1:0", "--db", p->db_path(),
                             "--log-level", "info", "--drain-seconds",
                             absl::StrCat(options.drain_seconds)});
  }
  args.insert(args.end(), options.args.begin(), options.args.end());
  // A restart reuses the folder: the old log must not be read for the port.
  std::filesystem::remove(log);
  std::vector<char*> argv = Argv(args);
  p->pid_ = fork();
  if (p->pid_ < 0) return absl::InternalError("fork failed");
  if (p->pid_ == 0) {
    ExecChild(log.c_str(), argv.data(), options.file_size_limit);
  }
  const auto deadline =
      std::chrono::steady_clock::now() + std::chrono::seconds(60);
  int port = options.port;
  if (port == 0) {
    // The port is in the "listening on ... (port N)" line.
    const std::regex port_re(R"(\(port (\d+)\))");
    while (std::chrono::steady_clock::now() < deadline && port == 0) {
      if (!p->Running()) {
        return absl::InternalError(
            absl::StrCat("topomapd exited at start:\n", p->Log()));
      }
      std::smatch m;
      const std::string text = p->Log();
      if (std::regex_search(text, m, port_re)) port = std::stoi(m[1]);
      if (port == 0) std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    if (port == 0) {
      return absl::DeadlineExceededError("topomapd did not listen");
    }
  }
  p->port_ = port;
  p->address_ = absl::StrCat("127.0.0.1:", port);
  while (std::chrono::steady_clock::now() < deadline) {
    if (!p->Running()) {
      return absl::InternalError(
          absl::StrCat("topomapd exited at start:\n", p->Log()));
    }
    // A fresh channel per attempt: a known port may be probed before the
    // server listens, and a refused channel would wait out its reconnect
    // backoff (seconds) before trying again.
    p->channel_ = p->NewChannel();
    absl::StatusOr<int> h = CheckHealth(p->channel_);
    if (h.ok() && (*h == grpc::health::v1::HealthCheckResponse::SERVING ||
                   !options.wait_for_serving)) {
      return p;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return absl::DeadlineExceededError(
      absl::StrCat("topomapd never reported SERVING:\n", p->Log()));
}

std::shared_ptr<grpc::Channel> ServerProcess::NewChannel() const {
  return NewChannel(credentials_);
}

std::shared_ptr<grpc::Channel> ServerProcess::NewChannel(
    const std::shared_ptr<grpc::ChannelCredentials>& credentials) const {
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(64 << 20);
  // A distinct argument gives each channel its own connection.
  args.SetInt("topomap.test.channel", ++channels_);
  return grpc::CreateCustomChannel(address_, credentials, args);
}

bool ServerProcess::Running() {
  const pid_t pid = pid_.load();
  if (pid <= 0) return false;
  // WNOWAIT: an exited server is left for Stop() (or the destructor) to
  // reap, so a Stop() on another thread still gets its exit code.
  siginfo_t info{};
  if (waitid(P_PID, static_cast<id_t>(pid), &info,
             WEXITED | WNOHANG | WNOWAIT) != 0) {
    return false;  // already reaped by Stop()
  }
  return info.si_pid != pid;
}

int ServerProcess::Stop(double timeout_s) {
  const pid_t pid = pid_.load();
  if (pid <= 0) return -1;
  kill(pid, SIGTERM);
  const int code = WaitExit(pid, timeout_s);
  pid_ = -1;
  return code;
}

std::string ServerProcess::Log() const {
  return ReadAll(dir_ + "/topomapd.log");
}

ServerProcess::~ServerProcess() {
  if (pid_ > 0) {
    kill(pid_, SIGKILL);
    waitpid(pid_, nullptr, 0);
  }
  if (own_dir_) {
    std::error_code ec;
    std::filesystem::remove_all(dir_, ec);
  }
}

ExitResult RunTopomapd(const std::vector<std::string>& args, double timeout_s) {
  std::string tmpl =
      (std::filesystem::temp_directory_path() / "topomapd-run-XXXXXX").string();
  ExitResult r;
  if (mkdtemp(tmpl.data()) == nullptr) {
    r.output = "mkdtemp failed";
    return r;
  }
  const std::string log = tmpl + "/out.log";
  std::vector<std::string> all = {TOPOMAPD_PATH};
  all.insert(all.end(), args.begin(), args.end());
  std::vector<char*> argv = Argv(all);
  const pid_t pid = fork();
  if (pid < 0) {
    r.output = "fork failed";
    return r;
  }
  if (pid == 0) ExecChild(log.c_str(), argv.data(), 0);
  r.code = WaitExit(pid, timeout_s);
  r.output = ReadAll(log);
  std::error_code ec;
  std::filesystem::remove_all(tmpl, ec);
  return r;
}

int FreePort() {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  if (fd < 0) return 0;
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  addr.sin_port = 0;
  socklen_t len = sizeof(addr);
  int port = 0;
  if (bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) == 0 &&
      getsockname(fd, reinterpret_cast<sockaddr*>(&addr), &len) == 0) {
    port = ntohs(addr.sin_port);
  }
  close(fd);
  return port;
}

}  // namespace topomap::tests
