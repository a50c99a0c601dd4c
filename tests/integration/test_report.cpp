// lmt-sim --db and lmt-report as a user runs them: the report of a batch record reproduces
// lmt-sim's summary.json for the same law (the same metrics code over the same steps), with the
// disturbance window; a distributed lockstep record (lmt-telemetry, DDS domain 136) gives the same
// numbers; law switches are found and marked; the figures and report.md are written; bad input is
// rejected with a message naming the flag or file.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <thread>

#include "harness.hpp"
#include "sim/record.hpp"
#include "telemetry/database.hpp"
#include "util/config.hpp"

using namespace lmt;
namespace fs = std::filesystem;

namespace {

struct Result {
  int status;
  std::string output;
};

/// Runs one of the project's executables with `args` (a shell word list); stdout and stderr together.
Result run(const std::string& program, const std::string& args) {
  const fs::path log = fs::temp_directory_path() / ("lmt-report-test-" + std::to_string(::getpid()) + ".log");
  const std::string cmd = std::string(LMT_BIN_DIR) + "/" + program + " " + args + " > " + log.string() + " 2>&1";
  const int rc = std::system(cmd.c_str());
  std::string text = lmt::testing::read_file(log);
  fs::remove(log);
  return {WIFEXITED(rc) ? WEXITSTATUS(rc) : -1, text};
}

class TempDir {
 public:
  explicit TempDir(const std::string& name)
      : path_(fs::temp_directory_path() / ("lmt-report-" + name + "-" + std::to_string(::getpid()))) {
    fs::remove_all(path_);
    fs::create_directories(path_);
  }
  ~TempDir() {
    if (!::testing::Test::HasFailure())
      fs::remove_all(path_);
    else
      std::fprintf(stderr, "files kept in %s\n", path_.c_str());
  }
  const fs::path& path() const { return path_; }
  fs::path operator/(const std::string& s) const { return path_ / s; }

