#include "tests/server_process.h"

#include <signal.h>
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

absl::StatusOr<std::unique_ptr<ServerProcess>> ServerProcess::Start(
    const std::string& dir, const std::vector<std::string>& extra_args) {
  std::unique_ptr<ServerProcess> p(new ServerProcess());
  if (dir.empty()) {
    std::string tmpl =
        (std::filesystem::temp_directory_path() / "topomapd-test-XXXXXX")
            .string();
    if (mkdtemp(tmpl.data()) == nullptr) {
      return absl::InternalError("mkdtemp failed");
    }
    p->dir_ = tmpl;
    p->own_dir_ = true;
  } else {
    p->dir_ = dir;
  }
  const std::string log = p->dir_ + "/topomapd.log";
  std::vector<std::string> args = {
      TOPOMAPD_PATH, "--listen", "127.0.0.1:0",     "--db", p->db_path(),
      "--log-level", "info",     "--drain-seconds", "1"};
  args.insert(args.end(), extra_args.begin(), extra_args.end());
  // A restart reuses the folder: the old log must not be read for the port.
  std::filesystem::remove(log);
  p->pid_ = fork();
  if (p->pid_ < 0) return absl::InternalError("fork failed");
  if (p->pid_ == 0) {
    // The child: its log to a file the parent reads the port from.
    FILE* f = freopen(log.c_str(), "w", stderr);
    (void)f;
    std::vector<char*> argv;
    for (auto& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    execv(argv[0], argv.data());
    _exit(127);
  }
  // The port is in the "listening on ... (port N)" line.
  const std::regex port_re(R"(\(port (\d+)\))");
  const auto deadline =
      std::chrono::steady_clock::now() + std::chrono::seconds(60);
  int port = 0;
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
  if (port == 0) return absl::DeadlineExceededError("topomapd did not listen");
  p->address_ = absl::StrCat("127.0.0.1:", port);
  p->channel_ = p->NewChannel();
  while (std::chrono::steady_clock::now() < deadline) {
    absl::StatusOr<int> h = CheckHealth(p->channel_);
    if (h.ok() && *h == grpc::health::v1::HealthCheckResponse::SERVING) {
      return p;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return absl::DeadlineExceededError("topomapd never reported SERVING");
}

std::shared_ptr<grpc::Channel> ServerProcess::NewChannel() const {
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(64 << 20);
  // A distinct argument gives each channel its own connection.
  args.SetInt("topomap.test.channel", ++channels_);
  return grpc::CreateCustomChannel(address_, grpc::InsecureChannelCredentials(),
                                   args);
}

bool ServerProcess::Running() {
  if (pid_ <= 0) return false;
  int status = 0;
  if (waitpid(pid_, &status, WNOHANG) == pid_) {
    pid_ = -1;
    return false;
  }
  return true;
}

int ServerProcess::Stop(double timeout_s) {
  if (pid_ <= 0) return -1;
  kill(pid_, SIGTERM);
  const auto deadline = std::chrono::steady_clock::now() +
                        std::chrono::milliseconds(int64_t(timeout_s * 1000));
  while (std::chrono::steady_clock::now() < deadline) {
    int status = 0;
    if (waitpid(pid_, &status, WNOHANG) == pid_) {
      pid_ = -1;
      return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  kill(pid_, SIGKILL);
  waitpid(pid_, nullptr, 0);
  pid_ = -1;
  return -1;
}

std::string ServerProcess::Log() const {
  std::ifstream in(dir_ + "/topomapd.log");
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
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

}  // namespace topomap::tests
