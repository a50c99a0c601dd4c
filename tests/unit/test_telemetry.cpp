// The telemetry record: the generic schema read from idl/lmt.idl and idlc's descriptors, the
// SQLite recorder (typed columns, batches, gaps, duplicates, rotation), what it does with a
// file it cannot write, and a recorder killed with SIGKILL mid-batch.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "lmt.h"
#include "bus/bus.hpp"
#include "telemetry/database.hpp"
#include "telemetry/export.hpp"
#include "telemetry/health.hpp"
#include "telemetry/retention.hpp"
#include "telemetry/sample_json.hpp"
#include "telemetry/schema.hpp"

using namespace lmt;
using namespace lmt::telemetry;
namespace fs = std::filesystem;

namespace {

class TempDir {
 public:
  TempDir() {
    p_ = fs::temp_directory_path() / ("lmt-tm-" + std::to_string(::getpid()) + "-" + std::to_string(n_++));
    fs::remove_all(p_);
    fs::create_directories(p_);
  }
  ~TempDir() { fs::remove_all(p_); }
  const fs::path& path() const { return p_; }

 private:
  static inline int n_ = 0;
  fs::path p_;
};

lmt_AxisState state(std::uint64_t k) {
  lmt_AxisState s{};
  static char mount[] = "lmt1";
  bus::put(s.mount_id, mount, "mount_id");
  s.t_ns = 1'677'729'600'000'000'000 + static_cast<std::int64_t>(k) * 1'000'000;
  s.seq = k;
  s.q[0] = 1.0 + 1e-3 * static_cast<double>(k);
  s.q[1] = -0.25 / 3.0;
  s.qd[0] = std::nextafter(0.1, 1.0);
  s.qd[1] = 1e-300;
  s.tau_applied[0] = 30.0;
  s.braked = k % 2 == 1;
  s.deadline_misses = UINT64_C(18446744073709551615);  // uint64 max survives the round trip
  return s;
}

std::int64_t count(const fs::path& db, const std::string& table) {
  Database d(db, true);
  Statement q = d.prepare("SELECT COUNT(*) FROM \"" + table + "\"");
  q.step();
  return sqlite3_column_int64(q.get(), 0);
}

}  // namespace

TEST(Schema, EveryIdlStructIsATopicWithItsMembersInOrder) {
  std::vector<std::string> names;
  for (const auto& t : topics()) names.push_back(t.name);
  EXPECT_EQ(names, (std::vector<std::string>{"AxisState", "AxisCommand", "TrackReference", "ControllerStatus",
                                             "OperatorCommand", "CommandAck", "MirrorState", "MirrorCommand",
                                             "MirrorStatus", "Event", "EventMark", "RecorderHealth", "SimClock",
                                             "Weather", "SkyReadout", "PointingModelState", "PlanState",
                                             "AlarmState"}));
  // Who commanded is recorded with the command and each of its acks; an alarm by its three keys.
  EXPECT_EQ(topic("OperatorCommand").find("operator_name")->kind, Kind::Text);
  EXPECT_EQ(topic("CommandAck").find("operator_name")->kind, Kind::Text);
  EXPECT_TRUE(topic("AlarmState").find("source")->key);
  EXPECT_TRUE(topic("AlarmState").find("code")->key);
  EXPECT_EQ(topic("PlanState").find("state")->kind, Kind::Enum);
  const TopicSchema& a = topic("AxisState");
  EXPECT_EQ(a.columns(), (std::vector<std::string>{"mount_id", "t_ns", "seq", "q_0", "q_1", "qd_0", "qd_1",
                                                   "tau_applied_0", "tau_applied_1", "braked", "fault", "fault_reason",
                                                   "fault_code", "commands_received", "deadline_misses", "latency_us_p50",
                                                   "latency_us_p99", "latency_us_p999", "latency_us_max", "overruns",
                                                   "operator_needed", "q_tube_0", "q_tube_1", "_writer"}));
  // Bounded strings (string<N>): stored as text, N + 1 bytes inline in the C struct.
  EXPECT_EQ(a.find("mount_id")->kind, Kind::Text);
  EXPECT_EQ(a.find("mount_id")->size, sizeof(lmt_AxisState::mount_id));
  EXPECT_EQ(a.find("mount_id")->offset, offsetof(lmt_AxisState, mount_id));
  EXPECT_EQ(topic("OperatorCommand").find("args")->size, 64u * 1024 + 1);
  EXPECT_EQ(a.find("t_ns")->kind, Kind::Int);
  EXPECT_EQ(a.find("seq")->kind, Kind::UInt);
  EXPECT_EQ(a.find("q")->kind, Kind::Real);
  EXPECT_EQ(a.find("q")->offset, offsetof(lmt_AxisState, q));
  EXPECT_EQ(a.find("braked")->kind, Kind::Bool);
  EXPECT_TRUE(a.find("mount_id")->key);
  const Field* mode = topic("ControllerStatus").find("mode");
  EXPECT_EQ(mode->kind, Kind::Enum);
  EXPECT_EQ(find_enum(mode->enum_type)->enumerators.front(), "MODE_IDLE");
  // Every member's offset is the generated struct's: spot checks over several topics.
  EXPECT_EQ(topic("MirrorStatus").find("focal_error_um")->offset, offsetof(lmt_MirrorStatus, focal_error_um));
  EXPECT_EQ(topic("TrackReference").find("qdd")->offset, offsetof(lmt_TrackReference, qdd));
  EXPECT_EQ(topic("CommandAck").find("reason")->offset, offsetof(lmt_CommandAck, reason));
  try {
    topic("Wind");
    FAIL();
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("AxisState"), std::string::npos) << e.what();
  }
}