 private:
  fs::path path_;
};

Json scenario_json(const std::string& name) {
  return load_json_file(default_deploy_dir() / "scenarios" / (name + ".json"));
}

/// The scenario `name` with its duration shortened, written into `dir`.
fs::path shortened(const TempDir& dir, const std::string& name, double duration_s) {
  Json sc = scenario_json(name);
  sc["duration_s"] = duration_s;
  const fs::path f = dir / (name + ".json");
  std::ofstream(f) << sc.dump(2);
  return f;
}

/// Every number of `a` equals the one of `b` to 1e-9 (relative above 1), nulls and structure alike.
void expect_same(const Json& a, const Json& b, const std::string& where) {
  if (b.is_number() && a.is_number()) {
    const double x = a.get<double>(), y = b.get<double>();
    EXPECT_LE(std::abs(x - y), 1e-9 * std::max(1.0, std::abs(y))) << where << ": report " << x << ", lmt-sim " << y;
  } else if (b.is_object()) {
    ASSERT_TRUE(a.is_object()) << where << ": " << a.dump();
    for (const auto& [k, v] : b.items()) {
      ASSERT_TRUE(a.contains(k)) << where << "." << k << " missing in the report";
      expect_same(a[k], v, where + "." + k);
    }
    EXPECT_EQ(a.size(), b.size()) << where << ": " << a.dump() << " vs " << b.dump();
  } else if (b.is_array()) {
    ASSERT_TRUE(a.is_array() && a.size() == b.size()) << where;
    for (std::size_t i = 0; i < b.size(); ++i) expect_same(a[i], b[i], where + "[" + std::to_string(i) + "]");
  } else {
    EXPECT_EQ(a, b) << where;
  }
}

/// The largest |a - b| over the numbers both have at the same place (for the log).
double max_difference(const Json& a, const Json& b) {
  if (a.is_number() && b.is_number()) return std::abs(a.get<double>() - b.get<double>());
  double d = 0;
  if (a.is_object() && b.is_object()) {
    for (const auto& [k, v] : b.items())
      if (a.contains(k)) d = std::max(d, max_difference(a[k], v));
  } else if (a.is_array() && b.is_array() && a.size() == b.size()) {
    for (std::size_t i = 0; i < a.size(); ++i) d = std::max(d, max_difference(a[i], b[i]));
  }
  return d;
}

/// The figure is a non-empty PNG and SVG, and report.md shows it.
void expect_figure(const fs::path& out, const std::string& name, const std::string& report_md) {
  for (const char* ext : {".png", ".svg"}) {
    const fs::path f = out / (name + ext);
    ASSERT_TRUE(fs::exists(f)) << f;
    const std::string bytes = lmt::testing::read_file(f);
    EXPECT_GT(bytes.size(), 1000u) << f;
    if (std::string(ext) == ".png")
      EXPECT_EQ(bytes.substr(0, 4), "\x89PNG") << f;
    else
      EXPECT_NE(bytes.find("<svg"), std::string::npos) << f;
  }
  EXPECT_NE(report_md.find("](" + name + ".png)"), std::string::npos) << name << " not in report.md";
  EXPECT_NE(report_md.find("(" + name + ".svg)"), std::string::npos) << name << " not in report.md";
}

/// lmt-sim --db of one law, then lmt-report on the record; returns (summary entry, metrics.json).
std::pair<Json, Json> sim_and_report(const TempDir& dir, const fs::path& scenario, const std::string& law) {
  const fs::path db = dir / (law + ".db"), sim_out = dir / ("sim-" + law), rep = dir / ("report-" + law);
  const Result s = run("lmt-sim", "--scenario " + scenario.string() + " --controller " + law + " --db " + db.string() +
                                      " --out " + sim_out.string() + " --csv-every 0 --threads 1");
  EXPECT_EQ(s.status, 0) << s.output;
  const Result r = run("lmt-report", "--db " + db.string() + " --out " + rep.string());
  EXPECT_EQ(r.status, 0) << r.output;
  if (s.status != 0 || r.status != 0) return {};
  return {load_json_file(sim_out / "summary.json")["controllers"][law], load_json_file(rep / "metrics.json")};
}

const char* const kTimeFigures[] = {"fig07_q1",       "fig08_q2",        "fig09_error_q1",
                                    "fig10_error_q2", "fig11_torque_q1", "fig12_torque_q2"};

}  // namespace

TEST(Report, BatchRecordOfRegulusReproducesLmtSimsSummaryForEachLaw) {
  TempDir dir("regulus");
  const fs::path sc = shortened(dir, "regulus-2023-03-01", 60.0);
  for (const std::string law : {"tida-pbc", "idc", "nbc-stsm"}) {
    auto [summary, metrics] = sim_and_report(dir, sc, law);
    ASSERT_TRUE(metrics.is_object()) << law;
    // Every per-axis number, the final error and the empty disturbance/mirror, to 1e-9.
    for (const char* q : {"q1", "q2"}) expect_same(metrics["axes"][q], summary["axes"][q], law + ".axes." + q);
    expect_same(metrics["final_error_arcsec"], summary["final_error_arcsec"], law + ".final_error_arcsec");
    EXPECT_TRUE(metrics["disturbance"].is_null()) << law;
    EXPECT_TRUE(metrics["mirror"].is_null()) << law;
    EXPECT_EQ(metrics["wall_time_s"], summary["wall_time_s"]) << law;  // the run's, kept in _meta
    std::printf("%s, 60 s: largest |report - lmt-sim| over the per-axis metrics and the final error: %g\n", law.c_str(),
                std::max(max_difference(metrics["axes"], summary["axes"]),
                         max_difference(metrics["final_error_arcsec"], summary["final_error_arcsec"])));
    // 60 s: a steady part exists (t >= 30 s), every law settled.
    EXPECT_TRUE(metrics["axes"]["q1"]["settling_time_s"].is_number()) << law;
  }
  const fs::path rep = dir / "report-tida-pbc";
  const std::string md = lmt::testing::read_file(rep / "report.md");
  expect_figure(rep, "fig06_sky", md);
  for (const char* f : kTimeFigures) expect_figure(rep, f, md);
  EXPECT_FALSE(fs::exists(rep / "fig13_disturbance_q1.png"));  // no disturbance in this scenario
  EXPECT_NE(md.find("paper Table 2"), std::string::npos) << md;
  EXPECT_NE(md.find("| complete | yes |"), std::string::npos) << md;
  // The record has the distributed system's topics with their semantics.
  telemetry::Database db(dir / "tida-pbc.db", true);
  auto count = [&](const std::string& sql) {
    telemetry::Statement s = db.prepare(sql);
    s.step();
    return sqlite3_column_int64(s.get(), 0);
  };
  EXPECT_EQ(count("SELECT COUNT(*) FROM AxisState"), 60001);  // states 0..n
  EXPECT_EQ(count("SELECT COUNT(*) FROM AxisCommand"), 60000);
  EXPECT_EQ(count("SELECT COUNT(*) FROM TrackReference"), 602);
  EXPECT_EQ(count("SELECT COUNT(*) FROM AxisState a JOIN AxisCommand c ON c.seq + 1 = a.seq "
                  "WHERE a.tau_applied_0 = c.tau_0 AND a.tau_applied_1 = c.tau_1"),
            60000);  // tau_applied of state k + 1 is the command answering state k
  EXPECT_EQ(count("SELECT COUNT(*) FROM AxisState WHERE t_ns = 1677729600000000000 + 1000000 * seq"), 60001);
  EXPECT_GE(count("SELECT COUNT(*) FROM ControllerStatus WHERE controller = 'tida-pbc' AND mode = 2"), 600);
}

