#ifndef TOPOMAP_STORAGE_PG_DB_H_
#define TOPOMAP_STORAGE_PG_DB_H_

#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "absl/container/flat_hash_map.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "absl/types/span.h"

namespace pqxx {
class result;
class transaction_base;
}  // namespace pqxx

namespace topomap::storage {

// A thin layer over libpqxx 6.4 (Debian 12) with the same shape as
// sqlite_db.h's Statement / Database / Transaction, so that the row code of
// frame_log.cc and checkpoint_io.cc (templates over the connection type)
// runs unchanged on both. The only file pair that calls pqxx directly.
//
// SQL is written in SQLite's dialect and translated once per statement
// (TranslateSql): `?` and `?N` parameters become `$N`, `INSERT OR IGNORE`
// becomes `ON CONFLICT DO NOTHING`, and `INSERT OR REPLACE` an upsert on
// the table's primary key (checkpoints, gcs_nodes).
//
// Values travel as text: integers in decimal, doubles in shortest
// round-trip form (NaN, Infinity, -0 included: PostgreSQL 15 prints float8
// exactly too), blobs as bytea hex. Every exception of libpqxx is caught
// here and mapped (PgStatus):
//   unique_violation                          -> AlreadyExists
//   other integrity constraint violations     -> FailedPrecondition
//   broken_connection, in_doubt_error,
//   serialization failure, deadlock,
//   lock timeout, query canceled, admin shutdown-> Unavailable
//   insufficient resources (disk full, memory) -> ResourceExhausted
//   data corrupted (XX001, XX002)             -> DataLoss
//   anything else                             -> Internal
absl::Status PgStatus(const std::exception& e, absl::string_view context);

// `sql` in the PostgreSQL dialect (see above). Exposed for its test.
std::string TranslateSql(absl::string_view sql);

// Text literals of PostgreSQL arrays (int8[], float8[] in shortest
// round-trip form, bytea[] in hex), bound as one parameter each, for the
// statements that insert many rows in one round trip through unnest().
std::string PgArray(absl::Span<const int64_t> values);
std::string PgArray(absl::Span<const double> values);
std::string PgByteaArray(absl::Span<const std::vector<uint8_t>> values);

class PgDatabase;
struct PgConnection;  // a pqxx::connection (pg_db.cc)

// One prepared statement of a PgDatabase (prepared on the server at its
// first execution). Thread-compatible: used under its owner's lock.
class PgStatement {
 public:
  friend class PgDatabase;  // prepares the statement again on a new
                            // connection
  PgStatement(PgDatabase* db, std::string name, std::string sql);
  ~PgStatement();
  PgStatement(const PgStatement&) = delete;
  PgStatement& operator=(const PgStatement&) = delete;

  // Parameters are 1-based.
  PgStatement& Bind(int index, int64_t value);
  PgStatement& Bind(int index, double value);
  PgStatement& Bind(int index, absl::string_view text);
  PgStatement& BindBlob(int index, absl::Span<const uint8_t> blob);
  PgStatement& BindNull(int index);
  template <typename T>
  PgStatement& BindOptional(int index, const std::optional<T>& value) {
    return value.has_value() ? Bind(index, *value) : BindNull(index);
  }

  // The first call executes the statement (in the database's open
  // transaction, or on its own); true while a row is available.
  absl::StatusOr<bool> Step();
  // Executes; the statement may return rows (they are ignored).
  absl::Status Run();

  // Columns are 0-based. NULL reads as 0 / "" / empty.
  bool IsNull(int column) const;
  int64_t ColumnInt(int column) const;
  double ColumnDouble(int column) const;
  std::string ColumnText(int column) const;
  absl::Span<const uint8_t> ColumnBlob(int column) const;  // until next Step

  // Clears parameters and results.
  void Reset();

 private:
  const char* Field(int column) const;

  PgDatabase* db_;
  const std::string name_;
  const std::string sql_;
  std::vector<std::optional<std::string>> params_;
  std::unique_ptr<pqxx::result> result_;
  int row_ = -1;
  // Decoded bytea of the current row, by column.
  mutable absl::flat_hash_map<int, std::vector<uint8_t>> blobs_;
};

// Like ScopedStatement: reset on checkout and on destruction.
class PgScopedStatement {
 public:
  explicit PgScopedStatement(PgStatement* s) : s_(s) {}
  PgScopedStatement(PgScopedStatement&& o) noexcept : s_(o.s_) {
    o.s_ = nullptr;
  }
  PgScopedStatement(const PgScopedStatement&) = delete;
  PgScopedStatement& operator=(const PgScopedStatement&) = delete;
  ~PgScopedStatement() {
    if (s_ != nullptr) s_->Reset();
  }
  PgStatement* operator->() const { return s_; }
  PgStatement& operator*() const { return *s_; }

