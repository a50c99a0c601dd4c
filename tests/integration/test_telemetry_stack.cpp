// The telemetry recorder with real daemons on the test's own DDS domain (loopback only): every
// AxisState of a run recorded, no gap; SIGKILL mid-run and a restart; a realtime run at 1 kHz
// with every topic; bad flags; recording as a duty (issue 13 case 8: the disk below --min-free-mb,
// a write error, rotation and retention). Every process is killed by pid at the end.
#include <gtest/gtest.h>

#include <fstream>
#include <algorithm>
#include <map>
#include <regex>
#include <thread>

#include "fleet_support.hpp"
#include "harness.hpp"
#include "stack_support.hpp"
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
  // Its receive thread at SCHED_FIFO 70, as stack.sh deploys a recorder: it takes every sample off
  // the socket as it arrives, however busy the machine (at normal priority, a starved receive
  // thread overflows the socket buffer, and a state older than the writer's 1000 kept is lost).
  const pid_t rec = st.start("lmt-telemetry",
                             {"--mode", "lockstep", "--scenario", sc.string(), "--db", db.string(), "--rt-recv"});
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
  // Both recorders' receive threads at SCHED_FIFO 70, as stack.sh deploys them (at normal
  // priority a starved receive thread on a loaded machine loses states older than the writer's
  // 1000 kept, before the kill as well).
  pid_t rec = st.start("lmt-telemetry", {"--mode", "lockstep", "--db", db.string(), "--rt-recv"}, "rec1");
  ASSERT_TRUE(st.wait_log("rec1", "ready")) << st.log("rec1");
  start_lockstep(st, sc, "rec1");
  // Mid-run: once a few thousand states are committed.
  const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(60);
  while (rows(db, "SELECT COUNT(*) FROM AxisState") < 3000 && std::chrono::steady_clock::now() < until)
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  st.kill9(rec);
  ASSERT_EQ(completed_step(st), -1) << "the run ended before the recorder was killed";
  const auto before = rows(db, "SELECT COUNT(*) FROM AxisState");
  const auto killed_at = rows(db, "SELECT MAX(seq) FROM AxisState");
  EXPECT_EQ(telemetry::describe(db)["integrity"], "ok");
  EXPECT_GE(before, 3000);
  EXPECT_EQ(killed_at, before - 1) << "the first recorder's rows are not states 0.." << before - 1;
  rec = st.start("lmt-telemetry", {"--mode", "lockstep", "--db", db.string(), "--rt-recv"}, "rec2");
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
  // The writers keep their last 1000 states for a recorder that matches late, so a quick restart
  // loses nothing. A slower one loses what the writers no longer hold, and a restarted recorder
  // catching up on that backlog on a loaded machine may fall behind the lockstep plant once more
  // (one CI run: 82 states lost at the restart, 52 more 210 states later). Every such loss is a
  // stated gap and lies after the kill: the first recorder lost nothing before it.
  const auto state_gaps = rows(db, "SELECT COUNT(*) FROM _gaps WHERE topic = 'AxisState'");
  EXPECT_GE(state_gaps, 0);  // -1: the query failed
  std::string gap_list;
  for (long long i = 0; i < std::min<long long>(state_gaps, 10); ++i) {
    const std::string at = " FROM _gaps WHERE topic = 'AxisState' ORDER BY after_seq LIMIT 1 OFFSET " + std::to_string(i);
    gap_list += " after " + std::to_string(rows(db, "SELECT after_seq" + at)) + ": " +
                std::to_string(rows(db, "SELECT missing" + at)) + " missing;";
  }
  std::printf("AxisState gaps:%s\n", gap_list.empty() ? " none" : gap_list.c_str());
  EXPECT_EQ(rows(db, "SELECT COUNT(*) FROM _gaps WHERE topic = 'AxisState' AND after_seq < " +
                         std::to_string(killed_at)),
            0)
      << "a gap before the kill (the first recorder had committed states 0.." << killed_at << "):" << gap_list;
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
  ASSERT_EQ(st.lmtctl({"--no-wait", "mirror", "focal-length", "2.0"}).status, 0);  // spinning up meanwhile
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
                        Case{"--domain 134 --db x.db --keep-gib 1", 2, "--keep-gib: needs --rotate-mb"},
                        Case{"--domain 134 --db x.db --rotate-mb 2048 --keep-gib 1", 2,
                             "--keep-gib: 1 GiB holds less than one rotated file"},
                        Case{"--domain 134 --db x.db --min-free-mb -5", 2, "--min-free-mb: '-5' is not a number in"},
                        Case{"export --db /nonexistent.db --topic AxisState --format csv", 1, "does not exist"},
                        Case{"export --db x.db --topic Wind --format csv", 2, "unknown topic 'Wind'"},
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