TEST(Schema, ConstructsTheRecorderCannotStoreAreNamedAtStartUp) {
  for (const auto& [idl, needle] :
       {std::pair{"module m { struct S { sequence<double> x; }; };", "templated member type sequence"},
        {"module m { struct S { double x[2][3]; }; };", "S.x: multi-dimensional"},
        {"module m { union U switch (long) { case 1: long a; }; };", "unexpected 'union'"},
        {"module m { struct S { @optional double x; }; };", "annotation @optional"},
        {"module m { struct S { string<x> s; }; };", "string<x>: the bound must be a positive integer"},
        {"module m { struct S { string<0> s; }; };", "string<0>"}}) {
    try {
      parse_idl(idl);
      FAIL() << idl;
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
    }
  }
  // The IDL and a descriptor that disagree (here: a wrong array length) stop the schema.
  IdlFile f = parse_idl("module lmt { struct AxisCommand { @key string<64> mount_id; int64 t_ns; uint64 seq; double tau[3];"
                        " boolean enable; boolean clear_fault; }; };");
  try {
    build_schema(f.structs[0], lmt_AxisCommand_desc, f.enums);
    FAIL();
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("member tau: the IDL declares 3 elements, the descriptor 2"), std::string::npos)
        << e.what();
  }
  f = parse_idl("module lmt { struct AxisCommand { @key string<64> mount_id; int64 t_ns; }; };");
  EXPECT_THROW(build_schema(f.structs[0], lmt_AxisCommand_desc, f.enums), std::runtime_error);
  // A bound that is not the descriptor's, or none where the descriptor has one, is named.
  for (const auto& [member, needle] :
       {std::pair{"string<63> mount_id", "the descriptor holds 65 bytes, the IDL declares string<63>"},
        {"string mount_id", "the descriptor holds 65 bytes, the IDL declares string<0>"}}) {
    f = parse_idl(std::string("module lmt { struct AxisCommand { @key ") + member +
                  "; int64 t_ns; uint64 seq; double tau[2]; boolean enable; boolean clear_fault; boolean estop; }; };");
    try {
      build_schema(f.structs[0], lmt_AxisCommand_desc, f.enums);
      FAIL() << member;
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
    }
  }
}

// Each row names its DDS writer (_writer), so rows of a second writer can be told apart
// afterwards; export shows it (CSV's last column, JSON's "_writer"); no writer is NULL.
TEST(Recorder, EachRowStoresItsWriter) {
  TempDir d;
  const fs::path db = d.path() / "w.db";
  const std::string real = "0123456789abcdef0123456789abcdef", rogue = "fedcba9876543210fedcba9876543210";
  {
    Recorder r(RecorderConfig::to_file(db), Json{{"source", "test"}});
    for (std::uint64_t k = 0; k < 6; ++k) {
      const auto s = state(k);
      EXPECT_TRUE(r.write(topic("AxisState"), &s, k == 3 ? rogue : k == 5 ? std::string() : real));
    }
  }
  Database d2(db, true);
  Statement q = d2.prepare("SELECT seq, _writer FROM AxisState ORDER BY seq");
  std::vector<std::string> writers;
  while (q.step()) {
    const auto* w = sqlite3_column_text(q.get(), 1);
    writers.push_back(w ? reinterpret_cast<const char*>(w) : "NULL");
  }
  EXPECT_EQ(writers, (std::vector<std::string>{real, real, real, rogue, real, "NULL"}));
  std::ostringstream jl;
  ExportRequest req{db, "AxisState", std::nullopt, std::nullopt, "jsonl"};
  EXPECT_EQ(export_topic(req, jl), 6u);
  std::istringstream lines(jl.str());
  std::string line;
  std::vector<Json> rows;
  while (std::getline(lines, line)) rows.push_back(Json::parse(line));
  EXPECT_EQ(rows[3]["_writer"], rogue);
  EXPECT_TRUE(rows[5]["_writer"].is_null());
  std::ostringstream csv;
  ExportRequest rc{db, "AxisState", std::nullopt, std::nullopt, "csv"};
  export_topic(rc, csv);
  std::istringstream cl(csv.str());
  std::getline(cl, line);
  EXPECT_TRUE(line.ends_with(",_writer")) << line;
  std::getline(cl, line);
  EXPECT_TRUE(line.ends_with("," + real)) << line;
}

