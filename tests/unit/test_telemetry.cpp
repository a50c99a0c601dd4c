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
#include "telemetry/database.hpp"
#include "telemetry/export.hpp"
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
  static char mount[] = "lmt1", none[] = "";
  s.mount_id = mount;
  s.t_ns = 1'677'729'600'000'000'000 + static_cast<std::int64_t>(k) * 1'000'000;
  s.seq = k;
  s.q[0] = 1.0 + 1e-3 * static_cast<double>(k);
  s.q[1] = -0.25 / 3.0;
  s.qd[0] = std::nextafter(0.1, 1.0);
  s.qd[1] = 1e-300;
  s.tau_applied[0] = 30.0;
  s.braked = k % 2 == 1;
  s.fault_reason = none;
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
                                             "MirrorStatus", "Event", "EventMark", "SimClock"}));
  const TopicSchema& a = topic("AxisState");
  EXPECT_EQ(a.columns(), (std::vector<std::string>{"mount_id", "t_ns", "seq", "q_0", "q_1", "qd_0", "qd_1",
                                                   "tau_applied_0", "tau_applied_1", "braked", "fault", "fault_reason",
                                                   "fault_code", "commands_received", "deadline_misses", "latency_us_p50",
                                                   "latency_us_p99", "latency_us_p999", "latency_us_max", "overruns"}));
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
    topic("Weather");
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
        {"module m { struct S { @optional double x; }; };", "annotation @optional"}}) {
    try {
      parse_idl(idl);
      FAIL() << idl;
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
    }
  }
  // The IDL and a descriptor that disagree (here: a wrong array length) stop the schema.
  IdlFile f = parse_idl("module lmt { struct AxisCommand { @key string mount_id; int64 t_ns; uint64 seq; double tau[3];"
                        " boolean enable; boolean clear_fault; }; };");
  try {
    build_schema(f.structs[0], lmt_AxisCommand_desc, f.enums);
    FAIL();
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("member tau: the IDL declares 3 elements, the descriptor 2"), std::string::npos)
        << e.what();
  }
  f = parse_idl("module lmt { struct AxisCommand { @key string mount_id; int64 t_ns; }; };");
  EXPECT_THROW(build_schema(f.structs[0], lmt_AxisCommand_desc, f.enums), std::runtime_error);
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
    static char m[] = "lmt1", law[] = "nbc-stsm", tgt[] = "Regulus, \"a\" star", none[] = "";
    c.mount_id = m;
    c.controller = law;
    c.target = tgt;
    c.fault_reason = none;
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
    t.mount_id = m;
    t.target = tgt;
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
    t.mount_id = m;
    t.target = tgt;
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
