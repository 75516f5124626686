#ifndef TOPOMAP_STORAGE_PG_TEST_SERVER_H_
#define TOPOMAP_STORAGE_PG_TEST_SERVER_H_

#include <memory>
#include <string>

#include "absl/status/statusor.h"

namespace topomap::storage::testing {

// A PostgreSQL server of the test's own (what tests/server_process.h is for
// topomapd): `initdb` into a new temporary folder, `pg_ctl start` on a free
// loopback port with its socket in that folder, `pg_ctl stop` and the
// folder removed by the destructor. Debian's binaries
// (/usr/lib/postgresql/15/bin, or $TOPOMAP_PG_BIN). initdb refuses to run
// as root, so as root every command runs as the `postgres` user (runuser)
// and the folder is given to it; as any other user they run as that user.
// Trust authentication on loopback only; superuser "postgres".
//
// Not thread-safe; one per process is enough (Shared()).
class PgTestServer {
 public:
  static absl::StatusOr<std::unique_ptr<PgTestServer>> Start();
  // The process's server, started on first use and stopped at exit; null
  // (with the error on stderr) if it cannot start.
  static PgTestServer* Shared();
  ~PgTestServer();

  int port() const { return port_; }
  // postgresql://postgres@127.0.0.1:<port>/<database>
  std::string Uri(const std::string& database) const;
  // A new empty database (named "t<pid>_<n>"); returns its URI.
  absl::StatusOr<std::string> CreateDatabase();
  // The server's log so far.
  std::string Log() const;

 private:
  PgTestServer(std::string dir, int port) : dir_(std::move(dir)), port_(port) {}

  std::string dir_;
  int port_;
  int databases_ = 0;
};

}  // namespace topomap::storage::testing

#endif  // TOPOMAP_STORAGE_PG_TEST_SERVER_H_