 private:
  PgStatement* s_;
};

// One PostgreSQL connection and at most one open transaction on it.
// When the server drops the connection (a restart, a failover, an idle
// timeout, pg_terminate_backend), the call that finds it broken fails
// Unavailable (its outcome is unknown when it was a write), and the next
// call outside a transaction opens a new one, with the cached statements
// prepared on it again; a transaction begun on a connection found broken
// at its BEGIN reconnects and begins again (nothing had run). So an owner
// never has to be recreated, and a client's retry reaches a live
// connection.
// Move-only (held by pointer). Thread-compatible: owners guard it.
class PgDatabase {
 public:
  // `uri`: a libpq connection string or postgresql:// URI. Unavailable
  // when the server cannot be reached.
  static absl::StatusOr<std::unique_ptr<PgDatabase>> Open(
      const std::string& uri);
  ~PgDatabase();
  PgDatabase(const PgDatabase&) = delete;
  PgDatabase& operator=(const PgDatabase&) = delete;

  // Runs one or more statements without parameters or results.
  absl::Status Exec(absl::string_view sql);
  // A statement from this connection's cache (SQLite dialect, translated).
  absl::StatusOr<PgScopedStatement> Cached(absl::string_view sql);
  // The single integer of a query (0 if it yields no row or NULL).
  absl::StatusOr<int64_t> QueryInt(absl::string_view sql);
  // The log id of the last row inserted into a serial column (lastval()).
  absl::StatusOr<int64_t> LastInsertRowId();

  const std::string& uri() const { return uri_; }

 private:
  friend class PgStatement;
  friend class PgTransaction;
  PgDatabase(std::string uri, std::unique_ptr<PgConnection> conn);

  // Runs `sql` (or prepared `name` with `params`) in the open transaction,
  // or in a transaction of its own when none is open.
  absl::StatusOr<pqxx::result> Execute(
      const std::string& name, const std::string& sql,
      const std::vector<std::optional<std::string>>* params);

  // A new connection in place of one that broke (see above), when no
  // transaction is open; OK and nothing done otherwise.
  absl::Status ReconnectIfBroken();
  // Notes whether `e` means the connection is gone; returns PgStatus(e).
  absl::Status Failed(const std::exception& e, absl::string_view context);

  std::string uri_;
  std::unique_ptr<PgConnection> conn_;
  bool broken_ = false;  // the last call found the connection gone
  std::unique_ptr<pqxx::transaction_base> txn_;
  absl::flat_hash_map<std::string, std::unique_ptr<PgStatement>> cache_;
};

// BEGIN on construction, ROLLBACK on destruction unless Commit() succeeded.
class PgTransaction {
 public:
  // READ COMMITTED: the writes of one call. The store serialises writers
  // itself, so nothing else changes a map while its write runs.
  static absl::StatusOr<PgTransaction> Begin(PgDatabase& db);
  // REPEATABLE READ, read only: one snapshot for a multi-statement read.
  static absl::StatusOr<PgTransaction> BeginReadSnapshot(PgDatabase& db);
  PgTransaction(PgTransaction&& o) noexcept : db_(o.db_) { o.db_ = nullptr; }
  PgTransaction(const PgTransaction&) = delete;
  PgTransaction& operator=(const PgTransaction&) = delete;
  ~PgTransaction();

  // Unavailable if the connection broke or the commit's outcome is
  // unknown (in_doubt_error); the transaction is closed either way.
  absl::Status Commit();

 private:
  explicit PgTransaction(PgDatabase* db) : db_(db) {}
  // Begins with `begin` on the database's connection (see PgDatabase).
  static absl::StatusOr<PgTransaction> Open(
      PgDatabase& db,
      const std::function<
          std::unique_ptr<pqxx::transaction_base>(PgConnection&)>& begin);
  PgDatabase* db_;
};

}  // namespace topomap::storage

#endif  // TOPOMAP_STORAGE_PG_DB_H_
