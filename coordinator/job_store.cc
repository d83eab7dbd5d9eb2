#include "coordinator/job_store.h"

#include <sqlite3.h>

#include <chrono>
#include <limits>
#include <mutex>
#include <utility>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/string_view.h"

namespace pb {
namespace {

// Bump when the table changes; Open refuses files written by a newer build.
constexpr int kSchemaVersion = 1;
// How long a write waits for another connection (process) holding the write lock.
constexpr int kBusyTimeoutMs = 5000;

constexpr EditState kAllStates[] = {EditState::kQueued, EditState::kRunning, EditState::kSucceeded,
                                    EditState::kFailed, EditState::kCancelled};

// seq keeps submission order exactly (timestamps can tie); AUTOINCREMENT never reuses one.
constexpr char kCreateTable[] = R"sql(
CREATE TABLE jobs (
  seq INTEGER PRIMARY KEY AUTOINCREMENT,
  id TEXT NOT NULL UNIQUE,
  state TEXT NOT NULL,
  config_json TEXT NOT NULL,
  mesh_file TEXT NOT NULL,
  out_dir TEXT NOT NULL,
  step INTEGER NOT NULL,
  total_steps INTEGER NOT NULL,
  error TEXT NOT NULL,
  renderer TEXT NOT NULL,
  attempts INTEGER NOT NULL,
  cancel_requested INTEGER NOT NULL,
  created_ms INTEGER NOT NULL,
  updated_ms INTEGER NOT NULL
);
CREATE INDEX jobs_by_state ON jobs (state, seq);
)sql";

// Every SELECT of whole records lists the columns in this order (see ReadRecord).
constexpr char kColumns[] =
    "id, state, config_json, mesh_file, out_dir, step, total_steps, error, renderer, attempts, "
    "cancel_requested, created_ms, updated_ms";
constexpr char kUpdateSql[] =
    "UPDATE jobs SET state = ?, config_json = ?, mesh_file = ?, out_dir = ?, step = ?, "
    "total_steps = ?, error = ?, renderer = ?, attempts = ?, cancel_requested = ?, "
    "updated_ms = ? WHERE id = ?";
constexpr char kProgressSql[] = "UPDATE jobs SET step = ?, updated_ms = ? WHERE id = ?";
constexpr char kSeqOfSql[] = "SELECT seq FROM jobs WHERE id = ?";
constexpr char kCountSql[] = "SELECT state, COUNT(*) FROM jobs GROUP BY state";

int64_t NowMs() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

struct DbCloser {
  void operator()(sqlite3* db) const { sqlite3_close_v2(db); }
};
struct StmtFinalizer {
  void operator()(sqlite3_stmt* stmt) const { sqlite3_finalize(stmt); }
};
using Db = std::unique_ptr<sqlite3, DbCloser>;
using Stmt = std::unique_ptr<sqlite3_stmt, StmtFinalizer>;

// Binds parameters left to right and remembers the first failure. Text is bound without a copy:
// callers keep the bound strings alive until the statement is reset.
class Binder {
 public:
  explicit Binder(sqlite3_stmt* stmt) : stmt_(stmt) {}
  Binder& Text(std::string_view text) {
    // A null pointer would bind SQL NULL; an empty string must stay an empty string.
    return Check(sqlite3_bind_text64(stmt_, ++index_, text.empty() ? "" : text.data(), text.size(),
                                     SQLITE_STATIC, SQLITE_UTF8));
  }
  Binder& Int(int64_t value) { return Check(sqlite3_bind_int64(stmt_, ++index_, value)); }
  int rc() const { return rc_; }

 private:
  Binder& Check(int rc) {
    if (rc_ == SQLITE_OK) rc_ = rc;
    return *this;
  }
  sqlite3_stmt* stmt_;
  int index_ = 0;
  int rc_ = SQLITE_OK;
};

// Resets a shared prepared statement when a call is done with it, so that it holds no read
// snapshot open between calls and drops references to the caller's strings.
class StmtUse {
 public:
  explicit StmtUse(const Stmt& stmt) : stmt_(stmt.get()) {}
  ~StmtUse() {
    sqlite3_reset(stmt_);
    sqlite3_clear_bindings(stmt_);
  }
  StmtUse(const StmtUse&) = delete;
  StmtUse& operator=(const StmtUse&) = delete;
  sqlite3_stmt* get() const { return stmt_; }

