#include "telemetry/database.hpp"

#include <spdlog/spdlog.h>
#include <unistd.h>

#include <cstring>
#include <optional>
#include <string_view>
#include <sstream>

#include "telemetry/sample_read.hpp"
#include "util/clock.hpp"
#include "util/time.hpp"

namespace lmt::telemetry {
namespace fs = std::filesystem;
using detail::integer_at;
using detail::text_at;

namespace {

std::string quoted(const std::string& identifier) { return "\"" + identifier + "\""; }

/// The SQLite column type of a member.
std::string sql_type(Kind k) {
  switch (k) {
    case Kind::Real: return "REAL";
    case Kind::Text: return "TEXT";
    default: return "INTEGER";
  }
}

}  // namespace

// ---- Statement / Database -----------------------------------------------------------------

Statement::Statement(sqlite3* db, const std::string& sql) : db_(db) {
  if (sqlite3_prepare_v2(db, sql.c_str(), -1, &s_, nullptr) != SQLITE_OK)
    throw TelemetryError(std::string("SQLite: ") + sqlite3_errmsg(db) + " in: " + sql);
}
Statement::~Statement() { sqlite3_finalize(s_); }

bool Statement::step() {
  const int rc = sqlite3_step(s_);
  if (rc == SQLITE_ROW) return true;
  if (rc == SQLITE_DONE) return false;
  const char* file = sqlite3_db_filename(db_, "main");
  throw TelemetryError(std::string("SQLite: cannot write/read ") + (file ? file : "?") + ": " + sqlite3_errmsg(db_));
}
void Statement::reset() {
  sqlite3_reset(s_);
  sqlite3_clear_bindings(s_);
}

Database::Database(const fs::path& path, bool read_only) : path_(path) {
  if (read_only && !fs::exists(path)) throw TelemetryError("telemetry database " + path.string() + " does not exist");
  if (!read_only && !path.parent_path().empty() && !fs::is_directory(path.parent_path()))
    throw TelemetryError("cannot create telemetry database " + path.string() + ": directory " +
                         path.parent_path().string() + " does not exist");
  const int flags = read_only ? SQLITE_OPEN_READONLY : (SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE);
  if (sqlite3_open_v2(path.c_str(), &db_, flags | SQLITE_OPEN_NOMUTEX, nullptr) != SQLITE_OK) {
    const std::string why = db_ ? sqlite3_errmsg(db_) : "out of memory";
    sqlite3_close(db_);
    db_ = nullptr;
    throw TelemetryError("cannot open telemetry database " + path.string() + ": " + why);
  }
  sqlite3_busy_timeout(db_, 5000);
  try {
    configure(read_only);
  } catch (...) {  // the destructor does not run for a constructor that throws
    sqlite3_close(db_);
    db_ = nullptr;
    throw;
  }
}

void Database::configure(bool read_only) {
  if (!read_only) {
    // WAL: a reader (export, report) never blocks the recorder; after a crash (kill -9) every
    // committed transaction is in the file or its WAL and the next open recovers it.
    Statement wal(db_, "PRAGMA journal_mode=WAL");
    if (!wal.step() || std::string(reinterpret_cast<const char*>(sqlite3_column_text(wal.get(), 0))) != "wal")
      fail("cannot switch to WAL mode");
    exec("PRAGMA synchronous=NORMAL");
    // Prove that the file is writable now, not at the first sample.
    exec("CREATE TABLE IF NOT EXISTS _meta (key TEXT PRIMARY KEY, value TEXT)");
  }
}

Database::~Database() { sqlite3_close(db_); }

void Database::fail(const std::string& what) const {
  throw TelemetryError("telemetry database " + path_.string() + ": " + what + ": " + sqlite3_errmsg(db_));
}

void Database::exec(const std::string& sql) {
  char* err = nullptr;
  if (sqlite3_exec(db_, sql.c_str(), nullptr, nullptr, &err) != SQLITE_OK) {
    const std::string why = err ? err : sqlite3_errmsg(db_);
    sqlite3_free(err);
    throw TelemetryError("telemetry database " + path_.string() + ": " + why + " (in: " + sql.substr(0, 120) + ")");
  }
}

bool Database::has_table(const std::string& name) const {
  Statement s(db_, "SELECT 1 FROM sqlite_master WHERE type='table' AND name=?");
  sqlite3_bind_text(s.get(), 1, name.c_str(), -1, SQLITE_TRANSIENT);
  return s.step();
}

bool Database::has_column(const std::string& table, const std::string& column) const {
  Statement s(db_, "SELECT 1 FROM pragma_table_info(?) WHERE name=?");
  sqlite3_bind_text(s.get(), 1, table.c_str(), -1, SQLITE_TRANSIENT);
  sqlite3_bind_text(s.get(), 2, column.c_str(), -1, SQLITE_TRANSIENT);
  return s.step();
}

std::string Database::integrity_check() const {
  Statement s(db_, "PRAGMA integrity_check");
  std::string out;
  while (s.step()) out += (out.empty() ? "" : "; ") + std::string(reinterpret_cast<const char*>(sqlite3_column_text(s.get(), 0)));
  return out;
}

void create_schema(Database& db) {
  db.exec("BEGIN");
  try {
    db.exec("CREATE TABLE IF NOT EXISTS _meta (key TEXT PRIMARY KEY, value TEXT)");
    db.exec("CREATE TABLE IF NOT EXISTS _enums (type TEXT, value INTEGER, name TEXT, PRIMARY KEY (type, value))");
    db.exec("CREATE TABLE IF NOT EXISTS _gaps (topic TEXT, mount_id TEXT, stream INTEGER, after_seq INTEGER, "
            "next_seq INTEGER, missing INTEGER, t_ns INTEGER)");
    for (const auto& e : enums())
      for (std::size_t v = 0; v < e.enumerators.size(); ++v)
        db.exec("INSERT OR REPLACE INTO _enums VALUES ('" + e.name + "', " + std::to_string(v) + ", '" +
                e.enumerators[v] + "')");
    for (const auto& t : topics()) {
      if (db.has_table(t.name)) {
        Statement info(db.get(), "PRAGMA table_info(" + quoted(t.name) + ")");
        std::vector<std::string> have;
        while (info.step()) have.emplace_back(reinterpret_cast<const char*>(sqlite3_column_text(info.get(), 1)));
        if (have != t.columns())
          throw TelemetryError("telemetry database " + db.path().string() + ": table " + t.name +
                               " has other columns than idl/lmt.idl's " + t.name +
                               " (a record of another version): record into a new file");
        continue;
      }
      std::ostringstream sql;
      sql << "CREATE TABLE " << quoted(t.name) << " (";
      bool first = true;
      for (const auto& f : t.fields)
        for (const auto& c : f.columns()) {
          sql << (first ? "" : ", ") << quoted(c) << " " << sql_type(f.kind);
          first = false;
        }
      sql << ", " << quoted(kWriterColumn) << " TEXT)";
      db.exec(sql.str());
      if (t.t_ns >= 0) db.exec("CREATE INDEX " + quoted(t.name + "_t_ns") + " ON " + quoted(t.name) + " (t_ns)");
    }
    db.exec("COMMIT");
  } catch (...) {
    sqlite3_exec(db.get(), "ROLLBACK", nullptr, nullptr, nullptr);
    throw;
  }
}

// ---- Recorder -------------------------------------------------------------------------------

Recorder::Recorder(RecorderConfig config, const Json& meta) : config_(std::move(config)), meta_(meta) {
  if (config_.file.empty() == config_.dir.empty())
    throw ConfigError("telemetry recorder: exactly one of a file or a directory is needed");
  std::string stamp = format_utc_iso8601(Clock::wall_now(), 0);  // 2026-12-13T01:02:03Z
  for (char c : stamp)
    if (c != '-' && c != ':') run_stamp_ += c;
  // One file carried on in across restarts: if it rotated, carry on in its newest part (the
  // largest index on disk: retention may have deleted the older ones, FILE itself included).
  if (!config_.file.empty())
    for (const auto& f : record_files(config_.file, {}))
      file_index_ = std::max(file_index_, part_index(config_.file, f.path).value_or(0));
  open_next();
  retain();  // an earlier run's rotated files count too
}

Recorder::~Recorder() {
  try {
    flush();
  } catch (const std::exception& e) {
    spdlog::error("telemetry: the last batch could not be committed: {}", e.what());
  }
}

fs::path Recorder::path_for(int index) const {
  if (!config_.file.empty()) return part_path(config_.file, index);
  return run_path(config_.dir, run_stamp_, static_cast<long>(::getpid()), index);
}

void Recorder::retain() {
  const auto files = record_files(config_.file, config_.dir);
  std::uint64_t left = telemetry::retained_bytes(files, db_->path());
  for (const auto& victim : retention_victims(files, db_->path(), config_.keep_bytes)) {
    std::uint64_t bytes = 0;
    for (const auto& f : files)
      if (f.path == victim) bytes = f.bytes;
    std::string why;
    if (!remove_record_file(victim, why)) {
      spdlog::error("telemetry: retention could not delete {}: {}", victim.string(), why);
      continue;
    }
    left -= bytes;
    ++files_deleted_;
    spdlog::info("telemetry: retention (at most {} bytes of rotated files): deleted {} ({} bytes)",
                 config_.keep_bytes, victim.string(), bytes);
  }
  retained_bytes_ = left;
}

std::uint64_t Recorder::file_bytes() const {
  std::error_code ec;
  std::uint64_t size = fs::file_size(db_->path(), ec);
  if (ec) size = 0;
  const auto wal = fs::file_size(db_->path().string() + "-wal", ec);
  return ec ? size : size + wal;
}

void Recorder::open_next() {
  inserts_.clear();
  gap_insert_.reset();
  const fs::path p = path_for(file_index_);
  ++file_index_;
  db_ = std::make_unique<Database>(p, false);
  create_schema(*db_);
  load_last_seq();
  Statement m(db_->get(), "INSERT OR REPLACE INTO _meta VALUES (?, ?)");
  Json meta = meta_;
  meta["format"] = "lmt-telemetry 1";
  if (!meta.contains("started_utc")) meta["started_utc"] = format_utc_iso8601(Clock::wall_now());
  meta["file_index"] = file_index_;
  for (const auto& [k, v] : meta.items()) {
    const std::string s = v.is_string() ? v.get<std::string>() : v.dump();
    sqlite3_bind_text(m.get(), 1, k.c_str(), -1, SQLITE_TRANSIENT);
    sqlite3_bind_text(m.get(), 2, s.c_str(), -1, SQLITE_TRANSIENT);
    m.step();
    m.reset();
  }
  for (const auto& t : topics()) {
    std::ostringstream sql;
    sql << "INSERT INTO " << quoted(t.name) << " VALUES (";
    const auto n = t.columns().size();
    for (std::size_t i = 0; i < n; ++i) sql << (i ? ", ?" : "?");
    sql << ")";
    inserts_.emplace(&t, Statement(db_->get(), sql.str()));
  }
  gap_insert_.emplace(db_->get(), "INSERT INTO _gaps VALUES (?, ?, ?, ?, ?, ?, ?)");
  files_.push_back(p);
  spdlog::info("telemetry: recording into {}", p.string());
}

void Recorder::begin_if_needed() {
  if (in_txn_) return;
  db_->exec("BEGIN");
  in_txn_ = true;
  txn_rows_ = 0;
  txn_start_ = std::chrono::steady_clock::now();
}

bool Recorder::check_seq(const TopicSchema& t, const void* sample) {
  if (t.seq < 0) return true;
  const std::string_view mid_view = t.mount_id >= 0 ? text_at(sample, t.fields[t.mount_id]).value_or("") : "";
  const std::uint64_t stream = t.track_id >= 0 ? static_cast<std::uint64_t>(integer_at(sample, t.fields[t.track_id], 0)) : 0;
  const auto k = static_cast<std::uint64_t>(integer_at(sample, t.fields[t.seq], 0));
  // The stream of the last sample of this topic, most often the same one: no key to build.
  StreamCache& c = stream_cache_[&t];
  if (!c.state || c.stream != stream || c.mount != mid_view) {
    const std::int64_t t0 = t.t_ns >= 0 ? integer_at(sample, t.fields[t.t_ns], 0) : 0;
    auto [it, fresh] = streams_.try_emplace({t.name, std::string(mid_view), stream}, StreamState{k, t0, false});
    c = {std::string(mid_view), stream, &it->second};
    if (fresh) {
      if (k > 0)
        spdlog::info("telemetry: {} '{}'{}: first sample recorded at seq {}", t.name, mid_view,
                     t.track_id >= 0 ? " track " + std::to_string(stream) : std::string(), k);
      return true;
    }
  }
  StreamState& st = *c.state;
  const std::uint64_t last = st.last;
  const std::int64_t t_ns = t.t_ns >= 0 ? integer_at(sample, t.fields[t.t_ns], 0) : 0;
  if (k == last + 1) {
    st.last = k;
    st.last_t_ns = t_ns;
    st.replay = false;
    return true;
  }
  // The newest sample again (a publisher that repeats its last state while it waits, e.g. the
  // plant at the end of a lockstep run): the same sample, not recorded twice.
  if (k == last && t_ns == st.last_t_ns) {
    ++duplicates_;
    return false;
  }
  const std::string mid(mid_view);
  // Carrying on in a file after a restart, the writers' history arrives again first: a sample
  // the file already holds is not recorded twice. Only then -- a publisher that restarts and
  // repeats a run in sim time writes the same (seq, t_ns) again, and that is recorded.
  if (k <= last && st.replay && already_recorded(t, mid, stream, k, t_ns)) {
    ++duplicates_;
    return false;
  }
  st.last = k;
  st.last_t_ns = t_ns;
  st.replay = false;
  const std::uint64_t missing = k > last ? k - last - 1 : 0;  // k <= last: a restarted publisher
  missing_ += missing;
  ++gap_count_;
  if (gap_count_ <= 20 || gap_count_ % 1000 == 0)
    spdlog::warn("telemetry: {} '{}'{}: seq {} after {} ({}; gap #{})", t.name, mid,
                 t.track_id >= 0 ? " track " + std::to_string(stream) : std::string(), k, last,
                 k > last ? std::to_string(missing) + " missing" : std::string("the publisher restarted"),
                 gap_count_);
  sqlite3_stmt* s = gap_insert_->get();
  sqlite3_bind_text(s, 1, t.name.c_str(), -1, SQLITE_TRANSIENT);
  sqlite3_bind_text(s, 2, mid.c_str(), -1, SQLITE_TRANSIENT);
  sqlite3_bind_int64(s, 3, static_cast<std::int64_t>(stream));
  sqlite3_bind_int64(s, 4, static_cast<std::int64_t>(last));
  sqlite3_bind_int64(s, 5, static_cast<std::int64_t>(k));
  sqlite3_bind_int64(s, 6, static_cast<std::int64_t>(missing));
  sqlite3_bind_int64(s, 7, t_ns);
  gap_insert_->step();
  gap_insert_->reset();
  return true;
}

bool Recorder::already_recorded(const TopicSchema& t, const std::string& mount_id, std::uint64_t stream, std::uint64_t seq,
                                std::int64_t t_ns) {
  std::string sql = "SELECT 1 FROM " + quoted(t.name) + " WHERE seq = ?";
  if (t.mount_id >= 0) sql += " AND mount_id IS ?";
  if (t.t_ns >= 0) sql += " AND t_ns = " + std::to_string(t_ns);
  if (t.track_id >= 0) sql += " AND track_id = " + std::to_string(static_cast<std::int64_t>(stream));
  Statement q(db_->get(), sql + " LIMIT 1");
  sqlite3_bind_int64(q.get(), 1, static_cast<std::int64_t>(seq));
  if (t.mount_id >= 0) sqlite3_bind_text(q.get(), 2, mount_id.c_str(), -1, SQLITE_TRANSIENT);
  return q.step();
}

void Recorder::load_last_seq() {
  // Carrying on in an existing file: the newest seq of each stream among the file's last rows
  // (a bounded look-up, however large the file), so that gaps across the restart are seen and
  // the writers' history, received again, is recognised. 5000 rows cover every stream the
  // writers' 1000-sample history can bring back.
  for (const auto& t : topics()) {
    if (t.seq < 0) continue;
    const std::string mount = t.mount_id >= 0 ? "mount_id" : "''";
    const std::string track = t.track_id >= 0 ? "track_id" : "0";
    const std::string time = t.t_ns >= 0 ? "t_ns" : "0";
    Statement q(db_->get(), "SELECT " + mount + ", " + track + ", seq, " + time + " FROM " + quoted(t.name) +
                                " ORDER BY rowid DESC LIMIT 5000");
    while (q.step()) {
      const auto* m = sqlite3_column_text(q.get(), 0);
      // The first row seen of a stream is its newest: try_emplace keeps it.
      streams_.try_emplace({t.name, m ? reinterpret_cast<const char*>(m) : "",
                            static_cast<std::uint64_t>(sqlite3_column_int64(q.get(), 1))},
                           StreamState{static_cast<std::uint64_t>(sqlite3_column_int64(q.get(), 2)),
                                       sqlite3_column_int64(q.get(), 3), true});
    }
  }
}

bool Recorder::write(const TopicSchema& t, const void* sample, std::string_view writer) {
  begin_if_needed();
  if (!check_seq(t, sample)) return false;
  Statement& ins = inserts_.at(&t);
  sqlite3_stmt* s = ins.get();
  int col = 1;
  for (const auto& f : t.fields) {
    for (std::size_t i = 0; i < f.count; ++i, ++col) {
      switch (f.kind) {
        case Kind::Text: {
          const auto v = detail::text_at(sample, f);
          if (v) sqlite3_bind_text(s, col, v->data(), static_cast<int>(v->size()), SQLITE_STATIC);
          else sqlite3_bind_null(s, col);
          break;
        }
        case Kind::Real:
          sqlite3_bind_double(s, col,
                              detail::real_at(sample, f, i));
          break;
        case Kind::Bool:
          sqlite3_bind_int(s, col, detail::load<std::uint8_t>(sample, f.offset + i) ? 1 : 0);
          break;
        default:
          sqlite3_bind_int64(s, col, detail::integer_at(sample, f, i));
      }
    }
  }
  if (writer.empty()) sqlite3_bind_null(s, col);
  else sqlite3_bind_text(s, col, writer.data(), static_cast<int>(writer.size()), SQLITE_STATIC);
  ins.step();
  sqlite3_reset(s);
  ++rows_[t.name];
  ++rows_total_;
  if (++txn_rows_ >= config_.batch_rows) flush();
  else flush_if_due();
  return true;
}

void Recorder::flush_if_due() {
  if (in_txn_ && std::chrono::duration<double>(std::chrono::steady_clock::now() - txn_start_).count() >= config_.batch_s)
    flush();
}

void Recorder::flush() {
  if (!in_txn_) return;
  in_txn_ = false;
  db_->exec("COMMIT");
  rows_committed_ = rows_total_;
  if (config_.rotate_bytes > 0) {
    const std::uint64_t size = file_bytes();
    if (size >= config_.rotate_bytes) {
      spdlog::info("telemetry: {} reached {} bytes, rotating", db_->path().string(), size);
      open_next();  // the old file is closed (its WAL checkpointed and removed) once the new one is open
      retain();
    }
  }
}

std::uint64_t Recorder::rows(const std::string& topic) const {
  const auto it = rows_.find(topic);
  return it == rows_.end() ? 0 : it->second;
}

}  // namespace lmt::telemetry
