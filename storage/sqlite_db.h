#ifndef TOPOMAP_STORAGE_SQLITE_DB_H_
#define TOPOMAP_STORAGE_SQLITE_DB_H_

#include <sqlite3.h>

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "absl/container/flat_hash_map.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "absl/types/span.h"

namespace topomap::storage {

// A thin RAII layer over the SQLite C API (3.40). The only file pair that
// calls sqlite3_* directly besides the backup code in sqlite_store.cc.
//
// Error mapping (SqliteStatus), used everywhere in storage/:
//   SQLITE_BUSY / SQLITE_LOCKED (after the busy timeout) -> Unavailable
//   SQLITE_READONLY                                      -> FailedPrecondition
//   SQLITE_FULL                                          -> ResourceExhausted
//   SQLITE_NOTADB / SQLITE_CORRUPT                       -> DataLoss
//   SQLITE_CONSTRAINT_UNIQUE / _PRIMARYKEY               -> AlreadyExists
//   other SQLITE_CONSTRAINT                              -> FailedPrecondition
//   SQLITE_CANTOPEN                                      -> NotFound
//   SQLITE_NOMEM                                         -> ResourceExhausted
//   anything else                                        -> Internal
// The message carries the context, the extended code and sqlite3_errmsg.
absl::Status SqliteStatus(int extended_code, absl::string_view context,
                          absl::string_view detail);

// One prepared statement. Move-only; finalised on destruction.
// Thread-compatible: used only under its Database's owner's lock.
class Statement {
 public:
  Statement(sqlite3* db, sqlite3_stmt* stmt) : db_(db), stmt_(stmt) {}
  Statement(Statement&& other) noexcept;
  Statement& operator=(Statement&& other) noexcept;
  Statement(const Statement&) = delete;
  Statement& operator=(const Statement&) = delete;
  ~Statement();

  // Parameters are 1-based, as in SQLite. Text and blobs are copied
  // (SQLITE_TRANSIENT) unless noted. Binding only fails on a programming
  // error (bad index), which is reported by the next Step().
  Statement& Bind(int index, int64_t value);
  Statement& Bind(int index, double value);
  Statement& Bind(int index, absl::string_view text);
  Statement& BindBlob(int index, absl::Span<const uint8_t> blob);
  Statement& BindNull(int index);
  template <typename T>
  Statement& BindOptional(int index, const std::optional<T>& value) {
    return value.has_value() ? Bind(index, *value) : BindNull(index);
  }

  // true: a row is available; false: done. Errors are mapped by
  // SqliteStatus with the SQL as context.
  absl::StatusOr<bool> Step();
  // Step() that must finish without a row (INSERT/UPDATE/DELETE).
  absl::Status Run();

  // Columns are 0-based. NULL reads as 0 / "" / empty.
  bool IsNull(int column) const;
  int64_t ColumnInt(int column) const;
  double ColumnDouble(int column) const;
  std::string ColumnText(int column) const;
  absl::Span<const uint8_t> ColumnBlob(int column) const;  // until next Step

  // Makes the statement reusable and releases its read snapshot.
  void Reset();

 private:
  sqlite3* db_;
  sqlite3_stmt* stmt_;
};

// A cached statement checked out of a Database: reset (bindings cleared) on
// checkout and reset again on destruction, so no statement keeps a read
// transaction open after its scope.
class ScopedStatement {
 public:
  explicit ScopedStatement(Statement* s) : s_(s) {}
  ScopedStatement(ScopedStatement&& o) noexcept : s_(o.s_) { o.s_ = nullptr; }
  ScopedStatement(const ScopedStatement&) = delete;
  ScopedStatement& operator=(const ScopedStatement&) = delete;
  ~ScopedStatement() {
    if (s_ != nullptr) s_->Reset();
  }
  Statement* operator->() const { return s_; }
  Statement& operator*() const { return *s_; }

 private:
  Statement* s_;
};

struct DatabaseOptions {
  bool read_only = false;
  bool create = true;  // create the file if missing (ignored when read_only)
  int busy_timeout_ms = 5000;
};

// One SQLite connection. Move-only. Thread-compatible: SQLite is built
// serialized, but statements and transactions of one connection interleave
// badly across threads, so owners guard a Database with their own mutex.
class Database {
 public:
  // `path` may be a file name or a "file:" URI (SQLITE_OPEN_URI is set).
  // Opening is lazy in SQLite: a file that is not a database fails at the
  // first statement (DataLoss), not here.
  static absl::StatusOr<Database> Open(const std::string& path,
                                       const DatabaseOptions& options);

  Database(Database&& other) noexcept;
  Database& operator=(Database&& other) noexcept;
  Database(const Database&) = delete;
  Database& operator=(const Database&) = delete;
  ~Database();

  // Runs one or more statements without results.
  absl::Status Exec(absl::string_view sql);
  // A fresh statement (not cached), e.g. for one-off queries.
  absl::StatusOr<Statement> Prepare(absl::string_view sql);
  // A statement from this connection's cache, prepared on first use. `sql`
  // must be a string literal or otherwise outlive nothing: it is copied.
  absl::StatusOr<ScopedStatement> Cached(absl::string_view sql);
  // Every row's first column of a query as text, e.g. PRAGMA output.
  absl::StatusOr<std::vector<std::string>> QueryTexts(absl::string_view sql);
  // The single integer of a query (0 if it yields no row).
  absl::StatusOr<int64_t> QueryInt(absl::string_view sql);

  int64_t LastInsertRowId() const;
  bool IsReadOnly() const;  // sqlite3_db_readonly("main")
  sqlite3* raw() const { return db_; }
  const std::string& path() const { return path_; }

 private:
  Database(sqlite3* db, std::string path) : db_(db), path_(std::move(path)) {}

  sqlite3* db_ = nullptr;
  std::string path_;
  absl::flat_hash_map<std::string, std::unique_ptr<Statement>> cache_;
};

// BEGIN IMMEDIATE on construction (Begin()), ROLLBACK on destruction unless
// Commit() succeeded. IMMEDIATE takes the write lock up front, so a busy
// database fails at Begin() (Unavailable after the busy timeout) and never
// half-way through a write.
class Transaction {
 public:
  static absl::StatusOr<Transaction> Begin(Database& db);
  // BEGIN DEFERRED: for a consistent multi-statement read (a WAL snapshot
  // taken at the first read), or a write that must not lock attached
  // databases up front.
  static absl::StatusOr<Transaction> BeginDeferred(Database& db);
  Transaction(Transaction&& o) noexcept : db_(o.db_) { o.db_ = nullptr; }
  Transaction(const Transaction&) = delete;
  Transaction& operator=(const Transaction&) = delete;
  ~Transaction();

  // On failure the transaction is rolled back (SQLite may already have done
  // so, e.g. on SQLITE_FULL) and the status returned.
  absl::Status Commit();

 private:
  explicit Transaction(Database* db) : db_(db) {}
  Database* db_;
};

}  // namespace topomap::storage

#endif  // TOPOMAP_STORAGE_SQLITE_DB_H_
