// A fleet: two mounts on one DDS domain (loopback only), each with its own plant, ephemeris and
// axis controller, keyed by mount_id, and one lmt-telemetry recording both. Domains 81-82.
//  * lockstep: each mount reproduces lmt-sim under its own law, bit for bit, side by side; the one
//    record holds each mount's every step; lmt-report --mount-id reports either from it;
//  * realtime: two stars at once (the second mount at another site, from its own config), a command to one never moves the other, an estop and a watchdog fault on one
//    leave the other tracking, each mount's record complete.
// Every process is killed by pid at the end.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <fstream>
#include <thread>

#include "fleet_support.hpp"

using namespace lmt;
using namespace lmt::testing;

namespace {

const std::vector<std::string> kMounts = {"lmt1", "lmt2"};

/// Runs one of the project's executables to completion; stdout and stderr together.
CommandResult run(Stack& st, const std::string& program, const std::string& args) {
  const fs::path log = st.dir() / (program + ".run.log");
  const int rc = std::system((bin(program).string() + " " + args + " > " + log.string() + " 2>&1").c_str());
  return {WIFEXITED(rc) ? WEXITSTATUS(rc) : -1, read_file(log), ""};
}

/// The largest |a - b| / max(1, |b|) over the numbers b holds (objects and arrays walked).
double max_relative_difference(const Json& a, const Json& b) {
  if (a.is_number() && b.is_number())
    return std::abs(a.get<double>() - b.get<double>()) / std::max(1.0, std::abs(b.get<double>()));
  double d = 0;
  if (b.is_object()) {
    for (const auto& [k, v] : b.items()) d = std::max(d, a.contains(k) ? max_relative_difference(a[k], v) : INFINITY);
  } else if (b.is_array()) {
    if (!a.is_array() || a.size() != b.size()) return INFINITY;
    for (std::size_t i = 0; i < b.size(); ++i) d = std::max(d, max_relative_difference(a[i], b[i]));
  }
  return d;
}

/// The step the plant says its lockstep run ended at ("run complete at step N").
long completed_step(const std::string& log) {
  const std::string key = "run complete at step ";
  const auto p = log.find(key);
  return p == std::string::npos ? -1 : std::stol(log.substr(p + key.size()));
}

}  // namespace

