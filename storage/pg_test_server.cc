#include "storage/pg_test_server.h"

#include <netinet/in.h>
#include <pwd.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "core/common/status_macros.h"
#include "storage/pg_db.h"

namespace topomap::storage::testing {
namespace {

std::string BinDir() {
  const char* env = std::getenv("TOPOMAP_PG_BIN");
  return env != nullptr && *env != '\0' ? env : "/usr/lib/postgresql/15/bin";
}

// Runs `argv` (as the postgres user when we are root), its output appended
// to `log`; waits for it. The exit status, or -1.
int Run(std::vector<std::string> argv, const std::string& log) {
  if (::geteuid() == 0) {
    argv.insert(argv.begin(), {"runuser", "-u", "postgres", "--"});
  }
  const pid_t pid = ::fork();
  if (pid < 0) return -1;
  if (pid == 0) {
    FILE* out = std::fopen(log.c_str(), "a");
    if (out != nullptr) {
      ::dup2(::fileno(out), STDOUT_FILENO);
      ::dup2(::fileno(out), STDERR_FILENO);
    }
    std::vector<char*> args;
    for (std::string& a : argv) args.push_back(a.data());
    args.push_back(nullptr);
    ::execvp(args[0], args.data());
    _exit(127);
  }
  int status = 0;
  if (::waitpid(pid, &status, 0) != pid) return -1;
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

// A port nothing listens on now (the kernel's pick for port 0).
int FreePort() {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  if (fd < 0) return 0;
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  socklen_t len = sizeof(addr);
  int port = 0;
  if (::bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) == 0 &&
      ::getsockname(fd, reinterpret_cast<sockaddr*>(&addr), &len) == 0) {
    port = ntohs(addr.sin_port);
  }
  ::close(fd);
  return port;
}

}  // namespace

absl::StatusOr<std::unique_ptr<PgTestServer>> PgTestServer::Start() {
  std::string dir =
      (std::filesystem::temp_directory_path() / "topomap_pg_XXXXXX").string();
  if (::mkdtemp(dir.data()) == nullptr) {
    return absl::InternalError("mkdtemp for the PostgreSQL test server");
  }
  if (::geteuid() == 0) {
    const passwd* pg = ::getpwnam("postgres");
    if (pg == nullptr) {
      return absl::FailedPreconditionError(
          "running as root, but there is no `postgres` user to run initdb as "
          "(scripts/install-deps.sh installs postgresql, which creates it)");
    }
    if (::chown(dir.c_str(), pg->pw_uid, pg->pw_gid) != 0) {
      return absl::InternalError(absl::StrCat("chown ", dir));
    }
  }
  // Written by the server (as postgres): pg_ctl -l. The commands' own
  // output goes to files of ours.
  const std::string log = dir + "/server.log";
  const std::string init_log = dir + "/initdb.log";
  const std::string data = dir + "/data";
  const std::string bin = BinDir();
  if (Run({bin + "/initdb", "-D", data, "-U", "postgres", "-A", "trust", "-E",
           "UTF8", "--locale=C", "--no-sync"},
          init_log) != 0) {
    std::string text;
    std::ifstream in(init_log);
    text.assign(std::istreambuf_iterator<char>(in), {});
    std::filesystem::remove_all(dir);
    return absl::FailedPreconditionError(
        absl::StrCat(bin, "/initdb failed: ", text));
  }
  // Another process may take the port between FreePort and the server's
  // bind: then the start fails and another port is tried.
  for (int attempt = 0; attempt < 5; ++attempt) {
    const int port = FreePort();
    const std::string options =
        absl::StrCat("-p ", port, " -k ", dir,
                     " -c listen_addresses=127.0.0.1 -c max_connections=50");
    if (Run({bin + "/pg_ctl", "-D", data, "-l", log, "-w", "-t", "120", "-o",
             options, "start"},
            dir + "/pg_ctl.log") == 0) {
      return std::unique_ptr<PgTestServer>(new PgTestServer(dir, port));
    }
  }
  std::string text;
  std::ifstream in(log);
  text.assign(std::istreambuf_iterator<char>(in), {});
  std::filesystem::remove_all(dir);
  return absl::UnavailableError(
      absl::StrCat("pg_ctl start failed 5 times: ", text));
}

PgTestServer* PgTestServer::Shared() {
  static PgTestServer* const server = [] {
    absl::StatusOr<std::unique_ptr<PgTestServer>> s = Start();
    if (!s.ok()) {
      std::fprintf(stderr, "PgTestServer: %s\n", s.status().ToString().c_str());
      return static_cast<PgTestServer*>(nullptr);
    }
    static std::unique_ptr<PgTestServer> owner = *std::move(s);
    return owner.get();
  }();
  return server;
}

PgTestServer::~PgTestServer() {
  Run({BinDir() + "/pg_ctl", "-D", dir_ + "/data", "-m", "fast", "-w", "stop"},
      dir_ + "/pg_ctl.log");
  std::error_code ec;
  std::filesystem::remove_all(dir_, ec);
}

std::string PgTestServer::Uri(const std::string& database) const {
  return absl::StrCat("postgresql://postgres@127.0.0.1:", port_, "/", database);
}

absl::StatusOr<std::string> PgTestServer::CreateDatabase() {
  const std::string name = absl::StrCat("t", ::getpid(), "_", ++databases_);
  TOPOMAP_ASSIGN_OR_RETURN(std::unique_ptr<PgDatabase> admin,
                           PgDatabase::Open(Uri("postgres")));
  TOPOMAP_RETURN_IF_ERROR(admin->Exec(absl::StrCat("CREATE DATABASE ", name)));
  return Uri(name);
}

std::string PgTestServer::Log() const {
  std::ifstream in(dir_ + "/server.log");
  return std::string(std::istreambuf_iterator<char>(in), {});
}

}  // namespace topomap::storage::testing