TEST(Report, DisturbanceRecordReproducesTheDeviationAndRecoveryAndDrawsTheWindow) {
  TempDir dir("disturbance");
  const fs::path sc = default_deploy_dir() / "scenarios" / "regulus-disturbance.json";
  for (const std::string law : {"nbc-stsm", "idc"}) {
    auto [summary, metrics] = sim_and_report(dir, sc, law);
    ASSERT_TRUE(metrics.is_object()) << law;
    Json a = metrics, b = summary;
    for (Json* j : {&a, &b}) {
      j->erase("wall_time_s");
      j->erase("steps_per_s");
    }
    expect_same(a, b, law);  // axes, disturbance (deviation, recovery, settled under it), final error
    ASSERT_TRUE(metrics["disturbance"].is_object()) << law;
  }
  const fs::path rep = dir / "report-nbc-stsm";
  const std::string md = lmt::testing::read_file(rep / "report.md");
  for (const char* f : kTimeFigures) expect_figure(rep, f, md);
  expect_figure(rep, "fig13_disturbance_q1", md);
  expect_figure(rep, "fig14_disturbance_q2", md);
  EXPECT_NE(md.find("recovery after it ends"), std::string::npos) << md;
}

namespace {
// Runs `law` on the scenario through the library, recording it into db as lmt-sim --db does.
sim::RunResult record_run(const fs::path& db, const Json& sc_json, const std::string& law, sim::RunOptions o) {
  const config::Scenario sc = config::Scenario::from_json(sc_json, "recorded scenario");
  const auto deploy = default_deploy_dir();
  const config::Environment env = config::Environment::load(deploy / "config", deploy);
  const auto reference = config::make_reference(sc, env);
  sim::RunRecorder rec(db, sc, sc_json, reference, "Regulus", law);
  o.observer = &rec;
  const sim::RunResult direct = sim::run_closed_loop(sc, env, reference, law, o);
  rec.finish(direct.wall_time_s);
  return direct;
}
}  // namespace