// ---- recording as a duty (issue 13, case 8) -----------------------------------------------------

namespace {

using lmt::testing::Observer;

/// Events of `code` from lmt-telemetry seen by the observer.
std::vector<Observer::Event> recorder_events(Observer& obs, const std::string& code) {
  std::vector<Observer::Event> v;
  for (const auto& e : obs.events())
    if (e.code == code && e.source == "lmt-telemetry") v.push_back(e);
  return v;
}

/// The mount goes on: the plant's steps advance by `steps` while the controller says TRACKING.
bool keeps_tracking(Observer& obs, std::uint64_t steps, double timeout_s) {
  const std::uint64_t from = obs.last().seq;
  return obs.wait([&](const Observer::Last& l) { return l.mode == "TRACKING" && l.seq >= from + steps; }, timeout_s);
}

/// Every JSON line of a log that parses (lmtctl --json status --watch prints one per second).
std::vector<Json> json_lines(const std::string& text) {
  std::vector<Json> out;
  std::istringstream in(text);
  std::string line;
  while (std::getline(in, line))
    if (!line.empty() && line.front() == '{') {
      try {
        out.push_back(Json::parse(line));
      } catch (const std::exception&) {
      }
    }
  return out;
}

}  // namespace

TEST(RecordingDuty, DiskBelowTheThresholdIsOneErrorEventTheHealthSaysDegradedAndTheMountTracksOn) {
  Stack st(201, "duty-disk-low");
  Observer obs(st.domain());
  const fs::path db = st.dir() / "run.db";
  const auto sc = scenario(st, 600.0);  // longer than the test: it is stopped, not completed
  // A threshold above the disk's real free space (1e8 MiB, 95 TiB): the portable way to be low.
  const pid_t rec = st.start("lmt-telemetry", {"--mode", "lockstep", "--db", db.string(), "--min-free-mb", "1e8"});
  ASSERT_TRUE(st.wait_log("lmt-telemetry", "ready")) << st.log("lmt-telemetry");
  start_lockstep(st, sc, "lmt-telemetry");
  ASSERT_TRUE(obs.wait_event("disk_low", 30)) << obs.event_text() << st.log("lmt-telemetry");
  ASSERT_TRUE(keeps_tracking(obs, 5000, 90)) << obs.event_text();

  // The health (1 Hz) once it has counted the run's rows.
  Json j;
  const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(30);
  do {
    const auto r = st.lmtctl({"--json", "status"});
    ASSERT_EQ(r.status, 0) << r.err;
    j = Json::parse(r.out);
  } while ((j["recorders"].empty() || j["recorders"][0]["rows_total"].get<double>() < 1000 ||
            j["recorders"][0]["rows_per_s"].get<double>() <= 0) &&
           std::chrono::steady_clock::now() < until);
  EXPECT_EQ(j["recording"], "DEGRADED") << j.dump();
  ASSERT_EQ(j["recorders"].size(), 1u) << j.dump();
  const Json& h = j["recorders"][0];
  EXPECT_EQ(h["state"], "DEGRADED");
  EXPECT_EQ(h["reason"], "disk_low");
  EXPECT_EQ(h["file"], db.string());
  EXPECT_GE(h["rows_total"].get<double>(), 1000);
  EXPECT_GT(h["rows_per_s"].get<double>(), 0);
  EXPECT_GE(h["lag_s"].get<double>(), 0);
  EXPECT_GT(h["disk_free_bytes"].get<double>(), 0);
  EXPECT_LT(h["disk_free_bytes"].get<double>(), h["min_free_bytes"].get<double>());
  const auto text = st.lmtctl({"status"});
  EXPECT_NE(text.out.find("recorder: DEGRADED lmt-telemetry@"), std::string::npos) << text.out;
  EXPECT_NE(text.out.find("disk_low: "), std::string::npos) << text.out;

  // Still recording, and said once however long it stays low (one alarm per change of state).
  std::this_thread::sleep_for(std::chrono::seconds(3));
  ASSERT_TRUE(keeps_tracking(obs, 5000, 90)) << obs.event_text();
  const auto low = recorder_events(obs, "disk_low");
  ASSERT_EQ(low.size(), 1u) << obs.event_text();
  EXPECT_EQ(low[0].severity, 2);  // ERROR
  EXPECT_NE(low[0].text.find("below --min-free-mb"), std::string::npos) << low[0].text;
  EXPECT_TRUE(st.running(rec));
  EXPECT_EQ(st.stop(rec), 0) << st.log("lmt-telemetry");
  EXPECT_GT(rows(db, "SELECT COUNT(*) FROM AxisState"), 10000);
  EXPECT_EQ(rows(db, "SELECT COUNT(*) - COUNT(DISTINCT seq) FROM AxisState"), 0);
  EXPECT_GE(rows(db, "SELECT COUNT(*) FROM RecorderHealth WHERE state = 1 AND reason = 'disk_low'"), 1);
  EXPECT_EQ(rows(db, "SELECT COUNT(*) FROM Event WHERE code = 'disk_low'"), 1);
}