 private:
  sqlite3_stmt* stmt_;
};

std::string ColumnText(sqlite3_stmt* stmt, int column) {
  // sqlite3_column_text before sqlite3_column_bytes, as the SQLite docs require.
  const auto* text = reinterpret_cast<const char*>(sqlite3_column_text(stmt, column));
  return text ? std::string(text, sqlite3_column_bytes(stmt, column)) : std::string();
}

absl::StatusCode CodeFor(int rc) {
  switch (rc & 0xff) {
    case SQLITE_BUSY:
    case SQLITE_LOCKED:
      return absl::StatusCode::kUnavailable;
    case SQLITE_CORRUPT:
    case SQLITE_NOTADB:
      return absl::StatusCode::kDataLoss;
    case SQLITE_CANTOPEN:
      return absl::StatusCode::kFailedPrecondition;
    case SQLITE_READONLY:
    case SQLITE_PERM:
      return absl::StatusCode::kPermissionDenied;
    case SQLITE_FULL:
      return absl::StatusCode::kResourceExhausted;
    default:
      return absl::StatusCode::kInternal;
  }
}

// Binding a whole record's fields, shared by Insert and Update.
void BindFields(const JobRecord& r, Binder& bind) {
  bind.Text(EditStateName(r.state))
      .Text(r.config_json)
      .Text(r.mesh_file)
      .Text(r.out_dir)
      .Int(r.step)
      .Int(r.total_steps)
      .Text(r.error)
      .Text(r.renderer)
      .Int(r.attempts)
      .Int(r.cancel_requested ? 1 : 0);
}

absl::Status CheckWritable(const JobRecord& r) {
  if (r.id.empty()) return absl::InvalidArgumentError("job record has an empty id");
  if (!ParseEditState(EditStateName(r.state)))
    return absl::InvalidArgumentError(
        absl::StrCat("job ", r.id, " has an invalid state ", static_cast<int>(r.state)));
  return absl::OkStatus();
}

}  // namespace

const char* EditStateName(EditState state) {
  switch (state) {
    case EditState::kQueued:
      return "queued";
    case EditState::kRunning:
      return "running";
    case EditState::kSucceeded:
      return "succeeded";
    case EditState::kFailed:
      return "failed";
    case EditState::kCancelled:
      return "cancelled";
  }
  return "unknown";
}

std::optional<EditState> ParseEditState(std::string_view name) {
  for (EditState state : kAllStates)
    if (name == EditStateName(state)) return state;
  return std::nullopt;
}

bool IsTerminal(EditState state) {
  return state == EditState::kSucceeded || state == EditState::kFailed ||
         state == EditState::kCancelled;
}

struct JobStore::Impl {
  std::string path;
  std::mutex mu;  // one connection, one caller at a time
  Db db;          // declared before the statements, so it is closed after they are finalized
  Stmt insert, get, update, progress, seq_of, list_all, list_state, unfinished, count;

  // Every SQLite failure reads "job store <file>: <op>: <sqlite's message>".
  absl::Status Error(int rc, absl::string_view op) const {
    return absl::Status(CodeFor(rc),
                        absl::StrCat("job store ", path, ": ", op, ": ", sqlite3_errmsg(db.get())));
  }

  absl::Status Exec(const char* sql, absl::string_view op) {
    const int rc = sqlite3_exec(db.get(), sql, nullptr, nullptr, nullptr);
    return rc == SQLITE_OK ? absl::OkStatus() : Error(rc, op);
  }

  absl::StatusOr<Stmt> Prepare(const std::string& sql, absl::string_view op) {
    sqlite3_stmt* raw = nullptr;
    const int rc = sqlite3_prepare_v3(db.get(), sql.c_str(), static_cast<int>(sql.size() + 1),
                                      SQLITE_PREPARE_PERSISTENT, &raw, nullptr);
    Stmt stmt(raw);
    if (rc != SQLITE_OK) return Error(rc, op);
    return stmt;
  }

  // The first column of a one-row query such as a PRAGMA.
  absl::StatusOr<std::string> QueryText(const char* sql, absl::string_view op) {
    ASSIGN_OR_RETURN(Stmt stmt, Prepare(sql, op));
    const int rc = sqlite3_step(stmt.get());
    if (rc == SQLITE_DONE)
      return absl::InternalError(absl::StrCat("job store ", path, ": ", op, ": no result row"));
    if (rc != SQLITE_ROW) return Error(rc, op);
    return ColumnText(stmt.get(), 0);
  }