TEST(Report, LawSwitchesOfARunAreFoundCountedAndMarked) {
  // A batch run that switches idc -> nbc-stsm at 8 s and back to tida-pbc at 14 s, recorded
  // through the library (lmt-sim's command line schedules no switches).
  TempDir dir("switches");
  const Json sc_json = [] {
    Json j = scenario_json("regulus-2023-03-01");
    j["duration_s"] = 20.0;
    j["metrics"]["steady_from_s"] = 5.0;
    return j;
  }();
  const fs::path db = dir / "switches.db";
  sim::RunOptions o;
  o.switches = {{8.0, "nbc-stsm"}, {14.0, "tida-pbc"}};
  const sim::RunResult direct = record_run(db, sc_json, "idc", o);
  ASSERT_EQ(direct.switches, 2);

  // The library reads the record back into the same metrics, and finds the switches.
  const sim::Record record(db);
  ASSERT_EQ(record.switches().size(), 2u);
  EXPECT_EQ(record.switches()[0].from, "idc");
  EXPECT_EQ(record.switches()[0].to, "nbc-stsm");
  EXPECT_DOUBLE_EQ(record.track_time(record.switches()[0].t_ns), 8.0);
  EXPECT_EQ(record.switches()[1].to, "tida-pbc");
  const auto analysis = sim::analyse(record);
  EXPECT_EQ(analysis.result.switches, 2);
  EXPECT_EQ(analysis.scan.counted, 20000);
  for (std::size_t i = 0; i < 2; ++i) {
    EXPECT_EQ(analysis.result.axes[i].rms_error_deg, direct.axes[i].rms_error_deg) << i;
    EXPECT_EQ(analysis.result.axes[i].max_abs_torque_nm, direct.axes[i].max_abs_torque_nm) << i;
    EXPECT_EQ(analysis.result.axes[i].settling_time_s, direct.axes[i].settling_time_s) << i;
  }

  const Result r = run("lmt-report", "--db " + db.string() + " --out " + (dir / "rep").string());
  ASSERT_EQ(r.status, 0) << r.output;
  const std::string md = lmt::testing::read_file(dir / "rep" / "report.md");
  // At their UTC, and on the track's axis inside it (the scenario starts 2023-03-02T04:00:00Z).
  EXPECT_NE(md.find("idc → nbc-stsm at 2023-03-02T04:00:08.000Z (t = 8 s)"), std::string::npos) << md;
  EXPECT_NE(md.find("nbc-stsm → tida-pbc at 2023-03-02T04:00:14.000Z (t = 14 s)"), std::string::npos) << md;
  // Its one track in tracks.json and report.md's table: acquired from rest within the run's
  // settling, on target most of the rest; --track by target or by an instant inside it.
  const Json tracks = load_json_file(dir / "rep" / "tracks.json")["tracks"];
  ASSERT_EQ(tracks.size(), 1u) << tracks.dump();
  EXPECT_EQ(tracks[0]["target"], "Regulus");
  EXPECT_EQ(tracks[0]["start_utc"], "2023-03-02T04:00:00.000Z");
  ASSERT_TRUE(tracks[0]["acquire_s"].is_number()) << tracks.dump();
  EXPECT_LT(tracks[0]["acquire_s"].get<double>(), 10.0);
  EXPECT_GT(tracks[0]["on_target_fraction"].get<double>(), 0.5);
  EXPECT_NE(md.find("## Tracks"), std::string::npos);
  EXPECT_NE(md.find("| **measured** | 1677729600000000000 | Regulus | 2023-03-02T04:00:00.000Z |"), std::string::npos) << md;
  for (const char* spec : {"regulus", "2023-03-02T04:00:05Z"}) {
    const Result t = run("lmt-report", "--db " + db.string() + " --out " + (dir / "rep2").string() + " --track " + spec);
    EXPECT_EQ(t.status, 0) << spec << ": " << t.output;
  }
  const Result vega = run("lmt-report", "--db " + db.string() + " --out " + (dir / "rep3").string() + " --track Vega");
  EXPECT_EQ(vega.status, 2);
  EXPECT_NE(vega.output.find("--track: no track of 'Vega'"), std::string::npos) << vega.output;
  EXPECT_NE(vega.output.find("id 1677729600000000000 'Regulus' from 2023-03-02T04:00:00.0Z for 20.1 s"), std::string::npos)
      << vega.output;
  // Every time plot marks both switches: a dashed line and the new law's name.
  const std::string gp = lmt::testing::read_file(dir / "rep" / "data" / "figures.gp");
  // And has UTC on its bottom axis, tics at round instants placed at their seconds from the
  // track's start (2023-03-02T04:00:00Z), and those seconds on the top axis.
  EXPECT_NE(gp.find("'04:00:05' 5, '04:00:10' 10, '04:00:15' 15"), std::string::npos) << gp.substr(0, 3000);
  EXPECT_NE(gp.find("set xlabel 'UTC'"), std::string::npos);
  EXPECT_NE(gp.find("set x2label 't (s from the track''s start)'"), std::string::npos);
  for (const char* f : kTimeFigures) {
    const auto begin = gp.find(std::string(f) + ".png");
    ASSERT_NE(begin, std::string::npos) << f;
    const std::string body = gp.substr(begin, gp.find("unset output", begin) - begin);
    EXPECT_NE(body.find("set arrow from 8, graph 0"), std::string::npos) << f;
    EXPECT_NE(body.find("set label 'nbc-stsm' at 8,"), std::string::npos) << f;
    EXPECT_NE(body.find("set arrow from 14, graph 0"), std::string::npos) << f;
  }
}