TEST(Recorder, RoundTripsEveryTypeExactly) {
  TempDir d;
  const fs::path db = d.path() / "r.db";
  {
    Recorder r(RecorderConfig::to_file(db), Json{{"source", "test"}});
    for (std::uint64_t k = 0; k < 1000; ++k) {
      const auto s = state(k);
      EXPECT_TRUE(r.write(topic("AxisState"), &s));
    }
    lmt_ControllerStatus c{};
    static char m[] = "lmt1", law[] = "nbc-stsm", tgt[] = "Regulus, \"a\" star";
    bus::put(c.mount_id, m, "mount_id");
    bus::put(c.controller, law, "controller");
    bus::put(c.target, tgt, "target");
    c.mode = lmt_MODE_TRACKING;
    c.err_arcsec[1] = -0.5;
    r.write(topic("ControllerStatus"), &c);
  }
  EXPECT_EQ(count(db, "AxisState"), 1000);
  std::ostringstream jl;
  ExportRequest req{db, "AxisState", std::nullopt, std::nullopt, "jsonl"};
  req.from_ns = state(10).t_ns;
  req.to_ns = state(12).t_ns;
  EXPECT_EQ(export_topic(req, jl), 3u);
  std::istringstream lines(jl.str());
  std::string line;
  std::getline(lines, line);
  const Json row = Json::parse(line);
  const auto s10 = state(10);
  EXPECT_EQ(row["seq"].get<std::uint64_t>(), 10u);
  EXPECT_EQ(row["t_ns"].get<std::int64_t>(), s10.t_ns);
  EXPECT_EQ(row["q"][0].get<double>(), s10.q[0]);  // bit-exact
  EXPECT_EQ(row["q"][1].get<double>(), s10.q[1]);
  EXPECT_EQ(row["qd"][0].get<double>(), s10.qd[0]);
  EXPECT_EQ(row["qd"][1].get<double>(), 1e-300);
  EXPECT_EQ(row["braked"].get<bool>(), false);
  std::getline(lines, line);
  EXPECT_EQ(Json::parse(line)["braked"].get<bool>(), true);  // seq 11
  EXPECT_EQ(row["deadline_misses"].get<std::uint64_t>(), UINT64_C(18446744073709551615));
  std::ostringstream csv;
  ExportRequest rc{db, "ControllerStatus", std::nullopt, std::nullopt, "csv"};
  EXPECT_EQ(export_topic(rc, csv), 1u);
  EXPECT_NE(csv.str().find("MODE_TRACKING,nbc-stsm,\"Regulus, \"\"a\"\" star\""), std::string::npos) << csv.str();
  const Json info = describe(db);
  EXPECT_EQ(info["integrity"], "ok");
  EXPECT_EQ(info["meta"]["source"], "test");
  EXPECT_EQ(info["rows"]["AxisState"], 1000);
}

TEST(Recorder, ReportsEveryGapAndSkipsSamplesItAlreadyHolds) {
  TempDir d;
  const fs::path db = d.path() / "g.db";
  {
    Recorder r(RecorderConfig::to_file(db), Json::object());
    for (std::uint64_t k : {0, 1, 2, 5, 6, 9}) {
      const auto s = state(k);
      r.write(topic("AxisState"), &s);
    }
    EXPECT_EQ(r.gap_count(), 2u);
    EXPECT_EQ(r.missing(), 4u);  // 3, 4, 7, 8
    // Streams are per track: seq restarts at 0 for a new track_id without a gap.
    lmt_TrackReference t{};
    static char m[] = "lmt1", tgt[] = "Regulus";
    bus::put(t.mount_id, m, "mount_id");
    bus::put(t.target, tgt, "target");
    for (std::uint64_t id : {100, 200})
      for (std::uint64_t k = 0; k < 3; ++k) {
        t.track_id = id;
        t.seq = k;
        t.t_ns = static_cast<std::int64_t>(id * 1000 + k);
        r.write(topic("TrackReference"), &t);
      }
    EXPECT_EQ(r.gap_count(), 2u);
  }
  {
    // A restarted recorder carrying on in the file: a durable topic's history arrives again and
    // is not recorded twice; the next new sample carries on the stream.
    Recorder r(RecorderConfig::to_file(db), Json::object());
    lmt_TrackReference t{};
    static char m[] = "lmt1", tgt[] = "Regulus";
    bus::put(t.mount_id, m, "mount_id");
    bus::put(t.target, tgt, "target");
    t.track_id = 200;
    for (std::uint64_t k = 0; k < 4; ++k) {
      t.seq = k;
      t.t_ns = static_cast<std::int64_t>(200 * 1000 + k);
      EXPECT_EQ(r.write(topic("TrackReference"), &t), k == 3) << k;
    }
    const auto s = state(12);  // 9 was the last before the restart: 10, 11 missing
    r.write(topic("AxisState"), &s);
    EXPECT_EQ(r.missing(), 2u);
  }
  EXPECT_EQ(count(db, "TrackReference"), 7);
  EXPECT_EQ(count(db, "_gaps"), 3);
  EXPECT_EQ(describe(db)["missing"], 6);
}