  absl::StatusOr<int> UserVersion() {
    ASSIGN_OR_RETURN(std::string text, QueryText("PRAGMA user_version", "reading schema version"));
    int version = 0;
    if (!absl::SimpleAtoi(text, &version))
      return absl::DataLossError(
          absl::StrCat("job store ", path, ": schema version '", text, "' is not a number"));
    return version;
  }

  absl::Status CheckVersion(int version) const {
    if (version > kSchemaVersion)
      return absl::FailedPreconditionError(
          absl::StrCat("job store ", path, " has schema version ", version, ", newer than version ",
                       kSchemaVersion, " that this build knows; run a newer paintbrush"));
    if (version < 0)
      return absl::FailedPreconditionError(
          absl::StrCat("job store ", path, " has unknown schema version ", version));
    return absl::OkStatus();
  }

  // Creates the table in a fresh file. Under a write lock, so two processes opening the same
  // new file do not both create it.
  absl::Status CreateSchemaIfNew() {
    RETURN_IF_ERROR(Exec("BEGIN IMMEDIATE", "starting schema creation"));
    absl::Status status = CreateSchemaLocked();
    if (!status.ok()) {
      sqlite3_exec(db.get(), "ROLLBACK", nullptr, nullptr, nullptr);
      return status;
    }
    return Exec("COMMIT", "committing schema");
  }

  absl::Status CreateSchemaLocked() {
    ASSIGN_OR_RETURN(int version, UserVersion());
    RETURN_IF_ERROR(CheckVersion(version));
    if (version == kSchemaVersion) return absl::OkStatus();
    ASSIGN_OR_RETURN(std::string tables,
                     QueryText("SELECT COUNT(*) FROM sqlite_master", "listing existing tables"));
    if (tables != "0")
      return absl::FailedPreconditionError(
          absl::StrCat("job store ", path, " is a SQLite database of something else (", tables,
                       " schema objects, no job store schema version)"));
    RETURN_IF_ERROR(Exec(kCreateTable, "creating the jobs table"));
    const std::string set_version = absl::StrCat("PRAGMA user_version = ", kSchemaVersion);
    return Exec(set_version.c_str(), "setting schema version");
  }

  absl::Status PrepareAll() {
    const std::string select = absl::StrCat("SELECT ", kColumns, " FROM jobs ");
    ASSIGN_OR_RETURN(insert,
                     Prepare(absl::StrCat("INSERT INTO jobs (", kColumns,
                                          ") VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)"),
                             "preparing insert"));
    ASSIGN_OR_RETURN(get, Prepare(select + "WHERE id = ?", "preparing get"));
    ASSIGN_OR_RETURN(update, Prepare(kUpdateSql, "preparing update"));
    ASSIGN_OR_RETURN(progress, Prepare(kProgressSql, "preparing progress update"));
    ASSIGN_OR_RETURN(seq_of, Prepare(kSeqOfSql, "preparing paging lookup"));
    ASSIGN_OR_RETURN(list_all,
                     Prepare(select + "WHERE seq < ? ORDER BY seq DESC LIMIT ?", "preparing list"));
    ASSIGN_OR_RETURN(list_state,
                     Prepare(select + "WHERE state = ? AND seq < ? ORDER BY seq DESC LIMIT ?",
                             "preparing list by state"));
    ASSIGN_OR_RETURN(
        unfinished, Prepare(select + "WHERE state IN (?, ?) ORDER BY seq", "preparing unfinished"));
    ASSIGN_OR_RETURN(count, Prepare(kCountSql, "preparing count"));
    return absl::OkStatus();
  }

  absl::Status Bound(const Binder& bind, absl::string_view op) const {
    return bind.rc() == SQLITE_OK ? absl::OkStatus() : Error(bind.rc(), op);
  }

  // Runs a write statement; NOT_FOUND when it matched no job.
  absl::Status StepWrite(sqlite3_stmt* stmt, const std::string& id, absl::string_view op) {
    const int rc = sqlite3_step(stmt);
    if (rc != SQLITE_DONE) return Error(rc, op);
    if (sqlite3_changes(db.get()) == 0) return NotFound(id);
    return absl::OkStatus();
  }

  absl::Status NotFound(const std::string& id) const {
    return absl::NotFoundError(absl::StrCat("job store ", path, ": no job '", id, "'"));
  }

