// The telemetry recorder with real daemons on the test's own DDS domain (loopback only): every
// AxisState of a run recorded, no gap; SIGKILL mid-run and a restart; a realtime run at 1 kHz
// with every topic; bad flags. Every process is killed by pid at the end.
#include <gtest/gtest.h>

#include <fstream>
#include <regex>
#include <thread>

#include "fleet_support.hpp"
#include "harness.hpp"
#include "telemetry/database.hpp"
#include "telemetry/export.hpp"
#include "util/config.hpp"

using namespace lmt;
using lmt::testing::Stack;
namespace fs = std::filesystem;

namespace {

/// Rows of a table, or -1 while the file or table does not exist yet.
std::int64_t rows(const fs::path& db, const std::string& sql) { return lmt::testing::query_int(db, sql); }

fs::path scenario(Stack& st, double duration_s) {
  Json sc = load_json_file(default_deploy_dir() / "scenarios" / "regulus-2023-03-01.json");
  sc["duration_s"] = duration_s;
  sc["controller"] = "tida-pbc";
  const auto file = st.dir() / "scenario.json";
  std::ofstream(file) << sc.dump(2);
  return file;
}

/// The step the plant says its lockstep run ended at ("run complete at step N").
long completed_step(Stack& st) {
  std::smatch m;
  const std::string log = st.log("lmt-plant");
  static const std::regex re("run complete at step ([0-9]+)");
  return std::regex_search(log, m, re) ? std::stol(m[1]) : -1;
}

/// The plant first; once the recorder (`recorder` is its log label) hears the plant's writers,
/// the rest. A lockstep plant publishes nothing before its controller answers, so the recorder
/// is matched before the first state: a writer matched while it is already publishing can
/// lose samples in the hand-over (the recorder then reports the gap).
void start_lockstep(Stack& st, const fs::path& sc, const std::string& recorder) {
  st.start("lmt-plant", {"--mode", "lockstep", "--scenario", sc.string()});
  ASSERT_TRUE(st.wait_log(recorder, "AxisState: 1 writer matched")) << st.log(recorder);
  ASSERT_TRUE(st.wait_log(recorder, "MirrorState: 1 writer matched")) << st.log(recorder);
  for (const char* d : {"lmt-ephemeris", "lmt-axis-controller"})
    st.start(d, {"--mode", "lockstep", "--scenario", sc.string()});
}

}  // namespace

TEST(Telemetry, RecordsEveryAxisStateOfALockstepRunWithoutAGap) {
  Stack st(131, "tm-lockstep");
  const fs::path db = st.dir() / "run.db";
  const auto sc = scenario(st, 20.0);
  const pid_t rec = st.start("lmt-telemetry", {"--mode", "lockstep", "--scenario", sc.string(), "--db", db.string()});
  ASSERT_TRUE(st.wait_log("lmt-telemetry", "ready")) << st.log("lmt-telemetry");
  start_lockstep(st, sc, "lmt-telemetry");
  ASSERT_TRUE(st.wait_log("lmt-plant", "run complete", 120)) << st.log("lmt-plant");
  const long n = completed_step(st);
  ASSERT_EQ(n, 20000);
  std::this_thread::sleep_for(std::chrono::milliseconds(500));  // the last samples in flight
  EXPECT_EQ(st.stop(rec), 0) << st.log("lmt-telemetry");
  EXPECT_TRUE(st.wait_log("lmt-telemetry", "lmt-telemetry stopped"));

  // The plant published states 0..n (and then republished n while it waited to be stopped).
  EXPECT_EQ(rows(db, "SELECT COUNT(*) FROM AxisState"), n + 1);
  EXPECT_EQ(rows(db, "SELECT COUNT(DISTINCT seq) FROM AxisState"), n + 1);
  EXPECT_EQ(rows(db, "SELECT MAX(seq) FROM AxisState"), n);
  EXPECT_EQ(rows(db, "SELECT COUNT(*) FROM _gaps"), 0);
  // Every state answered once, in lockstep.
  EXPECT_EQ(rows(db, "SELECT COUNT(DISTINCT seq) FROM AxisCommand WHERE seq < " + std::to_string(n)), n);
  EXPECT_GE(rows(db, "SELECT COUNT(*) FROM TrackReference"), 200);  // 10 Hz over 20 s
  EXPECT_GE(rows(db, "SELECT COUNT(*) FROM ControllerStatus WHERE controller = 'tida-pbc'"), 100);
  const Json info = telemetry::describe(db);
  EXPECT_EQ(info["integrity"], "ok");
  EXPECT_EQ(info["meta"]["source"], "lmt-telemetry");
  std::printf("lockstep 20 s: plant completed step %ld; %lld AxisState rows, %lld distinct seq, %lld gaps\n", n,
              static_cast<long long>(rows(db, "SELECT COUNT(*) FROM AxisState")),
              static_cast<long long>(rows(db, "SELECT COUNT(DISTINCT seq) FROM AxisState")),
              static_cast<long long>(rows(db, "SELECT COUNT(*) FROM _gaps")));

  // Export: a window of 11 rows by UTC, CSV with its header.
  const auto ex = st.dir() / "window.csv";
  std::string cmd = lmt::testing::bin("lmt-telemetry").string() + " export --db " + db.string() +
                    " --topic AxisState --from 2023-03-02T04:00:01Z --to 2023-03-02T04:00:01.010Z --format csv --out " +
                    ex.string() + " 2>/dev/null";
  ASSERT_EQ(std::system(cmd.c_str()), 0);
  const std::string csv = lmt::testing::read_file(ex);
  EXPECT_EQ(std::count(csv.begin(), csv.end(), '\n'), 12) << csv;
  EXPECT_EQ(csv.rfind("mount_id,t_ns,seq,q_0,q_1,", 0), 0u) << csv;
}