// Each Event inside the plotted window is marked in every time figure, in its severity's colour,
// and gnuplot draws them (lmt-report fails when gnuplot does: deploy/demo.sh once did, on a
// WARNING's colour that gnuplot does not name).
TEST(Report, AnEventOfEachSeverityIsMarkedAndDrawn) {
  TempDir dir("events");
  Json sc = scenario_json("regulus-2023-03-01");
  sc["duration_s"] = 10.0;
  sc["metrics"]["steady_from_s"] = 5.0;
  const fs::path db = dir / "events.db";
  record_run(db, sc, "idc", sim::RunOptions{});
  {
    lmt::telemetry::Database d(db, false);
    const long long t0 = 1677729600000000000LL;  // the scenario's start, 2023-03-02T04:00:00Z
    const char* codes[] = {"an_info", "a_warning", "an_error"};
    for (int sev = 0; sev < 3; ++sev)
      d.exec("INSERT INTO Event (mount_id, t_ns, source, severity, code, text) VALUES ('lmt1', " +
             std::to_string(t0 + (3 + 2 * sev) * 1000000000LL) + ", 'lmt-plant', " + std::to_string(sev) + ", '" +
             codes[sev] + "', 'a test event')");
  }
  const Result r = run("lmt-report", "--db " + db.string() + " --out " + (dir / "rep").string());
  ASSERT_EQ(r.status, 0) << r.output;
  const std::string gp = lmt::testing::read_file(dir / "rep" / "data" / "figures.gp");
  for (const char* code : {"an_info", "a_warning", "an_error"})
    EXPECT_NE(gp.find(std::string("set label '") + code + "'"), std::string::npos) << code;
  for (const char* f : kTimeFigures) EXPECT_TRUE(fs::exists(dir / "rep" / (std::string(f) + ".png"))) << f;
}

TEST(Report, WithAStructuralModeTheRecordsTubeSideGivesLmtSimsOnSkyError) {
  // regulus-realistic (a 15 Hz two-mass mode: the encoder on the motor side, the optics on the
  // tube side) recorded through the library: AxisState carries q_tube, and the record's on-sky
  // error is the tube's, as lmt-sim's; the encoder's q differs from it by the mode's twist.
  TempDir dir("tube");
  const Json sc_json = [] {
    Json j = scenario_json("regulus-realistic");
    j["duration_s"] = 25.0;
    return j;
  }();
  const fs::path db = dir / "tube.db";
  const sim::RunResult direct = record_run(db, sc_json, "idc-i", {});
  const sim::Record record(db);
  double largest_twist = 0;
  const auto analysis = sim::analyse(record, [&](const sim::RecordedStep& st) {
    largest_twist = std::max(largest_twist, (st.measured.q - st.tube).cwiseAbs().maxCoeff());
  });
  EXPECT_GT(direct.on_sky.rms_arcsec, 1.0);
  EXPECT_NEAR(analysis.result.on_sky.rms_arcsec, direct.on_sky.rms_arcsec, 1e-6 * direct.on_sky.rms_arcsec);
  // The maximum, one sample, to 1e-5: lmt-sim measures against the inverse static flexure of the
  // supervisor's interpolated encoder reference, the record against the interpolated sky samples;
  // they differ by the flexure's curvature between samples (~2e-9 rad: 3.7e-4" at the maximum of
  // the load-twist-compensated run).
  EXPECT_NEAR(analysis.result.on_sky.max_arcsec, direct.on_sky.max_arcsec, 1e-5 * direct.on_sky.max_arcsec);
  EXPECT_GT(largest_twist * 206264.8, 100.0) << "the wind's twist of the mode (d / k) is hundreds of arcsec";
}