TEST(RecordingDuty, AWriteErrorIsOneErrorEventAStoppedHealthThenExitOneAndTheMountTracksOn) {
  Stack st(202, "duty-write-error");
  Observer obs(st.domain());
  const fs::path db = st.dir() / "run.db";
  const auto sc = scenario(st, 600.0);
  // A file that cannot grow past 2 MiB (RLIMIT_FSIZE, SIGXFSZ ignored: writes fail with EFBIG), as
  // a full disk does, without root or a small file system.
  const std::vector<std::string> limited = {"bash", "-c", "trap '' XFSZ; ulimit -f 2048 && exec \"$0\" \"$@\""};
  const pid_t rec = st.start("lmt-telemetry", {"--mode", "lockstep", "--db", db.string()}, "lmt-telemetry", limited);
  ASSERT_TRUE(st.wait_log("lmt-telemetry", "ready")) << st.log("lmt-telemetry");
  st.start("lmtctl", {"--json", "--timeout", "60", "status", "--watch"}, "watch");
  start_lockstep(st, sc, "lmt-telemetry");
  ASSERT_TRUE(obs.wait_event("recording_stopped", 90)) << obs.event_text() << st.log("lmt-telemetry");
  // It exits 1, after saying so.
  const auto exited = [&] {  // without reaping it (stop() does, and returns its status)
    siginfo_t si{};
    return ::waitid(P_PID, static_cast<id_t>(rec), &si, WEXITED | WNOHANG | WNOWAIT) == 0 && si.si_pid == rec;
  };
  for (int i = 0; i < 200 && !exited(); ++i) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  const int status = st.stop(rec);
  EXPECT_EQ(status, 1) << st.log("lmt-telemetry");
  ASSERT_TRUE(keeps_tracking(obs, 10000, 90)) << obs.event_text();

  const auto stopped = recorder_events(obs, "recording_stopped");
  ASSERT_EQ(stopped.size(), 1u) << obs.event_text();
  EXPECT_EQ(stopped[0].severity, 2);
  EXPECT_NE(stopped[0].text.find("UNRECORDED"), std::string::npos) << stopped[0].text;
  // The watching lmtctl showed the recorder STOPPED with the reason (it prints once a second,
  // and keeps the last health it heard).
  bool seen_stopped = false;
  for (int i = 0; i < 100 && !seen_stopped; ++i) {
    for (const auto& j : json_lines(st.log("watch")))
      if (j.value("recording", "") == "STOPPED" && j["recorders"].size() == 1 &&
          j["recorders"][0]["reason"] == "recording_stopped")
        seen_stopped = true;
    if (!seen_stopped) std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  EXPECT_TRUE(seen_stopped) << st.log("watch");
  // The recorder's own health and Events died with it; lmt-ephemeris, which outlives it, said
  // so in an Event of its own, and a new lmtctl shows that: STOPPED, never NONE.
  ASSERT_TRUE(obs.wait_event("recorder_stopped", 10)) << obs.event_text();
  std::vector<Observer::Event> said;
  for (const auto& e : obs.events())
    if (e.code == "recorder_stopped") said.push_back(e);
  ASSERT_EQ(said.size(), 1u) << obs.event_text();
  EXPECT_EQ(said[0].source, "lmt-ephemeris");
  EXPECT_EQ(said[0].severity, 2);
  EXPECT_NE(said[0].text.find("stopped: recording_stopped"), std::string::npos) << said[0].text;
  const auto r = st.lmtctl({"--json", "status"});
  ASSERT_EQ(r.status, 0) << r.err;
  const Json j = Json::parse(r.out);
  EXPECT_EQ(j["recording"], "STOPPED") << r.out;
  ASSERT_EQ(j["recorders"].size(), 1u) << r.out;
  EXPECT_EQ(j["recorders"][0]["reason"], "recorder_stopped") << r.out;
  EXPECT_NE(j["recorders"][0]["text"].get<std::string>().find("recording_stopped"), std::string::npos) << r.out;
  EXPECT_NE(st.lmtctl({"status"}).out.find("recorder: STOPPED (reported by lmt-ephemeris)"), std::string::npos);
  // What was committed before the error is intact.
  EXPECT_EQ(telemetry::describe(db)["integrity"], "ok");
  EXPECT_GT(rows(db, "SELECT COUNT(*) FROM AxisState"), 1000);
}

TEST(RecordingDuty, RotationPutsEveryRowInExactlyOneFileAndRetentionKeepsItsLimit) {
  Stack st(203, "duty-rotation");
  const fs::path all = st.dir() / "all", kept = st.dir() / "kept";
  fs::create_directories(all);
  fs::create_directories(kept);
  const auto sc = scenario(st, 20.0);
  // Two recorders on the run: one rotating only (every file kept), one rotating with retention
  // (at most 1 MiB of rotated files of 0.25 MiB each); each receive thread at SCHED_FIFO 70, as
  // deployed.
  const pid_t rec_all =
      st.start("lmt-telemetry", {"--mode", "lockstep", "--dir", all.string(), "--rotate-mb", "0.25", "--rt-recv"},
               "rec-all");
  const pid_t rec_kept = st.start("lmt-telemetry",
                                  {"--mode", "lockstep", "--dir", kept.string(), "--rotate-mb", "0.25", "--keep-gib",
                                   "0.0009765625", "--rt-recv"},  // 1/1024 GiB: 1 MiB
                                  "rec-kept");
  ASSERT_TRUE(st.wait_log("rec-all", "ready")) << st.log("rec-all");
  ASSERT_TRUE(st.wait_log("rec-kept", "ready")) << st.log("rec-kept");
  st.start("lmt-plant", {"--mode", "lockstep", "--scenario", sc.string()});
  for (const char* r : {"rec-all", "rec-kept"})
    for (const char* topic : {"AxisState: 1 writer matched", "MirrorState: 1 writer matched"})
      ASSERT_TRUE(st.wait_log(r, topic)) << st.log(r);
  for (const char* d : {"lmt-ephemeris", "lmt-axis-controller"})
    st.start(d, {"--mode", "lockstep", "--scenario", sc.string()});
  const auto run_start = std::chrono::steady_clock::now();
  // The rotating recorder held 0.3 s mid-run, as a loaded machine starves it: the plant steps on,
  // and what the recorder then cannot get back is a stated gap, never a silent one.
  std::this_thread::sleep_for(std::chrono::milliseconds(800));
  ::kill(rec_all, SIGSTOP);
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  ::kill(rec_all, SIGCONT);
  ASSERT_TRUE(st.wait_log("lmt-plant", "run complete", 120)) << st.log("lmt-plant");
  // The lockstep's own pace (states per second of this run, on this machine), on the low side:
  // the run's time includes the controllers' start, so the bound below is the stricter for it.
  const double run_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - run_start).count();
  const long n = completed_step(st);
  ASSERT_EQ(n, 20000);
  const double rate = static_cast<double>(n) / run_s;
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  EXPECT_EQ(st.stop(rec_all), 0) << st.log("rec-all");
  EXPECT_EQ(st.stop(rec_kept), 0) << st.log("rec-kept");

  // Every file a whole record; the AxisState rows in ascending, abutting seq ranges: each state
  // in exactly one file, and none missing that the record does not state. Rotation loses
  // nothing. DDS may: the lockstep plant steps on without a starved reader (a recorder's receive
  // thread that gets no CPU on a loaded machine overflows its socket buffer, and a sample older
  // than the writer's 1000 kept is lost). Such a loss is a row of _gaps, in whichever file was
  // open when the next state arrived, and it is counted here, never taken for a rotation's.
  const auto files = telemetry::record_files({}, all);
  ASSERT_GE(files.size(), 5u);
  std::map<std::int64_t, std::int64_t> gaps;  // after_seq -> missing, over every file
  for (const auto& f : files) {
    const auto n_gaps = rows(f.path, "SELECT COUNT(*) FROM _gaps WHERE topic = 'AxisState'");
    for (std::int64_t i = 0; i < n_gaps; ++i) {
      const std::string row = " FROM _gaps WHERE topic = 'AxisState' ORDER BY after_seq LIMIT 1 OFFSET " + std::to_string(i);
      const auto after = rows(f.path, "SELECT after_seq" + row);
      EXPECT_EQ(rows(f.path, "SELECT next_seq - after_seq - 1" + row), rows(f.path, "SELECT missing" + row)) << f.path;
      EXPECT_TRUE(gaps.emplace(after, rows(f.path, "SELECT missing" + row)).second) << "gap after " << after << " twice";
    }
  }
  const auto stated = [&](std::int64_t from, std::int64_t to) {  // missing of the gaps with after_seq in [from, to)
    std::int64_t m = 0;
    for (auto it = gaps.lower_bound(from); it != gaps.end() && it->first < to; ++it) m += it->second;
    return m;
  };
  std::int64_t next = 0, total = 0;
  for (const auto& f : files) {
    EXPECT_FALSE(f.in_use) << f.path;  // closed cleanly: no -wal left
    EXPECT_EQ(telemetry::describe(f.path)["integrity"], "ok") << f.path;
    const auto n_rows = rows(f.path, "SELECT COUNT(*) FROM AxisState");
    if (n_rows == 0) continue;
    const auto lo = rows(f.path, "SELECT MIN(seq) FROM AxisState"), hi = rows(f.path, "SELECT MAX(seq) FROM AxisState");
    EXPECT_EQ(lo - next, stated(next - 1, next)) << f.path << ": states " << next << ".." << lo - 1 << " missing";
    EXPECT_EQ(hi - lo + 1, n_rows + stated(lo, hi)) << f.path;
    EXPECT_EQ(rows(f.path, "SELECT COUNT(DISTINCT seq) FROM AxisState"), n_rows) << f.path;
    next = hi + 1;
    total += n_rows;
  }
  const std::int64_t lost = stated(-1, n + 1);
  EXPECT_EQ(total + lost, n + 1);
  EXPECT_EQ(next, n + 1);
  // What a recorder held 0.3 s can lose at most, if it keeps up once it runs again: the states
  // written while it was held (0.5 s with the signals' latency), at the run's pace. More means
  // it never caught up. (The pace depends on the machine: the fixed tenth of the run this bound
  // replaces, 2000 states, failed on a faster one, 1.9 to 2.3 k lost of the 0.3 s's states.)
  const double held_bound = rate * 0.5;
  EXPECT_LT(static_cast<double>(lost), held_bound)
      << "more than the states written while it was held (" << rate << " states/s): the recorder did not keep up";
  EXPECT_LT(lost, (n + 1) / 2) << "half the run lost";
  std::printf("%lld states lost to DDS (a starved reader; stated in _gaps; at most %.0f, half a second at %.0f "
              "states/s), %zu gaps\n", static_cast<long long>(lost), held_bound, rate,
              gaps.size());

  // Retention: the rotated files left hold at most 1 MiB; the oldest went, the newest stayed.
  const auto left = telemetry::record_files({}, kept);
  ASSERT_GE(left.size(), 2u);
  std::uint64_t rotated = 0;
  for (std::size_t i = 0; i + 1 < left.size(); ++i) rotated += left[i].bytes;
  EXPECT_LE(rotated, 1024u * 1024u);
  EXPECT_LT(left.size(), files.size());
  EXPECT_NE(st.log("rec-kept").find("retention (at most 1048576 bytes of rotated files): deleted"), std::string::npos);
  EXPECT_EQ(rows(left.back().path, "SELECT MAX(seq) FROM AxisState") >= 0 ? 1 : 0, 1);
  // The newest files hold the run's end (the last state), consecutive down to what was kept.
  std::int64_t max_seq = -1;
  for (const auto& f : left) max_seq = std::max(max_seq, rows(f.path, "SELECT COALESCE(MAX(seq), -1) FROM AxisState"));
  EXPECT_EQ(max_seq, n);
  std::printf("rotation at 0.25 MiB: %zu files, %lld AxisState rows = states 0..%ld; with --keep-gib 1/1024: "
              "%zu files left, %llu bytes of rotated files\n",
              files.size(), static_cast<long long>(total), n, left.size(), static_cast<unsigned long long>(rotated));
}