TEST(Telemetry, SigkillMidRunLeavesAnIntactFileAndARestartedRecorderCarriesOnInIt) {
  Stack st(132, "tm-kill");
  const fs::path db = st.dir() / "run.db";
  const auto sc = scenario(st, 40.0);
  pid_t rec = st.start("lmt-telemetry", {"--mode", "lockstep", "--db", db.string()}, "rec1");
  ASSERT_TRUE(st.wait_log("rec1", "ready")) << st.log("rec1");
  start_lockstep(st, sc, "rec1");
  // Mid-run: once a few thousand states are committed.
  const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(60);
  while (rows(db, "SELECT COUNT(*) FROM AxisState") < 3000 && std::chrono::steady_clock::now() < until)
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  st.kill9(rec);
  ASSERT_EQ(completed_step(st), -1) << "the run ended before the recorder was killed";
  const auto before = rows(db, "SELECT COUNT(*) FROM AxisState");
  EXPECT_EQ(telemetry::describe(db)["integrity"], "ok");
  EXPECT_GE(before, 3000);
  rec = st.start("lmt-telemetry", {"--mode", "lockstep", "--db", db.string()}, "rec2");
  ASSERT_TRUE(st.wait_log("rec2", "ready")) << st.log("rec2");
  ASSERT_TRUE(st.wait_log("lmt-plant", "run complete", 120)) << st.log("lmt-plant");
  const long n = completed_step(st);
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  EXPECT_EQ(st.stop(rec), 0) << st.log("rec2");

  const auto after = rows(db, "SELECT COUNT(*) FROM AxisState");
  const auto missing = rows(db, "SELECT COALESCE(SUM(missing), 0) FROM _gaps WHERE topic = 'AxisState'");
  std::printf("killed with %lld AxisState rows committed; after the restart %lld rows + %lld reported missing "
              "(lost across the restart) = %lld = states 0..%ld\n",
              static_cast<long long>(before), static_cast<long long>(after), static_cast<long long>(missing),
              static_cast<long long>(after + missing), n);
  EXPECT_EQ(telemetry::describe(db)["integrity"], "ok");
  EXPECT_GT(after, before);
  // The writers keep their last 1000 states for a recorder that matches late, so a restart
  // quicker than 1 s loses nothing; a slower one leaves one gap, counted.
  const auto state_gaps = rows(db, "SELECT COUNT(*) FROM _gaps WHERE topic = 'AxisState'");
  EXPECT_GE(state_gaps, 0);  // -1: the query failed
  EXPECT_LE(state_gaps, 1);
  // Nothing unaccounted for: every state is either a row or counted in the gap.
  EXPECT_EQ(after + missing, n + 1);
  EXPECT_EQ(rows(db, "SELECT COUNT(*) - COUNT(DISTINCT seq) FROM AxisState"), 0);
  // The track's durable history, received again by the restarted recorder, is not doubled.
  EXPECT_EQ(rows(db, "SELECT COUNT(*) - COUNT(DISTINCT seq) FROM TrackReference"), 0);
}