TEST(Report, DistributedLockstepRecordGivesLmtSimsMetrics) {
  // lmt-telemetry records the daemons' lockstep run of the scenario; lmt-report on that record
  // must give what lmt-sim computes in one process (lockstep reproduces the batch exactly).
  lmt::testing::Stack st(136, "report-lockstep");
  Json sc = scenario_json("regulus-2023-03-01");
  sc["duration_s"] = 10.0;
  sc["controller"] = "tida-pbc";
  sc["metrics"]["steady_from_s"] = 5.0;
  const fs::path scf = st.dir() / "scenario.json";
  std::ofstream(scf) << sc.dump(2);
  const fs::path db = st.dir() / "run.db";
  const pid_t rec = st.start("lmt-telemetry", {"--mode", "lockstep", "--scenario", scf.string(), "--db", db.string()});
  ASSERT_TRUE(st.wait_log("lmt-telemetry", "ready")) << st.log("lmt-telemetry");
  // The plant first, the rest once the recorder hears it: the lockstep plant publishes nothing
  // before its controller answers, so the recorder holds every state (see test_telemetry_stack).
  st.start("lmt-plant", {"--mode", "lockstep", "--scenario", scf.string()});
  ASSERT_TRUE(st.wait_log("lmt-telemetry", "AxisState: 1 writer matched")) << st.log("lmt-telemetry");
  st.start("lmt-ephemeris", {"--mode", "lockstep", "--scenario", scf.string()});
  const pid_t ctrl = st.start("lmt-axis-controller", {"--mode", "lockstep", "--scenario", scf.string()});
  ASSERT_TRUE(st.wait_log("lmt-plant", "run complete", 120)) << st.log("lmt-plant");
  // After the run, the controller is killed: the plant reports it lost (an Event, in the record).
  st.kill9(ctrl);
  ASSERT_TRUE(st.wait_log("lmt-plant", "event controller_lost", 5)) << st.log("lmt-plant");
  std::this_thread::sleep_for(std::chrono::milliseconds(500));  // the last samples in flight
  EXPECT_EQ(st.stop(rec), 0) << st.log("lmt-telemetry");

  const Result s = run(
      "lmt-sim", "--scenario " + scf.string() + " --out " + (st.dir() / "sim").string() + " --csv-every 0 --threads 1");
  ASSERT_EQ(s.status, 0) << s.output;
  const Result r = run("lmt-report", "--db " + db.string() + " --out " + (st.dir() / "rep").string());
  ASSERT_EQ(r.status, 0) << r.output;
  const Json summary = load_json_file(st.dir() / "sim" / "summary.json")["controllers"]["tida-pbc"];
  const Json metrics = load_json_file(st.dir() / "rep" / "metrics.json");
  for (const char* q : {"q1", "q2"}) expect_same(metrics["axes"][q], summary["axes"][q], std::string("axes.") + q);
  expect_same(metrics["final_error_arcsec"], summary["final_error_arcsec"], "final_error_arcsec");
  EXPECT_TRUE(metrics["wall_time_s"].is_null());  // a distributed record has no batch wall time
  const std::string md = lmt::testing::read_file(st.dir() / "rep" / "report.md");
  EXPECT_NE(md.find("## Events"), std::string::npos);
  EXPECT_NE(md.find("| lmt-plant | warning | controller_lost |"), std::string::npos) << md;
  std::printf(
      "lockstep record: q1 RMS %.6e deg (lmt-sim %.6e), q2 RMS %.6e deg (lmt-sim %.6e); largest |report - "
      "lmt-sim| over the per-axis metrics and the final error: %g\n",
      metrics["axes"]["q1"]["rms_error_deg"].get<double>(), summary["axes"]["q1"]["rms_error_deg"].get<double>(),
      metrics["axes"]["q2"]["rms_error_deg"].get<double>(), summary["axes"]["q2"]["rms_error_deg"].get<double>(),
      std::max(max_difference(metrics["axes"], summary["axes"]),
               max_difference(metrics["final_error_arcsec"], summary["final_error_arcsec"])));
}