  absl::StatusOr<JobRecord> ReadRecord(sqlite3_stmt* stmt) const {
    JobRecord r;
    r.id = ColumnText(stmt, 0);
    const std::string state = ColumnText(stmt, 1);
    const std::optional<EditState> parsed = ParseEditState(state);
    if (!parsed)
      return absl::DataLossError(
          absl::StrCat("job store ", path, ": job '", r.id, "' has unknown state '", state, "'"));
    r.state = *parsed;
    r.config_json = ColumnText(stmt, 2);
    r.mesh_file = ColumnText(stmt, 3);
    r.out_dir = ColumnText(stmt, 4);
    r.step = sqlite3_column_int(stmt, 5);
    r.total_steps = sqlite3_column_int(stmt, 6);
    r.error = ColumnText(stmt, 7);
    r.renderer = ColumnText(stmt, 8);
    r.attempts = sqlite3_column_int(stmt, 9);
    r.cancel_requested = sqlite3_column_int(stmt, 10) != 0;
    r.created_ms = sqlite3_column_int64(stmt, 11);
    r.updated_ms = sqlite3_column_int64(stmt, 12);
    return r;
  }

  absl::StatusOr<std::vector<JobRecord>> ReadAll(sqlite3_stmt* stmt, absl::string_view op) const {
    std::vector<JobRecord> records;
    for (;;) {
      const int rc = sqlite3_step(stmt);
      if (rc == SQLITE_DONE) return records;
      if (rc != SQLITE_ROW) return Error(rc, op);
      ASSIGN_OR_RETURN(JobRecord r, ReadRecord(stmt));
      records.push_back(std::move(r));
    }
  }
};