TEST(Telemetry, KeepsUpWithEveryTopicOfARealtimeRunAtOneKilohertz) {
  Stack st(133, "tm-realtime");
  const fs::path dir = st.dir() / "telemetry";
  fs::create_directories(dir);
  const pid_t rec = st.start("lmt-telemetry", {"--mode", "realtime", "--dir", dir.string()});
  ASSERT_TRUE(st.wait_log("lmt-telemetry", "ready")) << st.log("lmt-telemetry");
  for (const char* d : {"lmt-plant", "lmt-ephemeris", "lmt-axis-controller", "lmt-mirror-controller"})
    st.start(d, {"--mode", "realtime"});
  for (const char* d : {"lmt-plant", "lmt-ephemeris", "lmt-axis-controller", "lmt-mirror-controller"})
    ASSERT_TRUE(st.wait_log(d, "ready")) << d << st.log(d);
  ASSERT_EQ(st.lmtctl({"mirror", "focal-length", "2.0"}).status, 0);
  std::this_thread::sleep_for(std::chrono::seconds(10));
  EXPECT_EQ(st.stop(rec), 0) << st.log("lmt-telemetry");
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(dir))
    if (e.path().extension() == ".db") files.push_back(e.path());
  ASSERT_EQ(files.size(), 1u);
  const fs::path db = files.front();
  // From 1 s after the first state on: the recorder matched the plant while it was already
  // publishing, and that hand-over may lose samples (reported as a gap); keeping up is about
  // what follows.
  const std::string from = "(SELECT MIN(seq) + 1000 FROM AxisState)";
  const auto states = rows(db, "SELECT COUNT(*) FROM AxisState WHERE seq >= " + from);
  const auto span = rows(db, "SELECT MAX(seq) - " + from + " + 1 FROM AxisState");
  const auto total = rows(db,
                          "SELECT (SELECT COUNT(*) FROM AxisState) + (SELECT COUNT(*) FROM AxisCommand) + "
                          "(SELECT COUNT(*) FROM MirrorState) + (SELECT COUNT(*) FROM MirrorCommand) + "
                          "(SELECT COUNT(*) FROM SimClock) + (SELECT COUNT(*) FROM ControllerStatus) + "
                          "(SELECT COUNT(*) FROM MirrorStatus) + (SELECT COUNT(*) FROM TrackReference)");
  const std::string late_gaps =
      "SELECT COUNT(*) FROM _gaps WHERE topic IN ('AxisState', 'MirrorState') AND after_seq >= " + from;
  // AxisCommand's seq jumps where the controller answered only the newest of several states
  // (realtime): reported as gaps of that stream, which they are.
  std::printf("realtime ~10 s: from 1 s on %lld AxisState rows spanning %lld steps, no gap: %s; %lld rows in all "
              "topics; AxisCommand seq jumps (states not answered): %lld\n",
              static_cast<long long>(states), static_cast<long long>(span), rows(db, late_gaps) == 0 ? "yes" : "NO",
              static_cast<long long>(total),
              static_cast<long long>(rows(db, "SELECT COUNT(*) FROM _gaps WHERE topic = 'AxisCommand'")));
  EXPECT_GE(states, 8000);
  EXPECT_EQ(states, span);
  EXPECT_EQ(rows(db, late_gaps), 0);
  EXPECT_GE(rows(db, "SELECT COUNT(*) FROM MirrorState"), 9000);
  EXPECT_GE(rows(db, "SELECT COUNT(*) FROM CommandAck"), 2);  // the focal-length command's answers
}

TEST(Telemetry, BadFlagsAndUnwritableFilesAreClearErrors) {
  Stack st(134, "tm-bad");
  struct Case {
    std::string args;
    int status;
    std::string needle;
  };
  const std::string t = lmt::testing::bin("lmt-telemetry").string();
  for (const Case& c : {Case{"--domain 134 --db /nonexistent/dir/x.db", 1, "directory /nonexistent/dir does not exist"},
                        Case{"--domain 134", 2, "exactly one of --db FILE or --dir DIR"},
                        Case{"--domain 134 --db a.db --dir /tmp", 2, "exactly one of --db FILE or --dir DIR"},
                        Case{"--domain 134 --dir /nonexistent", 2, "--dir: /nonexistent is not a directory"},
                        Case{"--domain 134 --db x.db --rotate-mb -1", 2, "--rotate-mb"},
                        Case{"export --db /nonexistent.db --topic AxisState --format csv", 1, "does not exist"},
                        Case{"export --db x.db --topic Weather --format csv", 2, "unknown topic 'Weather'"},
                        Case{"export --db x.db --topic AxisState --format xml", 2, "not one of"},
                        Case{"export --db x.db --topic AxisState", 2, "--format csv|jsonl is required"},
                        Case{"export --db x.db --topic AxisState --format csv --from yesterday", 2, "--from"},
                        Case{"info", 2, "--db FILE is required"}}) {
    const fs::path out = st.dir() / "out.txt";
    const int rc = std::system((t + " " + c.args + " > " + out.string() + " 2>&1").c_str());
    const std::string text = lmt::testing::read_file(out);
    EXPECT_EQ(WIFEXITED(rc) ? WEXITSTATUS(rc) : -1, c.status) << c.args << "\n" << text;
    EXPECT_NE(text.find(c.needle), std::string::npos) << c.args << "\n" << text;
  }
}