TEST(Report, BadInputIsRejectedWithAMessageNamingTheFlagOrFile) {
  TempDir dir("bad");
  const fs::path sc = shortened(dir, "regulus-2023-03-01", 2.0);
  const fs::path good = dir / "good.db";
  ASSERT_EQ(run("lmt-sim", "--scenario " + sc.string() + " --controller idc --db " + good.string() + " --out " +
                               (dir / "sim").string() + " --csv-every 0")
                .status,
            0);
  const fs::path text = dir / "notes.txt";
  std::ofstream(text) << "not a database\n";
  // An SQLite file without the telemetry format, and one with _meta but no topic tables.
  const fs::path empty = dir / "empty.db", partial = dir / "partial.db";
  { telemetry::Database d(empty, false); }
  {
    telemetry::Database d(partial, false);
    d.exec("INSERT INTO _meta VALUES ('format', 'lmt-telemetry 1')");
    d.exec("CREATE TABLE AxisState (x INTEGER)");
  }
  struct Case {
    std::string program, args, needle;
    int status;
  };
  const std::string out = " --out " + (dir / "rep").string(), sim_out = " --out " + (dir / "sim").string();
  for (const Case& c : {
           Case{"lmt-report", out, "--db FILE is required", 2},
           Case{"lmt-report", "--db " + good.string(), "--out DIR is required", 2},
           Case{"lmt-report", "--db " + (dir / "missing.db").string() + out, "does not exist", 2},
           Case{"lmt-report", "--db " + text.string() + out, "is not a telemetry record", 2},
           Case{"lmt-report", "--db " + empty.string() + out, "is not a telemetry record", 2},
           Case{"lmt-report", "--db " + partial.string() + out, "table AxisCommand is missing", 2},
           Case{"lmt-report", "--db " + good.string() + " --out " + (text / "sub").string(),
                "--out " + (text / "sub").string() + ": ", 2},
           Case{"lmt-report", "--db " + good.string() + out + " --track 42", "--track: no track 42", 2},
           Case{"lmt-report", "--db " + good.string() + out + " --mount-id lmt9", "--mount-id", 2},
           Case{"lmt-report", "--db " + good.string() + out + " --scenario " + text.string(), "notes.txt", 2},
           Case{"lmt-report", "--db " + good.string() + out + " --max-points 3", "--max-points: '3'", 2},
           Case{"lmt-sim", "--scenario " + sc.string() + " --db " + (dir / "all.db").string(),
                "--db records the run of one law", 2},
           Case{"lmt-sim", "--scenario " + sc.string() + sim_out + " --controller idc --db " + good.string(),
                "--db: telemetry record " + good.string() + " already exists", 2},
           Case{"lmt-sim",
                "--scenario " + sc.string() + sim_out + " --controller idc --db " + (dir / "no/such/x.db").string(),
                "directory " + (dir / "no/such").string() + " does not exist", 1},
       }) {
    const Result r = run(c.program, c.args);
    EXPECT_EQ(r.status, c.status) << c.program << " " << c.args << "\n" << r.output;
    EXPECT_NE(r.output.find(c.needle), std::string::npos) << c.program << " " << c.args << "\n" << r.output;
  }
  EXPECT_FALSE(fs::exists(dir / "all.db"));
  EXPECT_FALSE(fs::exists(dir / "no"));
}