TEST(Fleet, TwoLockstepMountsEachReproduceLmtSimAndOneRecordReportsEither) {
  Stack st(81, "fleet-lockstep");
  const std::map<std::string, std::string> law = {{"lmt1", "idc"}, {"lmt2", "nbc-stsm"}};
  std::map<std::string, fs::path> scf;
  std::map<std::string, Json> sc;
  for (const auto& m : kMounts) {
    scf[m] = st.dir() / (m + ".json");
    sc[m] = lockstep_scenario(scf[m], law.at(m), 8.0);
  }
  const fs::path db = st.dir() / "fleet.db";
  const pid_t rec = st.start("lmt-telemetry", {"--mode", "lockstep", "--scenario", scf["lmt2"].string(), "--db", db.string()});
  ASSERT_TRUE(st.wait_log("lmt-telemetry", "ready")) << st.log("lmt-telemetry");
  // The plants first; the rest once the recorder hears both (a lockstep plant publishes nothing
  // before its controller answers, so the recorder holds every state).
  for (const auto& m : kMounts)
    st.start("lmt-plant", {"--mode", "lockstep", "--mount-id", m, "--scenario", scf[m].string()}, label("lmt-plant", m));
  ASSERT_TRUE(st.wait_log("lmt-telemetry", "AxisState: 2 writers matched")) << st.log("lmt-telemetry");
  ASSERT_TRUE(st.wait_log("lmt-telemetry", "MirrorState: 2 writers matched")) << st.log("lmt-telemetry");
  Observer o1(st.domain(), "lmt1"), o2(st.domain(), "lmt2");
  for (const auto& m : kMounts)
    for (const char* d : {"lmt-ephemeris", "lmt-axis-controller"})
      st.start(d, {"--mode", "lockstep", "--mount-id", m, "--scenario", scf[m].string()}, label(d, m));
  for (const auto& m : kMounts)
    ASSERT_TRUE(st.wait_log(label("lmt-plant", m), "run complete", 180))
        << m << ":\n" << st.log(label("lmt-plant", m)) << st.log(label("lmt-axis-controller", m));
  std::this_thread::sleep_for(std::chrono::milliseconds(500));  // the last samples in flight
  EXPECT_EQ(st.stop(rec), 0) << st.log("lmt-telemetry");

  // Side by side on one domain, each loop is its own: the batch run of its own law, to the bit.
  for (const auto& m : kMounts) {
    const auto batch = batch_run(sc[m], law.at(m));
    const auto d = (m == "lmt1" ? o1 : o2).last();
    const double dq = (d.q - batch.final_state.q).cwiseAbs().maxCoeff();
    const double dqd = (d.qd - batch.final_state.qd).cwiseAbs().maxCoeff();
    std::printf("%s (%s): stack vs lmt-sim after %llu steps: |dq| = %.3e rad, |dqd| = %.3e rad/s\n", m.c_str(),
                law.at(m).c_str(), static_cast<unsigned long long>(d.seq), dq, dqd);
    EXPECT_EQ(d.seq, 8000u) << m;
    EXPECT_LE(dq, 1e-9) << m;
    EXPECT_LE(dqd, 1e-9) << m;
  }
  // The two laws end apart: the comparison above could tell the mounts apart.
  EXPECT_GT((o1.last().q - o2.last().q).cwiseAbs().maxCoeff(), 1e-12);

  // One record, each mount's every step.
  for (const auto& m : kMounts) {
    const long n = completed_step(st.log(label("lmt-plant", m)));
    const StreamRecord r = axis_record(db, m);
    std::printf("record of %s: %s\n", m.c_str(), describe(r).c_str());
    EXPECT_TRUE(r.complete()) << m << ": " << describe(r);
    EXPECT_EQ(r.min_seq, 0) << m;
    EXPECT_EQ(r.max_seq, n) << m;
  }

  // lmt-report: the record holds two mounts, so it asks which; each one's report is lmt-sim's.
  CommandResult r = run(st, "lmt-report", "--db " + db.string() + " --out " + (st.dir() / "rep").string());
  EXPECT_EQ(r.status, 2) << r.out;
  EXPECT_NE(r.out.find("holds several mounts ('lmt1', 'lmt2'): choose one with --mount-id"), std::string::npos) << r.out;
  r = run(st, "lmt-report", "--db " + db.string() + " --mount-id lmt3 --out " + (st.dir() / "rep").string());
  EXPECT_EQ(r.status, 2) << r.out;
  EXPECT_NE(r.out.find("--mount-id: no AxisState of mount 'lmt3'"), std::string::npos) << r.out;
  for (const auto& m : kMounts) {
    const fs::path rep = st.dir() / ("rep-" + m), sim = st.dir() / ("sim-" + m);
    r = run(st, "lmt-report",
            "--db " + db.string() + " --mount-id " + m + " --scenario " + scf[m].string() + " --out " + rep.string());
    ASSERT_EQ(r.status, 0) << r.out;
    r = run(st, "lmt-sim", "--scenario " + scf[m].string() + " --out " + sim.string() + " --csv-every 0 --threads 1");
    ASSERT_EQ(r.status, 0) << r.out;
    const Json summary = load_json_file(sim / "summary.json")["controllers"][law.at(m)];
    const Json metrics = load_json_file(rep / "metrics.json");
    const double d = std::max(max_relative_difference(metrics["axes"], summary["axes"]),
                              max_relative_difference(metrics["final_error_arcsec"], summary["final_error_arcsec"]));
    std::printf("lmt-report --mount-id %s: q1 RMS %.6e deg (lmt-sim %.6e); largest relative |report - lmt-sim| %g\n",
                m.c_str(), metrics["axes"]["q1"]["rms_error_deg"].get<double>(),
                summary["axes"]["q1"]["rms_error_deg"].get<double>(), d);
    EXPECT_LE(d, 1e-9) << m;
    EXPECT_NE(read_file(rep / "report.md").find("| mount | " + m + " |"), std::string::npos) << m;
  }
}