TEST(Recorder, APublisherThatRepeatsARunIsRecordedNotTakenForHistory) {
  // A lockstep run repeated in sim time writes the same (seq, t_ns) again: recorded, with the
  // restart noted, both in one recorder's life and after a restart once live samples came.
  TempDir d;
  const fs::path db = d.path() / "rerun.db";
  {
    Recorder r(RecorderConfig::to_file(db), Json::object());
    for (int run = 0; run < 2; ++run)
      for (std::uint64_t k = 0; k < 100; ++k) {
        const auto s = state(k);
        EXPECT_TRUE(r.write(topic("AxisState"), &s));
      }
    const auto last = state(99);  // the newest sample repeated (a publisher waiting): once only
    EXPECT_FALSE(r.write(topic("AxisState"), &last));
    EXPECT_EQ(r.duplicates(), 1u);
    EXPECT_EQ(r.gap_count(), 1u);  // 0 after 99: the publisher restarted
    EXPECT_EQ(r.missing(), 0u);
  }
  {
    Recorder r(RecorderConfig::to_file(db), Json::object());
    for (std::uint64_t k = 90; k < 100; ++k) {  // the history, again: not recorded twice
      const auto s = state(k);
      EXPECT_FALSE(r.write(topic("AxisState"), &s));
    }
    for (std::uint64_t k = 100; k < 110; ++k) {  // live
      const auto s = state(k);
      EXPECT_TRUE(r.write(topic("AxisState"), &s));
    }
    for (std::uint64_t k = 0; k < 10; ++k) {  // and a third run: recorded
      const auto s = state(k);
      EXPECT_TRUE(r.write(topic("AxisState"), &s));
    }
    EXPECT_EQ(r.duplicates(), 10u);
  }
  EXPECT_EQ(count(db, "AxisState"), 220);
}

TEST(Recorder, ARestartOnARotatedFileCarriesOnInItsNewestPart) {
  TempDir d;
  RecorderConfig c = RecorderConfig::to_file(d.path() / "r.db");
  c.rotate_bytes = 128 * 1024;
  c.batch_rows = 500;
  std::vector<fs::path> files;
  {
    Recorder r(c, Json::object());
    for (std::uint64_t k = 0; k < 8000; ++k) {
      const auto s = state(k);
      r.write(topic("AxisState"), &s);
    }
    files = r.files();
  }
  ASSERT_GE(files.size(), 2u);
  Recorder r(c, Json::object());
  EXPECT_EQ(r.file(), files.back());
  const auto s = state(8000);
  r.write(topic("AxisState"), &s);
  EXPECT_EQ(r.gap_count(), 0u);  // it knows where the stream was
}

TEST(Recorder, RotatesBySizeWithoutLosingARow) {
  TempDir d;
  RecorderConfig c;
  c.dir = d.path();
  c.rotate_bytes = 256 * 1024;
  c.batch_rows = 500;
  std::vector<fs::path> files;
  {
    Recorder r(c, Json::object());
    for (std::uint64_t k = 0; k < 20000; ++k) {
      const auto s = state(k);
      r.write(topic("AxisState"), &s);
    }
    files = r.files();
    EXPECT_EQ(r.gap_count(), 0u);
  }
  ASSERT_GE(files.size(), 3u);
  std::int64_t total = 0;
  for (const auto& f : files) {
    EXPECT_EQ(f.parent_path(), d.path());
    EXPECT_EQ(describe(f)["integrity"], "ok");
    total += count(f, "AxisState");
  }
  EXPECT_EQ(total, 20000);
}

