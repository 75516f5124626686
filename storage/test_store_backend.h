#ifndef TOPOMAP_STORAGE_TEST_STORE_BACKEND_H_
#define TOPOMAP_STORAGE_TEST_STORE_BACKEND_H_

// The stores the store tests run on (value-parameterised gtest): SQLite in
// a temporary folder, and PostgreSQL in a new database of the process's
// own test server (pg_test_server.h).

#include <gtest/gtest.h>

#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "absl/strings/match.h"
#include "core/engine/map_store.h"
#include "storage/pg_db.h"
#include "storage/pg_test_server.h"
#include "storage/postgres_store.h"
#include "storage/sqlite_db.h"
#include "storage/sqlite_store.h"
#include "storage/test_dir.h"

namespace topomap::storage::testing {

enum class Backend { kSqlite, kPostgres };

inline std::string BackendName(const ::testing::TestParamInfo<Backend>& info) {
  return info.param == Backend::kSqlite ? "Sqlite" : "Postgres";
}

// One empty store location for a test: a file, or a database.
class TestStoreLocation {
 public:
  explicit TestStoreLocation(Backend backend) : backend_(backend) {
    if (backend == Backend::kSqlite) {
      spec_ = dir_.File("s.db");
      return;
    }
    PgTestServer* server = PgTestServer::Shared();
    if (server == nullptr) {
      ADD_FAILURE() << "no PostgreSQL test server (see stderr)";
      return;
    }
    absl::StatusOr<std::string> uri = server->CreateDatabase();
    EXPECT_TRUE(uri.ok()) << uri.status();
    if (uri.ok()) spec_ = *uri;
  }

  Backend backend() const { return backend_; }
  // The SQLite path or the PostgreSQL URI.
  const std::string& spec() const { return spec_; }
  const TempDir& dir() const { return dir_; }

  // A new store on the location (a fresh connection); null on failure.
  std::unique_ptr<engine::MapStore> Open() const {
    if (backend_ == Backend::kSqlite) {
      StoreOptions options;
      options.path = spec_;
      auto store = SqliteStore::Open(options);
      EXPECT_TRUE(store.ok()) << store.status();
      if (!store.ok()) return nullptr;
      return *std::move(store);
    }
    auto store = PostgresStore::Open({.uri = spec_});
    EXPECT_TRUE(store.ok()) << store.status();
    if (!store.ok()) return nullptr;
    return *std::move(store);
  }

  // Plain SQL on the location, over a connection of its own.
  absl::StatusOr<int64_t> QueryInt(const std::string& sql) const {
    if (backend_ == Backend::kSqlite) {
      absl::StatusOr<Database> db = Database::Open(spec_, {});
      if (!db.ok()) return db.status();
      return db->QueryInt(sql);
    }
    absl::StatusOr<std::unique_ptr<PgDatabase>> db = PgDatabase::Open(spec_);
    if (!db.ok()) return db.status();
    return (*db)->QueryInt(sql);
  }
  absl::Status Exec(const std::string& sql) const {
    if (backend_ == Backend::kSqlite) {
      absl::StatusOr<Database> db = Database::Open(spec_, {});
      if (!db.ok()) return db.status();
      return db->Exec(sql);
    }
    absl::StatusOr<std::unique_ptr<PgDatabase>> db = PgDatabase::Open(spec_);
    if (!db.ok()) return db.status();
    return (*db)->Exec(sql);
  }

 private:
  const Backend backend_;
  TempDir dir_;
  std::string spec_;
};

}  // namespace topomap::storage::testing

#endif  // TOPOMAP_STORAGE_TEST_STORE_BACKEND_H_
