#include "tests/nginx_process.h"

#include <fcntl.h>
#include <grpcpp/grpcpp.h>
#include <signal.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <thread>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_replace.h"
#include "tests/server_process.h"

namespace topomap::tests {

std::string ReadWholeFile(const std::string& path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

absl::StatusOr<std::unique_ptr<NginxProcess>> NginxProcess::Start(
    const std::vector<int>& replica_ports) {
  std::unique_ptr<NginxProcess> n(new NginxProcess);
  char tmpl[] = "/tmp/topomap-nginx-XXXXXX";
  if (mkdtemp(tmpl) == nullptr) return absl::InternalError("mkdtemp");
  n->dir_ = tmpl;
  n->port_ = FreePort();
  std::string servers;
  for (int p : replica_ports) {
    absl::StrAppend(&servers, "    server 127.0.0.1:", p,
                    " max_fails=1 fail_timeout=2s;\n");
  }
  const std::string conf =
      absl::StrReplaceAll(ReadWholeFile(TOPOMAP_NGINX_TEMPLATE),
                          {{"@PREFIX@", n->dir_},
                           {"@SERVERS@", servers},
                           {"@LISTEN@", absl::StrCat("127.0.0.1:", n->port_)}});
  if (conf.empty() || conf.find('@') != std::string::npos) {
    return absl::InternalError(
        absl::StrCat("the template ", TOPOMAP_NGINX_TEMPLATE,
                     " is missing or has a placeholder left"));
  }
  std::ofstream(n->dir_ + "/nginx.conf") << conf;
  // As root, nginx's worker runs as `nobody`: it must reach the temp
  // folders.
  chmod(n->dir_.c_str(), 0777);
  const std::string conf_path = n->dir_ + "/nginx.conf";
  const std::string error_log = n->dir_ + "/error.log";
  const std::string out_path = n->dir_ + "/stderr.log";
  const pid_t pid = fork();
  if (pid < 0) return absl::InternalError("fork");
  if (pid == 0) {
    const int out = open(out_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    dup2(out, 1);
    dup2(out, 2);
    execl(TOPOMAP_NGINX, TOPOMAP_NGINX, "-p", n->dir_.c_str(), "-c",
          conf_path.c_str(), "-e", error_log.c_str(), "-g", "daemon off;",
          static_cast<char*>(nullptr));
    _exit(127);
  }
  n->pid_ = pid;
  for (int i = 0; i < 200; ++i) {
    auto channel =
        grpc::CreateChannel(n->address(), grpc::InsecureChannelCredentials());
    if (channel->WaitForConnected(std::chrono::system_clock::now() +
                                  std::chrono::milliseconds(100))) {
      return n;
    }
    int status = 0;
    if (waitpid(pid, &status, WNOHANG) == pid) {
      n->pid_ = -1;
      return absl::InternalError(absl::StrCat(
          "nginx exited: ", ReadWholeFile(out_path), ReadWholeFile(error_log)));
    }
  }
  return absl::DeadlineExceededError("nginx did not listen within 20 s");
}

NginxProcess::~NginxProcess() {
  if (pid_ > 0) {
    ::kill(pid_, SIGQUIT);  // graceful: the workers finish and exit
    int status = 0;
    bool gone = false;
    for (int i = 0; i < 100 && !gone; ++i) {
      gone = waitpid(pid_, &status, WNOHANG) == pid_;
      if (!gone) std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    if (!gone) {
      ::kill(pid_, SIGKILL);
      waitpid(pid_, &status, 0);
    }
  }
  std::error_code ec;
  if (!dir_.empty()) std::filesystem::remove_all(dir_, ec);
}

std::string NginxProcess::address() const {
  return absl::StrCat("127.0.0.1:", port_);
}
std::string NginxProcess::ErrorLog() const {
  return ReadWholeFile(dir_ + "/error.log");
}
std::string NginxProcess::AccessLog() const {
  return ReadWholeFile(dir_ + "/access.log");
}

}  // namespace topomap::tests