TEST(Recorder, AFileItCannotWriteIsAClearErrorNeverSilentLoss) {
  TempDir d;
  try {
    Recorder r(RecorderConfig::to_file(d.path() / "missing" / "x.db"), Json::object());
    FAIL();
  } catch (const TelemetryError& e) {
    EXPECT_NE(std::string(e.what()).find("directory " + (d.path() / "missing").string() + " does not exist"),
              std::string::npos)
        << e.what();
  }
  EXPECT_THROW(Recorder(RecorderConfig::to_file("/proc/lmt-telemetry.db"), Json::object()), TelemetryError);
  // A file holding something else (not SQLite).
  std::ofstream(d.path() / "text.db") << "not a database\n";
  EXPECT_THROW(Recorder(RecorderConfig::to_file(d.path() / "text.db"), Json::object()), TelemetryError);
  // Full disk: a child whose file size limit is 64 KiB writes until SQLite cannot; the write
  // throws a TelemetryError naming the file (exit 3 from the child), never a silent drop.
  const pid_t pid = ::fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    ::signal(SIGXFSZ, SIG_IGN);
    rlimit lim{64 * 1024, 64 * 1024};
    ::setrlimit(RLIMIT_FSIZE, &lim);
    try {
      RecorderConfig c;
      c.file = d.path() / "full.db";
      c.batch_rows = 100;
      Recorder r(c, Json::object());
      for (std::uint64_t k = 0; k < 100000; ++k) {
        const auto s = state(k);
        r.write(topic("AxisState"), &s);
      }
      ::_exit(0);
    } catch (const TelemetryError& e) {
      ::_exit(std::string(e.what()).find("full.db") != std::string::npos ? 3 : 4);
    } catch (...) {
      ::_exit(5);
    }
  }
  int status = 0;
  ::waitpid(pid, &status, 0);
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 3);
}

TEST(Recorder, AfterSigkillTheFileIsIntactAndHoldsEveryCommittedRow) {
  TempDir d;
  const fs::path db = d.path() / "k.db";
  int pipe_fd[2];
  ASSERT_EQ(::pipe(pipe_fd), 0);
  const pid_t pid = ::fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    ::close(pipe_fd[0]);
    RecorderConfig c;
    c.file = db;
    c.batch_rows = 1000;
    c.batch_s = 1e9;  // commits by count only: the parent knows each one
    Recorder r(c, Json::object());
    for (std::uint64_t k = 0;; ++k) {
      const auto s = state(k);
      r.write(topic("AxisState"), &s);
      if ((k + 1) % 1000 == 0) {  // that write committed the batch: tell the parent how many
        const std::uint64_t n = k + 1;
        if (::write(pipe_fd[1], &n, sizeof n) != sizeof n) ::_exit(1);
      }
    }
  }
  ::close(pipe_fd[1]);
  std::uint64_t committed = 0, n = 0;
  while (committed < 50000 && ::read(pipe_fd[0], &n, sizeof n) == sizeof n) committed = n;
  ::kill(pid, SIGKILL);  // mid-batch: the child is writing the next one
  ::waitpid(pid, nullptr, 0);
  while (::read(pipe_fd[0], &n, sizeof n) == sizeof n) committed = n;
  ::close(pipe_fd[0]);
  EXPECT_EQ(describe(db)["integrity"], "ok");
  const auto rows = count(db, "AxisState");
  std::printf("killed after %llu committed rows; the file holds %lld\n", static_cast<unsigned long long>(committed),
              static_cast<long long>(rows));
  EXPECT_GE(rows, static_cast<std::int64_t>(committed));
  EXPECT_EQ(rows % 1000, 0);  // whole batches only
  // A restarted recorder carries on in the same file from the next seq without a false gap.
  {
    Recorder r(RecorderConfig::to_file(db), Json::object());
    const auto s = state(static_cast<std::uint64_t>(rows));
    r.write(topic("AxisState"), &s);
    EXPECT_EQ(r.gap_count(), 0u);
  }
  EXPECT_EQ(count(db, "AxisState"), rows + 1);
}

TEST(Recorder, ARecordOfAnotherIdlIsRefusedNotMixed) {
  TempDir d;
  const fs::path db = d.path() / "old.db";
  {
    Database x(db, false);
    x.exec("CREATE TABLE AxisState (mount_id TEXT, t_ns INTEGER)");
  }
  try {
    Recorder r(RecorderConfig::to_file(db), Json::object());
    FAIL();
  } catch (const TelemetryError& e) {
    EXPECT_NE(std::string(e.what()).find("table AxisState has other columns"), std::string::npos) << e.what();
  }
}

// ---- the recorder's duty: rotation names, retention, the disk threshold, the limits' flags, health

namespace {
void touch(const fs::path& p, std::size_t bytes) { std::ofstream(p, std::ios::binary) << std::string(bytes, 'x'); }
std::vector<std::string> names(const std::vector<RecordFile>& fs_) {
  std::vector<std::string> out;
  for (const auto& f : fs_) out.push_back(f.path.filename().string());
  return out;
}
}  // namespace