TEST(Fleet, TwoRealtimeMountsTrackTwoStarsAndACommandEstopOrFaultOnOneLeavesTheOther) {
  Stack st(82, "fleet-realtime");
  // lmt2 stands 3 deg east and 2 deg north of lmt1: its own config directory.
  const fs::path cfg2 = copy_deploy_config(st.dir() / "config-lmt2");
  Json site = load_json_file(cfg2 / "site.json");
  site["name"] = "lmt2's site";
  site["longitude_deg"] = site["longitude_deg"].get<double>() + 3.0;
  site["latitude_deg"] = site["latitude_deg"].get<double>() + 2.0;
  std::ofstream(cfg2 / "site.json") << site.dump(2);
  const config::Environment env2 = config::Environment::load(cfg2, default_deploy_dir());

  const auto up1 = stars_up_now(env().site), up2 = stars_up_now(env2.site);
  std::string star1, star2;
  for (const auto& a : up1)
    for (const auto& b : up2)
      if (star1.empty() && a != b) star1 = a, star2 = b;
  ASSERT_FALSE(star1.empty()) << "no two catalogue stars between 35 and 70 deg at the two sites now";

  const fs::path db = st.dir() / "fleet.db";
  const pid_t rec = st.start("lmt-telemetry", {"--mode", "realtime", "--db", db.string()});
  ASSERT_TRUE(st.wait_log("lmt-telemetry", "ready")) << st.log("lmt-telemetry");
  std::map<std::string, pid_t> controller;
  for (const auto& m : kMounts) {
    std::vector<std::string> args = {"--mode", "realtime", "--mount-id", m};
    if (m == "lmt2") args.insert(args.end(), {"--config-dir", cfg2.string()});
    for (const char* d : {"lmt-plant", "lmt-ephemeris", "lmt-axis-controller"}) {
      const pid_t pid = st.start(d, args, label(d, m));
      if (std::string(d) == "lmt-axis-controller") controller[m] = pid;
    }
  }
  for (const auto& m : kMounts)
    for (const char* d : {"lmt-plant", "lmt-ephemeris", "lmt-axis-controller"})
      ASSERT_TRUE(st.wait_log(label(d, m), "ready")) << label(d, m) << ":\n" << st.log(label(d, m));
  Observer o1(st.domain(), "lmt1"), o2(st.domain(), "lmt2");
  const auto ctl = [&](const std::string& m, std::vector<std::string> args) {
    args.insert(args.begin(), {"--mount-id", m});
    return st.lmtctl(args);
  };

  // 1. Two stars at once.
  CommandResult r = ctl("lmt1", {"--timeout", "30", "track", "--star", star1});
  ASSERT_EQ(r.status, 0) << r.out << r.err;
  r = ctl("lmt2", {"--timeout", "30", "track", "--star", star2});
  ASSERT_EQ(r.status, 0) << r.out << r.err;
  for (const auto& m : kMounts) {
    r = ctl(m, {"--timeout", "90", "wait", "on-target"});
    ASSERT_EQ(r.status, 0) << m << ": " << r.out << r.err << st.log(label("lmt-axis-controller", m));
  }
  ASSERT_TRUE(o1.wait([&](const Observer::Last& l) { return l.on_target && l.target == star1; }, 5)) << o1.last().target;
  ASSERT_TRUE(o2.wait([&](const Observer::Last& l) { return l.on_target && l.target == star2; }, 5)) << o2.last().target;

  // lmt2 follows the star as seen from its own site: its reference is ERFA's place there.
  {
    const auto l = o2.last();
    const astro::Star& star = env().catalogue.find(star2);
    const auto here = astro::ErfaObserver::observe_direct(star, env2.site, l.status_t_ns);
    const auto there = astro::ErfaObserver::observe_direct(star, env().site, l.status_t_ns);
    const auto arcsec = [](double a, double b) {
      return std::abs(std::remainder(a - b, 2 * std::numbers::pi)) / kRad * 3600;
    };
    const double d_here = std::max(arcsec(l.ref[0], here.az_rad), arcsec(l.ref[1], here.alt_rad));
    const double d_there = std::max(arcsec(l.ref[0], there.az_rad), arcsec(l.ref[1], there.alt_rad));
    std::printf("lmt2's reference for %s: %.4f\" from its own site's place, %.0f\" from lmt1's site's\n", star2.c_str(),
                d_here, d_there);
    EXPECT_LT(d_here, 1.0);
    EXPECT_GT(d_there, 3600.0);
  }

  // lmtctl status --all: one row per mount, JSON with --json.
  r = st.lmtctl({"--json", "status", "--all"});
  ASSERT_EQ(r.status, 0) << r.out << r.err;
  const Json all = Json::parse(r.out);
  ASSERT_EQ(all["count"], 2) << r.out;
  EXPECT_EQ(all["mounts"][0]["mount_id"], "lmt1");
  EXPECT_EQ(all["mounts"][0]["target"], star1);
  EXPECT_EQ(all["mounts"][1]["mount_id"], "lmt2");
  EXPECT_EQ(all["mounts"][1]["target"], star2);
  for (const auto& m : all["mounts"]) EXPECT_EQ(m["mode"], "TRACKING") << m.dump();
  r = st.lmtctl({"status", "--all"});
  ASSERT_EQ(r.status, 0) << r.out << r.err;
  EXPECT_EQ(std::count(r.out.begin(), r.out.end(), '\n'), 3) << r.out;
  std::printf("lmtctl status --all:\n%s", r.out.c_str());

  // 2. A command to one never moves the other: lmt1 slews 20 deg away while lmt2 tracks.
  o2.take_max_err();
  const auto q1_before = o1.last().q;
  const double az = std::fmod(q1_before[0] / kRad + 20.0 + 360.0, 360.0);
  r = ctl("lmt1", {"--timeout", "60", "slew", "--az", std::to_string(az), "--alt", "45"});
  ASSERT_EQ(r.status, 0) << r.out << r.err;
  EXPECT_GT((o1.last().q - q1_before).cwiseAbs().maxCoeff(), 10 * kRad);
  // A command to a mount nobody owns is answered by nobody, and moves neither.
  r = ctl("lmt3", {"--timeout", "2", "stop"});
  EXPECT_EQ(r.status, 3) << r.out << r.err;
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  const double err_slew = o2.take_max_err();
  auto l2 = o2.last();
  std::printf("lmt2 while lmt1 slewed 20 deg: largest |error| %.4f\"\n", err_slew);
  EXPECT_EQ(l2.mode, "TRACKING");
  EXPECT_EQ(l2.target, star2);
  EXPECT_LT(err_slew, 1.0);
  EXPECT_EQ(o1.last().mode, "HOLDING");

  // 3. An emergency stop on lmt1: braked and latched there; lmt2 tracks on.
  r = ctl("lmt1", {"estop"});
  ASSERT_EQ(r.status, 0) << r.out << r.err;
  ASSERT_TRUE(o1.wait([](const Observer::Last& l) { return l.estop && l.braked; }, 5));
  std::this_thread::sleep_for(std::chrono::seconds(1));
  const double err_estop = o2.take_max_err();
  l2 = o2.last();
  std::printf("lmt2 through lmt1's estop: largest |error| %.4f\"\n", err_estop);
  EXPECT_EQ(l2.mode, "TRACKING");
  EXPECT_TRUE(l2.on_target);
  EXPECT_FALSE(l2.braked);
  EXPECT_LT(err_estop, 1.0);

  // 4. A fault: lmt1's controller killed, lmt1's plant brakes on its watchdog; lmt2 tracks on.
  r = ctl("lmt1", {"reset"});
  ASSERT_EQ(r.status, 0) << r.out << r.err;
  // lmt2's own watchdog trips before this point (its controller stalled by the machine, not by
  // lmt1) are reported, not counted: the property is that lmt1's fault trips nothing on lmt2.
  const std::size_t o2_watchdogs_before = o2.event_count("watchdog");
  const std::size_t o2_estops_before = o2.event_count("estop");
  if (o2_watchdogs_before > 0)
    std::printf("note: lmt2's own watchdog tripped %zu time(s) before lmt1's fault (a stall of this machine):\n%s",
                o2_watchdogs_before, o2.event_text().c_str());
  st.kill9(controller["lmt1"]);
  ASSERT_TRUE(o1.wait([](const Observer::Last& l) { return l.fault && l.braked; }, 5));
  ASSERT_TRUE(o1.wait_event("watchdog", 5)) << o1.event_text();
  std::this_thread::sleep_for(std::chrono::seconds(1));
  const double err_fault = o2.take_max_err();
  l2 = o2.last();
  std::printf("lmt2 through lmt1's watchdog fault: largest |error| %.4f\"\n", err_fault);
  EXPECT_EQ(l2.mode, "TRACKING");
  EXPECT_FALSE(l2.fault);
  EXPECT_LT(err_fault, 1.0);
  EXPECT_EQ(o2.event_count("watchdog"), o2_watchdogs_before) << o2.event_text();
  EXPECT_EQ(o2.event_count("estop"), o2_estops_before) << o2.event_text();

  // 5. One record, each mount's stream complete from its first recorded state to its last.
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  EXPECT_EQ(st.stop(rec), 0) << st.log("lmt-telemetry");
  for (const auto& m : kMounts) {
    const StreamRecord sr = axis_record(db, m);
    std::printf("record of %s (realtime): %s\n", m.c_str(), describe(sr).c_str());
    EXPECT_TRUE(sr.complete()) << m << ": " << describe(sr);
    EXPECT_GT(sr.rows, 10000) << m;
  }
  // Each plant reports its own controller lost, never another mount's (liveliness per mount).
  EXPECT_GT(query_int(db, "SELECT COUNT(*) FROM Event WHERE mount_id = 'lmt1' AND code = 'watchdog'"), 0);
  EXPECT_GT(query_int(db, "SELECT COUNT(*) FROM Event WHERE mount_id = 'lmt1' AND code = 'controller_lost'"), 0);
  EXPECT_EQ(query_int(db, "SELECT COUNT(*) FROM Event WHERE mount_id = 'lmt2' AND code IN ('controller_lost', "
                          "'plant_lost', 'estop', 'estop_latched')"),
            0);
}
