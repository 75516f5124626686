#include "storage/pg_db.h"

#include <charconv>
#include <cmath>
#include <cstdlib>
#include <pqxx/pqxx>
#include <utility>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "core/common/status_macros.h"

namespace topomap::storage {

// pqxx::connection is an alias, which a header cannot forward-declare.
struct PgConnection {
  explicit PgConnection(const std::string& uri) : c(uri) {}
  pqxx::connection c;
};

namespace {

std::string FormatDouble(double v) {
  if (std::isnan(v)) return "NaN";
  if (std::isinf(v)) return v > 0 ? "Infinity" : "-Infinity";
  char buf[64];
  // Shortest representation that reads back to the same bits (-0 too).
  const auto r = std::to_chars(buf, buf + sizeof(buf), v);
  return std::string(buf, r.ptr);
}

// Primary keys of the tables written with INSERT OR REPLACE.
std::vector<std::string> PrimaryKey(absl::string_view table) {
  if (table == "checkpoints") return {"map"};
  if (table == "gcs_nodes") return {"map", "sensor", "id"};
  return {};
}

}  // namespace

absl::Status PgStatus(const std::exception& e, absl::string_view context) {
  const std::string msg =
      absl::StrCat(context, ": ", absl::StripTrailingAsciiWhitespace(e.what()));
  if (dynamic_cast<const pqxx::unique_violation*>(&e) != nullptr) {
    return absl::AlreadyExistsError(msg);
  }
  if (dynamic_cast<const pqxx::integrity_constraint_violation*>(&e) !=
      nullptr) {
    return absl::FailedPreconditionError(msg);
  }
  if (dynamic_cast<const pqxx::broken_connection*>(&e) != nullptr ||
      dynamic_cast<const pqxx::in_doubt_error*>(&e) != nullptr ||
      dynamic_cast<const pqxx::transaction_rollback*>(&e) != nullptr) {
    return absl::UnavailableError(msg);
  }
  if (dynamic_cast<const pqxx::insufficient_resources*>(&e) != nullptr) {
    return absl::ResourceExhaustedError(msg);
  }
  if (const auto* sql = dynamic_cast<const pqxx::sql_error*>(&e)) {
    const std::string& state = sql->sqlstate();
    // 55P03 lock_not_available, 57014 query_canceled, 57P01..03 shutdown.
    if (state == "55P03" || absl::StartsWith(state, "57")) {
      return absl::UnavailableError(msg);
    }
    if (state == "XX001" || state == "XX002") return absl::DataLossError(msg);
  }
  return absl::InternalError(msg);
}

// The session is gone: the connection broke, or the server ended it
// (57P01 admin shutdown, 57P02 crash shutdown, 57P03 cannot connect now).
bool SessionLost(const std::exception& e) {
  if (dynamic_cast<const pqxx::broken_connection*>(&e) != nullptr) return true;
  const auto* sql = dynamic_cast<const pqxx::sql_error*>(&e);
  return sql != nullptr && absl::StartsWith(sql->sqlstate(), "57P");
}

std::string TranslateSql(absl::string_view sql) {
  std::string in(sql);
  std::string suffix;
  if (absl::StartsWith(in, "INSERT OR IGNORE INTO ")) {
    in = absl::StrCat("INSERT INTO ", in.substr(22));
    suffix = " ON CONFLICT DO NOTHING";
  } else if (absl::StartsWith(in, "INSERT OR REPLACE INTO ")) {
    in = absl::StrCat("INSERT INTO ", in.substr(23));
    const size_t open = in.find('(');
    const size_t close = in.find(')', open);
    const std::string table(absl::StripAsciiWhitespace(
        absl::string_view(in).substr(12, open - 12)));
    const std::vector<std::string> key = PrimaryKey(table);
    std::vector<std::string> sets;
    for (absl::string_view column :
         absl::StrSplit(in.substr(open + 1, close - open - 1), ',')) {
      const std::string c(absl::StripAsciiWhitespace(column));
      if (std::find(key.begin(), key.end(), c) != key.end()) continue;
      sets.push_back(absl::StrCat(c, " = excluded.", c));
    }
    suffix = absl::StrCat(" ON CONFLICT (", absl::StrJoin(key, ", "),
                          ") DO UPDATE SET ", absl::StrJoin(sets, ", "));
  }
  std::string out;
  out.reserve(in.size() + suffix.size() + 16);
  int next = 1;
  for (size_t i = 0; i < in.size(); ++i) {
    if (in[i] != '?') {
      out += in[i];
      continue;
    }
    size_t j = i + 1;
    while (j < in.size() && absl::ascii_isdigit(in[j])) ++j;
    if (j > i + 1) {
      absl::StrAppend(&out, "$", in.substr(i + 1, j - i - 1));
      i = j - 1;
    } else {
      absl::StrAppend(&out, "$", next++);
    }
  }
  return out + suffix;
}

std::string PgArray(absl::Span<const int64_t> values) {
  std::string out = "{";
  for (size_t i = 0; i < values.size(); ++i) {
    if (i > 0) out += ',';
    absl::StrAppend(&out, values[i]);
  }
  return out + "}";
}

std::string PgArray(absl::Span<const double> values) {
  std::string out = "{";
  for (size_t i = 0; i < values.size(); ++i) {
    if (i > 0) out += ',';
    out += FormatDouble(values[i]);
  }
  return out + "}";
}

std::string PgByteaArray(absl::Span<const std::vector<uint8_t>> values) {
  static constexpr char kHex[] = "0123456789abcdef";
  size_t size = 2;
  for (const auto& v : values) size += 2 * v.size() + 6;
  std::string out;
  out.reserve(size);
  out += '{';
  for (size_t i = 0; i < values.size(); ++i) {
    if (i > 0) out += ',';
    // "\\x..." : the array literal's quotes, its escaped backslash, hex.
    out += "\"\\\\x";
    for (const uint8_t b : values[i]) {
      out += kHex[b >> 4];
      out += kHex[b & 15];
    }
    out += '"';
  }
  return out + "}";
}

// -------------------------------------------------------------- PgStatement

PgStatement::PgStatement(PgDatabase* db, std::string name, std::string sql)
    : db_(db), name_(std::move(name)), sql_(std::move(sql)) {}

PgStatement::~PgStatement() = default;

PgStatement& PgStatement::Bind(int index, int64_t value) {
  if (index > static_cast<int>(params_.size())) params_.resize(index);
  params_[index - 1] = absl::StrCat(value);
  return *this;
}

PgStatement& PgStatement::Bind(int index, double value) {
  if (index > static_cast<int>(params_.size())) params_.resize(index);
  params_[index - 1] = FormatDouble(value);
  return *this;
}

PgStatement& PgStatement::Bind(int index, absl::string_view text) {
  if (index > static_cast<int>(params_.size())) params_.resize(index);
  params_[index - 1] = std::string(text);
  return *this;
}

PgStatement& PgStatement::BindBlob(int index, absl::Span<const uint8_t> blob) {
  if (index > static_cast<int>(params_.size())) params_.resize(index);
  static constexpr char kHex[] = "0123456789abcdef";
  std::string hex;
  hex.resize(2 + 2 * blob.size());
  hex[0] = '\\';
  hex[1] = 'x';
  for (size_t i = 0; i < blob.size(); ++i) {
    hex[2 + 2 * i] = kHex[blob[i] >> 4];
    hex[3 + 2 * i] = kHex[blob[i] & 15];
  }
  params_[index - 1] = std::move(hex);
  return *this;
}

PgStatement& PgStatement::BindNull(int index) {
  if (index > static_cast<int>(params_.size())) params_.resize(index);
  params_[index - 1].reset();
  return *this;
}

absl::StatusOr<bool> PgStatement::Step() {
  if (result_ == nullptr) {
    absl::StatusOr<pqxx::result> r = db_->Execute(name_, sql_, &params_);
    if (!r.ok()) return r.status();
    result_ = std::make_unique<pqxx::result>(*std::move(r));
    row_ = -1;
  }
  blobs_.clear();
  ++row_;
  return row_ < static_cast<int>(result_->size());
}

absl::Status PgStatement::Run() {
  result_.reset();
  absl::StatusOr<pqxx::result> r = db_->Execute(name_, sql_, &params_);
  return r.status();
}

const char* PgStatement::Field(int column) const {
  if (result_ == nullptr || row_ < 0 ||
      row_ >= static_cast<int>(result_->size())) {
    return nullptr;
  }
  const pqxx::field f = (*result_)[row_][column];
  return f.is_null() ? nullptr : f.c_str();
}

bool PgStatement::IsNull(int column) const { return Field(column) == nullptr; }

int64_t PgStatement::ColumnInt(int column) const {
  const char* f = Field(column);
  return f == nullptr ? 0 : std::strtoll(f, nullptr, 10);
}

double PgStatement::ColumnDouble(int column) const {
  const char* f = Field(column);
  // strtod reads "NaN", "Infinity" and "-Infinity" as PostgreSQL prints
  // them; the C locale is the process's (nothing here calls setlocale).
  return f == nullptr ? 0.0 : std::strtod(f, nullptr);
}

std::string PgStatement::ColumnText(int column) const {
  const char* f = Field(column);
  return f == nullptr ? std::string() : std::string(f);
}

absl::Span<const uint8_t> PgStatement::ColumnBlob(int column) const {
  auto it = blobs_.find(column);
  if (it == blobs_.end()) {
    std::vector<uint8_t> bytes;
    if (Field(column) != nullptr) {
      const pqxx::binarystring b((*result_)[row_][column]);
      bytes.assign(b.data(), b.data() + b.size());
    }
    it = blobs_.emplace(column, std::move(bytes)).first;
  }
  return it->second;
}

void PgStatement::Reset() {
  params_.clear();
  result_.reset();
  blobs_.clear();
  row_ = -1;
}

// --------------------------------------------------------------- PgDatabase

PgDatabase::PgDatabase(std::string uri, std::unique_ptr<PgConnection> conn)
    : uri_(std::move(uri)), conn_(std::move(conn)) {}

PgDatabase::~PgDatabase() {
  cache_.clear();
  txn_.reset();
}

absl::StatusOr<std::unique_ptr<PgDatabase>> PgDatabase::Open(
    const std::string& uri) {
  try {
    auto conn = std::make_unique<PgConnection>(uri);
    return std::unique_ptr<PgDatabase>(new PgDatabase(uri, std::move(conn)));
  } catch (const std::exception& e) {
    // A connection string may hold a password: not in the message.
    absl::Status s = PgStatus(e, "connecting to PostgreSQL");
    if (s.code() == absl::StatusCode::kInternal) {
      return absl::UnavailableError(s.message());
    }
    return s;
  }
}

absl::Status PgDatabase::Failed(const std::exception& e,
                                absl::string_view context) {
  if (SessionLost(e)) broken_ = true;
  return PgStatus(e, context);
}

absl::Status PgDatabase::ReconnectIfBroken() {
  if (!broken_ || txn_ != nullptr) return absl::OkStatus();
  try {
    auto conn = std::make_unique<PgConnection>(uri_);
    for (const auto& [sql, statement] : cache_) {
      conn->c.prepare(statement->name_, statement->sql_);
    }
    conn_ = std::move(conn);
    broken_ = false;
    return absl::OkStatus();
  } catch (const std::exception& e) {
    // Not the connection string: it may hold a password.
    return absl::UnavailableError(
        absl::StrCat("reconnecting to PostgreSQL: ",
                     absl::StripTrailingAsciiWhitespace(e.what())));
  }
}

absl::StatusOr<pqxx::result> PgDatabase::Execute(
    const std::string& name, const std::string& sql,
    const std::vector<std::optional<std::string>>* params) {
  TOPOMAP_RETURN_IF_ERROR(ReconnectIfBroken());
  try {
    auto run = [&](pqxx::transaction_base& t) -> pqxx::result {
      if (name.empty()) return t.exec(sql);
      std::vector<const char*> values;
      values.reserve(params->size());
      for (const auto& p : *params) {
        values.push_back(p.has_value() ? p->c_str() : nullptr);
      }
      return t.exec_prepared(name, pqxx::prepare::make_dynamic_params(values));
    };
    if (txn_ != nullptr) return run(*txn_);
    pqxx::nontransaction t(conn_->c);
    return run(t);
  } catch (const std::exception& e) {
    return Failed(e, sql);
  }
}

absl::Status PgDatabase::Exec(absl::string_view sql) {
  return Execute("", std::string(sql), nullptr).status();
}

absl::StatusOr<PgScopedStatement> PgDatabase::Cached(absl::string_view sql) {
  auto it = cache_.find(sql);
  if (it == cache_.end()) {
    TOPOMAP_RETURN_IF_ERROR(ReconnectIfBroken());
    const std::string name = absl::StrCat("s", cache_.size() + 1);
    const std::string translated = TranslateSql(sql);
    try {
      conn_->c.prepare(name, translated);
    } catch (const std::exception& e) {
      return Failed(e, translated);
    }
    it = cache_
             .emplace(std::string(sql),
                      std::make_unique<PgStatement>(this, name, translated))
             .first;
  }
  it->second->Reset();
  return PgScopedStatement(it->second.get());
}

absl::StatusOr<int64_t> PgDatabase::QueryInt(absl::string_view sql) {
  absl::StatusOr<pqxx::result> r = Execute("", std::string(sql), nullptr);
  if (!r.ok()) return r.status();
  if (r->empty() || (*r)[0][0].is_null()) return 0;
  return std::strtoll((*r)[0][0].c_str(), nullptr, 10);
}

absl::StatusOr<int64_t> PgDatabase::LastInsertRowId() {
  return QueryInt("SELECT lastval()");
}

// ------------------------------------------------------------ PgTransaction

absl::StatusOr<PgTransaction> PgTransaction::Open(
    PgDatabase& db,
    const std::function<std::unique_ptr<pqxx::transaction_base>(PgConnection&)>&
        begin) {
  if (db.txn_ != nullptr) {
    return absl::InternalError("a transaction is already open");
  }
  // Twice at most: a connection found gone at BEGIN, where nothing had
  // run yet, is replaced and the transaction begun again.
  for (int attempt = 0;; ++attempt) {
    TOPOMAP_RETURN_IF_ERROR(db.ReconnectIfBroken());
    try {
      db.txn_ = begin(*db.conn_);
      return PgTransaction(&db);
    } catch (const std::exception& e) {
      absl::Status s = db.Failed(e, "BEGIN");
      if (!db.broken_ || attempt > 0) return s;
    }
  }
}

absl::StatusOr<PgTransaction> PgTransaction::Begin(PgDatabase& db) {
  return Open(db, [](PgConnection& c) {
    return std::unique_ptr<pqxx::transaction_base>(
        std::make_unique<pqxx::work>(c.c));
  });
}

absl::StatusOr<PgTransaction> PgTransaction::BeginReadSnapshot(PgDatabase& db) {
  return Open(db, [](PgConnection& c) {
    return std::unique_ptr<pqxx::transaction_base>(
        std::make_unique<
            pqxx::transaction<pqxx::repeatable_read, pqxx::read_only>>(c.c));
  });
}

PgTransaction::~PgTransaction() {
  if (db_ == nullptr) return;
  try {
    db_->txn_.reset();  // pqxx aborts an uncommitted transaction
  } catch (...) {
  }
}

absl::Status PgTransaction::Commit() {
  PgDatabase* db = std::exchange(db_, nullptr);
  if (db == nullptr) return absl::InternalError("no transaction");
  absl::Status status;
  try {
    db->txn_->commit();
  } catch (const std::exception& e) {
    status = db->Failed(e, "COMMIT");
    if (status.code() == absl::StatusCode::kInternal) {
      status = absl::UnavailableError(status.message());
    }
  }
  try {
    db->txn_.reset();
  } catch (...) {
  }
  return status;
}

}  // namespace topomap::storage