TEST(Retention, RotationNamesRoundTripAndSortByPartNotByText) {
  const fs::path f = "/rec/run.db";
  EXPECT_EQ(part_path(f, 0), f);
  EXPECT_EQ(part_path(f, 1), "/rec/run-1.db");
  EXPECT_EQ(part_path(f, 12), "/rec/run-12.db");
  for (int i : {0, 1, 9, 10, 1000}) EXPECT_EQ(part_index(f, part_path(f, i)), i);
  for (const char* other : {"/rec/run-.db", "/rec/run-x.db", "/rec/run-1.db-wal", "/rec/runs-1.db", "/rec/run-0.db",
                            "/rec/other.db"})
    EXPECT_FALSE(part_index(f, other).has_value()) << other;
  EXPECT_EQ(run_path("/d", "20261219T010203Z", 42, 7), "/d/lmt-20261219T010203Z-42-007.db");
  EXPECT_EQ(run_path("/d", "20261219T010203Z", 42, 1234), "/d/lmt-20261219T010203Z-42-1234.db");

  TempDir d;
  for (int i : {10, 2, 0, 1}) touch(part_path(d.path() / "run.db", i), 10);
  touch(d.path() / "notes.txt", 10);
  EXPECT_EQ(names(record_files(d.path() / "run.db", {})),
            (std::vector<std::string>{"run.db", "run-1.db", "run-2.db", "run-10.db"}));
  TempDir r;
  for (const auto& [stamp, pid, i] : std::vector<std::tuple<std::string, long, int>>{
           {"20261219T020000Z", 7, 1}, {"20261219T010000Z", 9, 1000}, {"20261219T010000Z", 9, 999},
           {"20261219T010000Z", 9, 0}})
    touch(run_path(r.path(), stamp, pid, i), 10);
  touch(r.path() / "lmt-garbage.db", 10);
  EXPECT_EQ(names(record_files({}, r.path())),
            (std::vector<std::string>{"lmt-20261219T010000Z-9-000.db", "lmt-20261219T010000Z-9-999.db",
                                      "lmt-20261219T010000Z-9-1000.db", "lmt-20261219T020000Z-7-001.db"}));
}

TEST(Retention, DeletesTheOldestRotatedFilesOnlyUntilTheRestFit) {
  const auto file = [](const char* n, std::uint64_t b, bool in_use = false) { return RecordFile{n, b, in_use}; };
  const std::vector<RecordFile> files = {file("a", 100), file("b", 100), file("c", 100), file("d", 100),
                                         file("cur", 100)};
  EXPECT_TRUE(retention_victims(files, "cur", 0).empty());    // 0: keep all
  EXPECT_TRUE(retention_victims(files, "cur", 400).empty());  // the current file does not count
  EXPECT_EQ(retention_victims(files, "cur", 399), (std::vector<fs::path>{"a"}));
  EXPECT_EQ(retention_victims(files, "cur", 250), (std::vector<fs::path>{"a", "b"}));
  EXPECT_EQ(retention_victims(files, "cur", 1), (std::vector<fs::path>{"a", "b", "c", "d"}));
  EXPECT_EQ(retained_bytes(files, "cur"), 400u);
  // A file in use (a -wal beside it) is neither deleted nor counted.
  const std::vector<RecordFile> busy = {file("a", 100, true), file("b", 100), file("c", 100), file("cur", 100)};
  EXPECT_EQ(retention_victims(busy, "cur", 150), (std::vector<fs::path>{"b"}));
  EXPECT_EQ(retained_bytes(busy, "cur"), 200u);
}