JobStore::JobStore(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
JobStore::~JobStore() = default;

absl::StatusOr<std::unique_ptr<JobStore>> JobStore::Open(const std::string& path) {
  auto impl = std::make_unique<Impl>();
  impl->path = path;
  sqlite3* raw = nullptr;
  // NOMUTEX: Impl::mu already serializes every use of the connection.
  const int rc =
      sqlite3_open_v2(path.c_str(), &raw,
                      SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_NOMUTEX, nullptr);
  impl->db.reset(raw);
  if (rc != SQLITE_OK) {
    if (!raw) return absl::ResourceExhaustedError(absl::StrCat("job store ", path, ": no memory"));
    return impl->Error(rc, "opening");
  }
  sqlite3_extended_result_codes(raw, 1);
  sqlite3_busy_timeout(raw, kBusyTimeoutMs);
  // SQLite quietly falls back to read-only for a write-protected file; the store must write.
  if (sqlite3_db_readonly(raw, "main") == 1)
    return absl::PermissionDeniedError(absl::StrCat("job store ", path, " is not writable"));

  // The first read is where a file that is not a database shows itself.
  ASSIGN_OR_RETURN(int version, impl->UserVersion());
  RETURN_IF_ERROR(impl->CheckVersion(version));
  // WAL: readers never block the writer; NORMAL: a commit survives a killed process (only a power
  // cut can lose the last few), without an fsync per progress update.
  ASSIGN_OR_RETURN(std::string mode,
                   impl->QueryText("PRAGMA journal_mode = WAL", "switching to WAL"));
  if (mode != "wal")
    return absl::FailedPreconditionError(absl::StrCat(
        "job store ", path, ": the file system does not support WAL (journal mode is ", mode, ")"));
  RETURN_IF_ERROR(impl->Exec("PRAGMA synchronous = NORMAL", "setting synchronous mode"));
  if (version < kSchemaVersion) RETURN_IF_ERROR(impl->CreateSchemaIfNew());
  RETURN_IF_ERROR(impl->PrepareAll());
  return std::unique_ptr<JobStore>(new JobStore(std::move(impl)));
}

absl::Status JobStore::Insert(const JobRecord& record) {
  RETURN_IF_ERROR(CheckWritable(record));
  std::lock_guard<std::mutex> lock(impl_->mu);
  StmtUse use(impl_->insert);
  const int64_t now = NowMs();
  Binder bind(use.get());
  bind.Text(record.id);
  BindFields(record, bind);
  bind.Int(now).Int(now);
  RETURN_IF_ERROR(impl_->Bound(bind, "binding insert"));
  const int rc = sqlite3_step(use.get());
  if (rc == SQLITE_CONSTRAINT_UNIQUE)
    return absl::AlreadyExistsError(
        absl::StrCat("job store ", impl_->path, ": job '", record.id, "' already exists"));
  if (rc != SQLITE_DONE) return impl_->Error(rc, absl::StrCat("inserting job '", record.id, "'"));
  return absl::OkStatus();
}

absl::StatusOr<JobRecord> JobStore::Get(const std::string& id) const {
  std::lock_guard<std::mutex> lock(impl_->mu);
  StmtUse use(impl_->get);
  Binder bind(use.get());
  bind.Text(id);
  RETURN_IF_ERROR(impl_->Bound(bind, "binding get"));
  const int rc = sqlite3_step(use.get());
  if (rc == SQLITE_DONE) return impl_->NotFound(id);
  if (rc != SQLITE_ROW) return impl_->Error(rc, absl::StrCat("reading job '", id, "'"));
  return impl_->ReadRecord(use.get());
}

absl::Status JobStore::Update(const JobRecord& record) {
  RETURN_IF_ERROR(CheckWritable(record));
  std::lock_guard<std::mutex> lock(impl_->mu);
  StmtUse use(impl_->update);
  Binder bind(use.get());
  BindFields(record, bind);
  bind.Int(NowMs()).Text(record.id);
  RETURN_IF_ERROR(impl_->Bound(bind, "binding update"));
  return impl_->StepWrite(use.get(), record.id, absl::StrCat("updating job '", record.id, "'"));
}

absl::Status JobStore::UpdateProgress(const std::string& id, int step) {
  std::lock_guard<std::mutex> lock(impl_->mu);
  StmtUse use(impl_->progress);
  Binder bind(use.get());
  bind.Int(step).Int(NowMs()).Text(id);
  RETURN_IF_ERROR(impl_->Bound(bind, "binding progress update"));
  return impl_->StepWrite(use.get(), id, absl::StrCat("updating progress of job '", id, "'"));
}

absl::StatusOr<std::vector<JobRecord>> JobStore::List(std::optional<EditState> state, int limit,
                                                      const std::string& before_id) const {
  if (limit <= 0)
    return absl::InvalidArgumentError(absl::StrCat("job list limit must be positive, got ", limit));
  std::lock_guard<std::mutex> lock(impl_->mu);
  int64_t before_seq = std::numeric_limits<int64_t>::max();
  if (!before_id.empty()) {
    StmtUse use(impl_->seq_of);
    Binder bind(use.get());
    bind.Text(before_id);
    RETURN_IF_ERROR(impl_->Bound(bind, "binding paging lookup"));
    const int rc = sqlite3_step(use.get());
    if (rc == SQLITE_DONE) return impl_->NotFound(before_id);
    if (rc != SQLITE_ROW) return impl_->Error(rc, "looking up the page start");
    before_seq = sqlite3_column_int64(use.get(), 0);
  }
  StmtUse use(state ? impl_->list_state : impl_->list_all);
  Binder bind(use.get());
  if (state) bind.Text(EditStateName(*state));
  bind.Int(before_seq).Int(limit);
  RETURN_IF_ERROR(impl_->Bound(bind, "binding list"));
  return impl_->ReadAll(use.get(), "listing jobs");
}

absl::StatusOr<std::vector<JobRecord>> JobStore::Unfinished() const {
  std::lock_guard<std::mutex> lock(impl_->mu);
  StmtUse use(impl_->unfinished);
  Binder bind(use.get());
  bind.Text(EditStateName(EditState::kQueued)).Text(EditStateName(EditState::kRunning));
  RETURN_IF_ERROR(impl_->Bound(bind, "binding unfinished"));
  return impl_->ReadAll(use.get(), "listing unfinished jobs");
}

absl::StatusOr<std::map<EditState, int>> JobStore::CountByState() const {
  std::map<EditState, int> counts;
  for (EditState state : kAllStates) counts[state] = 0;
  std::lock_guard<std::mutex> lock(impl_->mu);
  StmtUse use(impl_->count);
  for (;;) {
    const int rc = sqlite3_step(use.get());
    if (rc == SQLITE_DONE) return counts;
    if (rc != SQLITE_ROW) return impl_->Error(rc, "counting jobs");
    const std::string name = ColumnText(use.get(), 0);
    const std::optional<EditState> state = ParseEditState(name);
    if (!state)
      return absl::DataLossError(
          absl::StrCat("job store ", impl_->path, ": jobs with unknown state '", name, "'"));
    counts[*state] = sqlite3_column_int(use.get(), 1);
  }
}

}  // namespace pb