TEST(Retention, ARotatingRecorderKeepsTheLimitDeletesOnlyTheOldestAndLosesNoRowOfTheFilesKept) {
  TempDir d;
  RecorderConfig c = RecorderConfig::to_file(d.path() / "r.db");
  c.rotate_bytes = 128 * 1024;
  c.keep_bytes = 3 * 128 * 1024;
  c.batch_rows = 500;
  std::vector<fs::path> written;
  std::uint64_t deleted = 0;
  constexpr std::uint64_t kRows = 30000;
  {
    Recorder r(c, Json::object());
    for (std::uint64_t k = 0; k < kRows; ++k) {
      const auto s = state(k);
      r.write(topic("AxisState"), &s);
    }
    r.flush();
    written = r.files();
    deleted = r.files_deleted();
    EXPECT_LE(r.retained_bytes(), c.keep_bytes);
    EXPECT_GT(r.retained_bytes(), 0u);
  }
  ASSERT_GE(written.size(), 6u);
  ASSERT_GE(deleted, 1u);
  // The files left are the newest ones, consecutive: the oldest `deleted` went.
  std::vector<fs::path> left;
  for (const auto& f : written)
    if (fs::exists(f)) left.push_back(f);
  EXPECT_EQ(left, std::vector<fs::path>(written.begin() + static_cast<std::ptrdiff_t>(deleted), written.end()));
  std::uint64_t rotated = 0;
  for (std::size_t i = 0; i + 1 < left.size(); ++i) rotated += fs::file_size(left[i]);
  EXPECT_LE(rotated, c.keep_bytes);
  // Each row in exactly one file, and the files kept hold an unbroken run of seq up to the last.
  std::int64_t rows = 0, first = -1, last = -1;
  for (const auto& f : left) {
    Database db(f, true);
    Statement q = db.prepare("SELECT COUNT(*), MIN(seq), MAX(seq) FROM AxisState");
    ASSERT_TRUE(q.step());
    const auto n = sqlite3_column_int64(q.get(), 0), lo = sqlite3_column_int64(q.get(), 1),
               hi = sqlite3_column_int64(q.get(), 2);
    if (n == 0) continue;  // the newest part, opened by a rotation right after the last commit
    if (first < 0) first = lo;
    else EXPECT_EQ(lo, last + 1) << f;
    EXPECT_EQ(hi - lo + 1, n) << f;
    last = hi;
    rows += n;
  }
  EXPECT_EQ(last, static_cast<std::int64_t>(kRows) - 1);
  EXPECT_EQ(rows, last - first + 1);

  // A restart after retention deleted the first parts (r.db itself included) carries on in the
  // newest part, not in a fresh r.db.
  ASSERT_FALSE(fs::exists(d.path() / "r.db"));
  Recorder again(c, Json::object());
  EXPECT_EQ(again.file(), left.back());
}

TEST(Retention, TheDiskThresholdAlarmsOnceAndRecoversOnlyAboveItsHysteresis) {
  constexpr std::uint64_t kMiB = 1024 * 1024;
  DiskThreshold off(0);
  EXPECT_EQ(off.update(0), DiskThreshold::Change::none);
  DiskThreshold t(100 * kMiB);
  EXPECT_EQ(t.recover_bytes(), 110 * kMiB);
  EXPECT_EQ(t.update(200 * kMiB), DiskThreshold::Change::none);
  EXPECT_EQ(t.update(100 * kMiB), DiskThreshold::Change::none);  // at the threshold: not below it
  EXPECT_EQ(t.update(100 * kMiB - 1), DiskThreshold::Change::became_low);
  EXPECT_TRUE(t.low());
  for (std::uint64_t f : {99 * kMiB, 105 * kMiB, 90 * kMiB, 110 * kMiB - 1})  // hovering: no second alarm
    EXPECT_EQ(t.update(f), DiskThreshold::Change::none) << f;
  EXPECT_EQ(t.update(110 * kMiB), DiskThreshold::Change::recovered);
  EXPECT_FALSE(t.low());
  EXPECT_EQ(DiskThreshold(kMiB).recover_bytes(), 2 * kMiB);  // at least 1 MiB of hysteresis
}

TEST(Retention, TheLimitsFlagsAreCheckedWithTheFlagAndTheRangeNamed) {
  const auto l = recording_limits(1.5, 2, 64);
  EXPECT_EQ(l.rotate_bytes, 1536u * 1024);
  EXPECT_EQ(l.keep_bytes, 2ull << 30);
  EXPECT_EQ(l.min_free_bytes, 64ull << 20);
  EXPECT_EQ(recording_limits(0, 0, 0).keep_bytes, 0u);
  const auto error = [](double r, double k, double m) {
    try {
      recording_limits(r, k, m);
    } catch (const ConfigError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_NE(error(-1, 0, 0).find("--rotate-mb: -1 is outside [0, 1e+06]"), std::string::npos) << error(-1, 0, 0);
  EXPECT_NE(error(1, -2, 0).find("--keep-gib: -2 is outside [0, 1e+06]"), std::string::npos) << error(1, -2, 0);
  EXPECT_NE(error(0, 0, std::nan("")).find("--min-free-mb"), std::string::npos);
  EXPECT_NE(error(0, 1, 0).find("--keep-gib: needs --rotate-mb"), std::string::npos);
  EXPECT_NE(error(2048, 1, 0).find("--keep-gib: 1 GiB holds less than one rotated file of --rotate-mb 2048 MiB"),
            std::string::npos)
      << error(2048, 1, 0);
  EXPECT_EQ(error(1024, 1, 0), "no error");
}

TEST(Health, SaysDiskLowOnceRecoversAndSaysRecordingStoppedOnceWithTheRowsLost) {
  TempDir d;
  Recorder r(RecorderConfig::to_file(d.path() / "h.db"), Json::object());
  constexpr std::uint64_t kMiB = 1024 * 1024;
  HealthMonitor m(100 * kMiB);
  constexpr std::int64_t s = 1'000'000'000;
  EXPECT_FALSE(m.update(r, 500 * kMiB, 1 * s, 50 * s, 0));
  EXPECT_EQ(m.health().state, bus::kRecorderRecording);
  EXPECT_EQ(m.health().lag_s, -1);  // nothing recorded yet
  for (std::uint64_t k = 0; k < 1000; ++k) {
    const auto st = state(k);
    r.write(topic("AxisState"), &st);
  }
  auto a = m.update(r, 50 * kMiB, 3 * s, 60 * s, 59 * s);
  ASSERT_TRUE(a);
  EXPECT_EQ(a->code, "disk_low");
  EXPECT_EQ(a->severity, 2);
  EXPECT_NE(a->text.find("50.0 MiB free"), std::string::npos) << a->text;
  EXPECT_EQ(m.health().state, bus::kRecorderDegraded);
  EXPECT_EQ(m.health().reason, "disk_low");
  EXPECT_DOUBLE_EQ(m.health().rows_per_s, 500.0);  // 1000 rows over 2 s
  EXPECT_DOUBLE_EQ(m.health().lag_s, 1.0);
  EXPECT_EQ(m.health().rows_total, 1000u);
  EXPECT_EQ(m.health().rows_pending, 1000u);  // not committed yet
  EXPECT_FALSE(m.update(r, 40 * kMiB, 4 * s, 61 * s, 61 * s));  // still low: no second alarm
  r.flush();
  a = m.update(r, 200 * kMiB, 5 * s, 62 * s, 61 * s);
  ASSERT_TRUE(a);
  EXPECT_EQ(a->code, "disk_ok");
  EXPECT_EQ(a->severity, 0);
  EXPECT_EQ(m.health().state, bus::kRecorderRecording);
  EXPECT_EQ(m.health().rows_pending, 0u);

  a = m.stopped("SQLite: database or disk is full", &r);
  ASSERT_TRUE(a);
  EXPECT_EQ(a->code, "recording_stopped");
  EXPECT_EQ(a->severity, 2);
  EXPECT_NE(a->text.find("database or disk is full; 1000 rows committed"), std::string::npos) << a->text;
  EXPECT_EQ(m.health().state, bus::kRecorderStopped);
  EXPECT_FALSE(m.stopped("again", &r));  // said once
  EXPECT_FALSE(m.update(r, 0, 6 * s, 63 * s, 61 * s));  // a stopped recorder raises no disk alarm
  EXPECT_EQ(m.health().state, bus::kRecorderStopped);
  m.shutdown();
  EXPECT_EQ(m.health().reason, "recording_stopped");  // the cause stays
}

// Any sample as JSON from the reflection: every member under its IDL name in IDL order, arrays
// as arrays, an enum by its enumerator's short name (a value the IDL does not name as the number), a
// null string as null, a bounded string read only to its bound.
TEST(SampleJson, EveryMemberOfEveryTopicByItsIdlNameWithEnumsByName) {
  for (const auto& t : topics()) {
    std::vector<unsigned char> zero(t.descriptor->m_size, 0);
    const auto j = sample_json(t, zero.data());
    ASSERT_EQ(j.size(), t.fields.size()) << t.name;
    std::size_t i = 0;
    for (const auto& [k, v] : j.items()) {
      const Field& f = t.fields[i++];
      EXPECT_EQ(k, f.name) << t.name;
      if (f.kind == Kind::Text) {
        EXPECT_TRUE(f.size == 0 ? v.is_null() : v == "") << t.name << "." << k;
      } else if (f.count > 1) {
        EXPECT_EQ(v.size(), f.count) << t.name << "." << k;
      } else if (f.kind == Kind::Enum) {
        EXPECT_EQ(v, find_enum(f.enum_type)->names[0]) << t.name << "." << k;
      }
    }
  }
  lmt_AxisState s{};
  bus::put(s.mount_id, "lmt7", "mount_id");
  s.seq = 18446744073709551615ull;
  s.q[1] = -0.25;
  s.braked = true;
  s.fault_code = static_cast<lmt_FaultCode>(99);
  const auto j = sample_json(topic("AxisState"), &s);
  EXPECT_EQ(j["mount_id"], "lmt7");
  EXPECT_EQ(j["seq"].get<std::uint64_t>(), 18446744073709551615ull);
  EXPECT_EQ(j["q"], (nlohmann::ordered_json{0.0, -0.25}));
  EXPECT_EQ(j["braked"], true);
  EXPECT_EQ(j["fault_code"], 99) << "a value the IDL does not name";
  s.fault_code = lmt_FAULT_OVERACCEL;
  EXPECT_EQ(sample_json(topic("AxisState"), &s)["fault_code"], "OVERACCEL");
}
