// The stack across three hosts, as network namespaces made by tests/integration/netns/topology.sh:
// drive (lmt-plant), control (axis controller, ephemeris, mirror controller), ops (lmt-telemetry,
// lmtctl, and this test's observer), on one switch, each host with its own generated Cyclone
// config (its eth0, the three peers, no multicast). Nothing leaves those namespaces. Faults are
// made on the links: nftables loss (numgen random), a tc tbf shaper, an nftables partition.
// The namespaces and every process are removed when a test ends, also when it fails; a run killed
// outright is cleaned by the next one (topology.sh gc). Without root/netns the tests fail and say why.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <sched.h>
#include <unistd.h>

#include <cmath>
#include <cstring>
#include <functional>
#include <memory>
#include <thread>

#include "../fleet_support.hpp"
#include "../host_stall_probe.hpp"

using namespace lmt;
using namespace lmt::testing;

namespace {

constexpr int kDomain = 7;  // inside the namespaces: no other test sees it
const std::string kMount = "lmt1";

/// tests/integration/netns/topology.sh, run to completion; its output.
CommandResult topology(const std::vector<std::string>& args) {
  std::string cmd = std::string(LMT_NETNS_DIR) + "/topology.sh";
  for (const auto& a : args) cmd += " '" + a + "'";
  const fs::path out = fs::temp_directory_path() / ("lmtn-topology-" + std::to_string(::getpid()) + ".out");
  const int rc = std::system((cmd + " > " + out.string() + " 2>&1").c_str());
  CommandResult r{WIFEXITED(rc) ? WEXITSTATUS(rc) : -1, read_file(out), ""};
  fs::remove(out);
  return r;
}

/// The three namespaces of one test (named after this process), removed by the destructor. Make
/// it before the Stack: the daemons are stopped before their namespaces go.
class Topology {
 public:
  Topology()
      : name_("lmtn" + std::to_string(::getpid())),
        dir_(fs::temp_directory_path() / ("lmt-netns-" + std::to_string(::getpid()))) {
    topology({"gc"});  // what a run killed outright left behind
    const CommandResult up = topology({"up", name_, dir_.string()});
    ok_ = up.status == 0;
    message_ = up.out;
  }
  ~Topology() {
    if (ok_) topology({"down", name_});
    fs::remove_all(dir_);
  }
  Topology(const Topology&) = delete;
  Topology& operator=(const Topology&) = delete;

  bool ok() const { return ok_; }
  const std::string& message() const { return message_; }
  /// The prefix that runs a program on `host` (exec in place: the pid is the program's).
  std::vector<std::string> on(const std::string& host) const {
    return {std::string(LMT_NETNS_DIR) + "/topology.sh", "exec", name_, host, dir_.string()};
  }
  /// A fault on a host's link (topology.sh loss / partition / shape); true when applied.
  bool fault(const std::vector<std::string>& args) const {
    std::vector<std::string> a = {args[0], name_};
    a.insert(a.end(), args.begin() + 1, args.end());
    const CommandResult r = topology(a);
    if (r.status != 0) ADD_FAILURE() << "topology.sh " << args[0] << ": " << r.out;
    return r.status == 0;
  }
  /// tx + rx bytes of the host's eth0 so far.
  /// HOST's eth0: bytes sent and received.
  std::pair<std::uint64_t, std::uint64_t> bytes_each(const std::string& host) const {
    const CommandResult r = topology({"stats", name_, host});
    unsigned long long tx = 0, rx = 0;
    std::sscanf(r.out.c_str(), "%llu %llu", &tx, &rx);
    return {tx, rx};
  }
  std::uint64_t bytes(const std::string& host) const {
    const auto [tx, rx] = bytes_each(host);
    return tx + rx;
  }
  /// Runs `f` on a thread inside `host`'s network namespace, with that host's Cyclone config: a
  /// DDS participant made there (with the threads it starts) lives on that host.
  void inside(const std::string& host, const std::function<void()>& f) const {
    ::setenv("CYCLONEDDS_URI", ("file://" + (dir_ / ("cyclone-" + host + ".xml")).string()).c_str(), 1);
    std::string error;
    std::thread t([&] {
      const std::string path = "/var/run/netns/" + name_ + "-" + host;
      const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
      if (fd < 0 || ::setns(fd, CLONE_NEWNET) != 0) {
        error = "cannot enter " + path + ": " + std::strerror(errno);
      } else {
        f();
      }
      if (fd >= 0) ::close(fd);
    });
    t.join();
    if (!error.empty()) ADD_FAILURE() << error;
  }
  CommandResult lmtctl(Stack& st, const std::vector<std::string>& args) const {
    std::string cmd;
    for (const auto& p : on("ops")) cmd += "'" + p + "' ";
    cmd += bin("lmtctl").string() + " --domain " + std::to_string(kDomain);
    for (const auto& a : args) cmd += " '" + a + "'";
    const fs::path out = st.dir() / "lmtctl.out", err = st.dir() / "lmtctl.err";
    const int rc = std::system((cmd + " > " + out.string() + " 2> " + err.string()).c_str());
    return {WIFEXITED(rc) ? WEXITSTATUS(rc) : -1, read_file(out), read_file(err)};
  }

 private:
  std::string name_;
  fs::path dir_;
  bool ok_ = false;
  std::string message_;
};

#define ASSERT_TOPOLOGY(topo) ASSERT_TRUE(topo.ok()) << "the three-host topology could not be made: " << topo.message()

/// An observer of the mount's samples, on the ops host.
std::unique_ptr<Observer> observer_on_ops(const Topology& topo) {
  std::unique_ptr<Observer> o;
  topo.inside("ops", [&] { o = std::make_unique<Observer>(kDomain, kMount); });
  return o;
}

}  // namespace

TEST(Netns, LockstepAcrossThreeHostsReproducesLmtSimAndTheRecordOnOpsHoldsEveryStep) {
  Topology topo;
  Stack st(kDomain, "netns-lockstep");
  ASSERT_TOPOLOGY(topo);
  const fs::path scf = st.dir() / "scenario.json";
  const Json sc = lockstep_scenario(scf, "tida-pbc", 5.0);
  const fs::path db = st.dir() / "ops.db";
  const auto lock = [&](std::vector<std::string> extra) {
    std::vector<std::string> a = {"--mode", "lockstep", "--scenario", scf.string()};
    a.insert(a.end(), extra.begin(), extra.end());
    return a;
  };
  const pid_t rec = st.start("lmt-telemetry", lock({"--db", db.string()}), "", topo.on("ops"));
  ASSERT_TRUE(st.wait_log("lmt-telemetry", "ready")) << st.log("lmt-telemetry");
  auto obs = observer_on_ops(topo);
  st.start("lmt-plant", lock({}), "", topo.on("drive"));
  ASSERT_TRUE(st.wait_log("lmt-telemetry", "AxisState: 1 writer matched")) << st.log("lmt-telemetry");
  ASSERT_TRUE(st.wait_log("lmt-telemetry", "MirrorState: 1 writer matched")) << st.log("lmt-telemetry");
  const auto t0 = std::chrono::steady_clock::now();
  for (const char* d : {"lmt-ephemeris", "lmt-axis-controller"}) st.start(d, lock({}), "", topo.on("control"));
  ASSERT_TRUE(st.wait_log("lmt-plant", "run complete", 120)) << st.log("lmt-plant") << st.log("lmt-axis-controller");
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  EXPECT_EQ(st.stop(rec), 0) << st.log("lmt-telemetry");

  const auto batch = batch_run(sc, "tida-pbc");
  const auto d = obs->last();
  const double dq = (d.q - batch.final_state.q).cwiseAbs().maxCoeff();
  const double dqd = (d.qd - batch.final_state.qd).cwiseAbs().maxCoeff();
  std::printf("lockstep across hosts: %llu steps in %.2f s (%.0f steps/s, including discovery); |dq| = %.3e rad, "
              "|dqd| = %.3e rad/s against lmt-sim\n",
              static_cast<unsigned long long>(d.seq), wall, static_cast<double>(d.seq) / wall, dq, dqd);
  EXPECT_EQ(d.seq, 5000u);
  EXPECT_LE(dq, 1e-9);
  EXPECT_LE(dqd, 1e-9);
  const StreamRecord r = axis_record(db, kMount);
  std::printf("record on ops: %s\n", describe(r).c_str());
  EXPECT_TRUE(r.complete()) << describe(r);
  EXPECT_EQ(r.min_seq, 0);
  EXPECT_EQ(r.max_seq, 5000);
}

// The realtime stack across the three hosts, with the realtime scheduling stack.sh gives it. The
// control loop's readers are best-effort in realtime (dds::qos::loop_state_reader /
// loop_command_reader): a reliable reader held every later sample behind one dropped by the
// shaper until its repair, and the plant braked on its 50 ms watchdog (README.md here).
TEST(Netns, RealtimeAcrossHostsTracksThroughLossShapingAndAPartitionOfTheControlHost) {
  const std::string star = star_up_now();
  ASSERT_FALSE(star.empty()) << "no catalogue star between 35 and 70 deg now";
  Topology topo;
  Stack st(kDomain, "netns-realtime");
  ASSERT_TOPOLOGY(topo);
  const fs::path db = st.dir() / "ops.db";
  // The host's own stalls, measured beside the stack from its start (host_stall_probe.hpp). Its
  // self-check first: a 30 ms hold of CPU 0 at SCHED_FIFO 99 is seen there as a stall of at least
  // 25 ms (more when the host stalled the machine meanwhile).
  HostStallProbe host;
  std::this_thread::sleep_for(std::chrono::milliseconds(20));
  const TimeNs held_from = Clock::wall_now();
  ASSERT_TRUE(HostStallProbe::hold_cpu(0, 30.0)) << "no SCHED_FIFO 99 thread on cpu 0 (needs CAP_SYS_NICE)";
  std::this_thread::sleep_for(std::chrono::milliseconds(20));
  ASSERT_TRUE(host.error().empty()) << host.error();
  EXPECT_GE(host.worst_between(held_from, Clock::wall_now(), 0).late_ms, 25.0);
  const TimeNs probed_from = Clock::wall_now();
  const std::vector<std::string> rt = {"--mode", "realtime"};
  auto with = [&](std::vector<std::string> extra) {
    extra.insert(extra.begin(), rt.begin(), rt.end());
    return extra;
  };
  // The realtime scheduling deploy/stack.sh gives a realtime stack (deploy/README.md): the
  // plant's step thread at SCHED_FIFO 80 with its memory locked, every receive thread at
  // SCHED_FIFO 70 (--rt-recv), the two controllers under chrt -f 60. Namespaces do not change
  // scheduling; without these the loaded 2-core machine held a controller past the 50 ms watchdog.
  const pid_t rec = st.start("lmt-telemetry", with({"--db", db.string(), "--rt-recv"}), "", topo.on("ops"));
  ASSERT_TRUE(st.wait_log("lmt-telemetry", "ready")) << st.log("lmt-telemetry");
  auto obs = observer_on_ops(topo);
  st.start("lmt-plant", with({"--rt-priority", "80", "--mlock", "--rt-recv"}), "", topo.on("drive"));
  auto fifo = [](std::vector<std::string> prefix) {
    prefix.insert(prefix.end(), {"chrt", "-f", "60"});
    return prefix;
  };
  st.start("lmt-ephemeris", with({"--rt-recv"}), "", topo.on("control"));
  for (const char* d : {"lmt-axis-controller", "lmt-mirror-controller"})
    st.start(d, with({"--rt-recv"}), "", fifo(topo.on("control")));
  for (const char* d : {"lmt-plant", "lmt-ephemeris", "lmt-axis-controller", "lmt-mirror-controller"})
    ASSERT_TRUE(st.wait_log(d, "ready")) << d << ":\n" << st.log(d);

  CommandResult r = topo.lmtctl(st, {"--timeout", "30", "track", "--star", star});
  ASSERT_EQ(r.status, 0) << r.out << r.err;
  r = topo.lmtctl(st, {"--timeout", "90", "wait", "on-target"});
  ASSERT_EQ(r.status, 0) << r.out << r.err << st.log("lmt-axis-controller");
  std::this_thread::sleep_for(std::chrono::seconds(2));  // the acquisition's tail

  // ---- 1. loss and shaping on the drive link: each phase 10 s, the plant's 10 s latency window.
  struct Phase {
    std::string name;
    std::uint64_t steps = 0, misses = 0, overruns = 0;
    double p50 = 0, p99 = 0, max_err = 0, bytes_s = 0, lag_ms = 0;
    double busier_bytes_s = 0;  ///< the busier direction's (the plant's states out: more than its commands in)
    std::size_t brakes = 0;
    TimeNs first_brake_t = 0;  ///< the AxisState stamp of the phase's first brake
    std::string mode_end;
    bool on_target_end = false;
  };
  std::vector<Phase> phases;
  // The newest state on ops stamped at or after `wall` (sim time is UTC here), once it has come:
  // on a shaped link the stream to ops lags, and a phase is judged on the plant's steps in it,
  // not on how far ops had got. `lag_ms`: how long after `wall` it arrived.
  const auto state_at = [&](TimeNs wall, double* lag_ms) {
    obs->wait([&](const Observer::Last& l) { return l.t_ns >= wall; }, 10);
    if (lag_ms) *lag_ms = static_cast<double>(Clock::wall_now() - wall) / 1e6;
    return obs->last();
  };
  const auto run_phase = [&](const std::string& name) {
    Phase p;
    p.name = name;
    const TimeNs t0 = Clock::wall_now();
    const std::size_t brakes0 = obs->brake_events().size();
    const auto [tx0, rx0] = topo.bytes_each("drive");
    const auto a = state_at(t0, nullptr);
    obs->take_max_err();
    std::this_thread::sleep_until(std::chrono::steady_clock::now() +
                                  std::chrono::nanoseconds(t0 + 10'000'000'000 - Clock::wall_now()));
    const auto [tx1, rx1] = topo.bytes_each("drive");
    p.bytes_s = static_cast<double>((tx1 - tx0) + (rx1 - rx0)) / 10.0;
    p.busier_bytes_s = static_cast<double>(std::max(tx1 - tx0, rx1 - rx0)) / 10.0;
    const auto b = state_at(t0 + 10'000'000'000, &p.lag_ms);
    p.steps = b.seq - a.seq;
    p.overruns = b.overruns - a.overruns;
    p.misses = b.deadline_misses - a.deadline_misses;
    p.p50 = b.p50;
    p.p99 = b.p99;
    p.max_err = obs->take_max_err();
    const auto brakes = obs->brake_events();
    p.brakes = brakes.size() - brakes0;
    if (p.brakes > 0) p.first_brake_t = brakes[brakes0].second;
    p.mode_end = b.mode;
    p.on_target_end = b.on_target;
    return p;
  };
  // A phase that braked is run once more only when the host itself stalled in the 200 ms before
  // the brake, at least half the plant's 50 ms watchdog on some CPU, as the probe at SCHED_FIFO 90
  // measured: every process of the stack was held then, and no link condition is being judged.
  // At most 2 such re-runs in the test, so that with the partition's trip the controller's
  // recoveries stay within its budget (3 in 600 s). Without a working probe nothing is excused.
  int rerun_left = 2;
  const auto judged_phase = [&](const std::string& name) {
    for (;;) {
      Phase p = run_phase(name);
      if (p.brakes == 0 || rerun_left == 0 || !host.error().empty()) {
        phases.push_back(p);
        return p;
      }
      const auto stall = host.worst_between(p.first_brake_t - 200'000'000, p.first_brake_t);
      if (stall.late_ms < 25.0) {
        phases.push_back(p);
        return p;
      }
      --rerun_left;
      std::printf("phase '%s' braked %zu time(s) after the host stalled %.1f ms on cpu %d (%.0f ms before the brake): "
                  "run again once the mount is back on target\n%s",
                  name.c_str(), p.brakes, stall.late_ms, stall.cpu,
                  static_cast<double>(p.first_brake_t - stall.wall_ns) / 1e6, obs->event_text().c_str());
      EXPECT_TRUE(obs->wait(
          [&](const Observer::Last& l) { return l.on_target && l.mode == "TRACKING" && l.t_ns > p.first_brake_t; }, 20))
          << obs->event_text();
      std::this_thread::sleep_for(std::chrono::seconds(1));
    }
  };
  const Phase clean = judged_phase("clean");
  ASSERT_TRUE(topo.fault({"loss", "drive", "1"}));
  judged_phase("loss 1 %");
  ASSERT_TRUE(topo.fault({"loss", "drive", "5"}));
  judged_phase("loss 5 %");
  ASSERT_TRUE(topo.fault({"loss", "drive", "0"}));
  // The drive link shaped to 1.5x what its busier direction carried clean (tbf shapes each
  // direction; the plant's states out outweigh its commands in, so half the sum would leave the
  // states too little, and a backlog past the writers' history), with a queue of 8 packets' worth.
  const long rate_bit_s = std::lround(clean.busier_bytes_s * 8 * 1.5);
  ASSERT_TRUE(topo.fault({"shape", "drive", std::to_string(rate_bit_s) + "bit", "4kb", "8kb"}));
  judged_phase("shaped " + std::to_string(rate_bit_s / 1000) + " kbit/s");
  ASSERT_TRUE(topo.fault({"shape", "drive", "off"}));

  std::printf("%-22s %7s %8s %9s %10s %10s %12s %8s %10s %9s %12s\n", "drive link", "steps", "misses", "miss/clean",
              "p50 [us]", "p99 [us]", "max err [\"]", "brakes", "kB/s", "overruns", "ops lag [ms]");
  for (const auto& p : phases) {
    const double ratio = clean.misses > 0 ? static_cast<double>(p.misses) / static_cast<double>(clean.misses) : NAN;
    std::printf("%-22s %7llu %8llu %9.2fx %10.1f %10.1f %12.4f %8zu %10.1f %9llu %12.1f\n", p.name.c_str(),
                static_cast<unsigned long long>(p.steps), static_cast<unsigned long long>(p.misses), ratio, p.p50,
                p.p99, p.max_err, p.brakes, p.bytes_s / 1000, static_cast<unsigned long long>(p.overruns), p.lag_ms);
  }
  const auto worst = host.worst_between(probed_from, Clock::wall_now());
  std::printf("the host's worst stall (probe at SCHED_FIFO 90 on every CPU): %.1f ms on cpu %d; phases run again: %d\n",
              worst.late_ms, worst.cpu, 2 - rerun_left);
  for (const auto& p : phases) {
    SCOPED_TRACE(p.name);
    EXPECT_GE(p.steps, 9500u);  // 1 kHz on the wall clock
    EXPECT_EQ(p.brakes, 0u) << obs->event_text();
    EXPECT_EQ(p.mode_end, "TRACKING");
    EXPECT_LT(p.max_err, 1.0);  // the mount kept tracking, on target throughout
  }

  // ---- 2. a 2 s partition of the control host.
  ASSERT_TRUE(obs->wait([](const Observer::Last& l) { return l.on_target && l.mode == "TRACKING"; }, 10));
  const std::size_t brakes0 = obs->brake_events().size();
  const TimeNs cut_wall = Clock::wall_now();
  ASSERT_TRUE(topo.fault({"partition", "control", "on"}));
  std::this_thread::sleep_for(std::chrono::seconds(2));
  ASSERT_TRUE(topo.fault({"partition", "control", "off"}));
  const TimeNs heal_wall = Clock::wall_now();
  const auto healed = std::chrono::steady_clock::now();
  // The controller recovers by itself and joins the track again.
  const bool back = obs->wait(
      [&](const Observer::Last& l) { return l.on_target && l.mode == "TRACKING" && l.status_t_ns > heal_wall; }, 20);
  const double back_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - healed).count();
  EXPECT_TRUE(back) << obs->event_text() << st.log("lmt-axis-controller");
  std::printf("partition of control for %.2f s: on target and tracking again %.2f s after the heal\n",
              static_cast<double>(heal_wall - cut_wall) / 1e9, back_s);
  std::this_thread::sleep_for(std::chrono::seconds(1));  // the controller's retransmitted samples
  EXPECT_EQ(st.stop(rec), 0) << st.log("lmt-telemetry");

  // The plant (drive) braked on its watchdog within 50 ms of the last command it applied.
  const auto brakes = obs->brake_events();
  ASSERT_GT(brakes.size(), brakes0) << "the plant did not brake during the partition\n" << obs->event_text();
  const std::uint64_t brake_seq = brakes[brakes0].first;
  const std::string w = " FROM AxisState WHERE mount_id = '" + kMount + "'";
  const std::int64_t cmds = query_int(db, "SELECT commands_received" + w + " AND seq = " + std::to_string(brake_seq));
  const std::int64_t last_cmd_seq = query_int(db, "SELECT MIN(seq)" + w + " AND commands_received = " + std::to_string(cmds));
  const std::int64_t brake_t = query_int(db, "SELECT t_ns" + w + " AND seq = " + std::to_string(brake_seq));
  const std::int64_t last_cmd_t = query_int(db, "SELECT t_ns" + w + " AND seq = " + std::to_string(last_cmd_seq));
  const double brake_after_ms = static_cast<double>(brake_t - last_cmd_t) / 1e6;
  std::printf("the plant braked %.1f ms (plant time) after the last command it received (step %lld -> %llu)\n",
              brake_after_ms, static_cast<long long>(last_cmd_seq), static_cast<unsigned long long>(brake_seq));
  EXPECT_GT(last_cmd_seq, 0);
  EXPECT_LE(brake_after_ms, 52.0);  // the 50 ms watchdog, counted in whole 1 ms steps
  EXPECT_GE(brake_after_ms, 45.0);

  // Each side published its Events, and the recorder on ops holds them: the plant's (delivered
  // live) and the controller's (delivered after the heal).
  const auto events_in = [&](const std::string& source, const std::string& code) {
    return query_int(db, "SELECT COUNT(*) FROM Event WHERE mount_id = '" + kMount + "' AND source = '" + source +
                             "' AND code = '" + code + "' AND t_ns >= " + std::to_string(cut_wall - 100'000'000));
  };
  EXPECT_GT(events_in("lmt-plant", "watchdog"), 0) << obs->event_text();
  EXPECT_GT(events_in("lmt-plant", "controller_lost"), 0) << obs->event_text();
  EXPECT_GT(events_in("lmt-axis-controller", "plant_lost"), 0) << obs->event_text();
  EXPECT_GT(events_in("lmt-axis-controller", "recovered"), 0) << obs->event_text();

  // The recorder lost nothing its writers could still deliver. The plant's AxisState and
  // MirrorState (drive, not cut off) have no gap from the cut on (AxisState none in the whole run);
  // the ephemeris's TrackReference (control) arrived whole after the heal, from its writer's
  // history. The controllers' AxisCommand and MirrorCommand miss the states they never saw: one
  // gap from the last state answered before the cut, over the partition and the rejoin. (A
  // realtime controller answers only the newest state, so its command streams also skip a state
  // here and there: gaps of a few; the partition's is the one largest.)
  const StreamRecord states = axis_record(db, kMount);
  std::printf("AxisState on ops: %s\n", describe(states).c_str());
  EXPECT_TRUE(states.complete()) << describe(states);
  const std::string g = " FROM _gaps WHERE mount_id = '" + kMount + "' AND topic = ";
  const std::string from_cut = " AND t_ns >= " + std::to_string(cut_wall - 100'000'000);
  EXPECT_EQ(query_int(db, "SELECT COUNT(*)" + g + "'TrackReference'"), 0);
  EXPECT_EQ(query_int(db, "SELECT COUNT(*)" + g + "'MirrorState'" + from_cut), 0);
  std::printf("MirrorState gaps on ops over the whole run: %lld (missing %lld)\n",
              static_cast<long long>(query_int(db, "SELECT COUNT(*)" + g + "'MirrorState'")),
              static_cast<long long>(query_int(db, "SELECT COALESCE(SUM(missing), 0)" + g + "'MirrorState'")));
  const double partition_steps = static_cast<double>(heal_wall - cut_wall) / 1e6;
  for (const char* topic : {"AxisCommand", "MirrorCommand"}) {
    SCOPED_TRACE(topic);
    const std::string largest = g + "'" + topic + "'" + from_cut + " ORDER BY missing DESC LIMIT 1";
    const std::int64_t missing = query_int(db, "SELECT COALESCE(MAX(missing), 0)" + g + "'" + topic + "'" + from_cut);
    const std::int64_t first = query_int(db, "SELECT after_seq" + largest);
    const std::int64_t next = query_int(db, "SELECT next_seq" + largest);
    std::printf("%s gap on ops: %lld states unanswered (steps %lld..%lld), %.2f x the partition's %.0f steps\n", topic,
                static_cast<long long>(missing), static_cast<long long>(first), static_cast<long long>(next),
                static_cast<double>(missing) / partition_steps, partition_steps);
    EXPECT_LE(std::abs(first - last_cmd_seq), 2) << "the gap starts at the last state answered before the cut";
    EXPECT_GE(static_cast<double>(missing), 0.95 * partition_steps);
    EXPECT_LE(static_cast<double>(missing), partition_steps + 1000.0);  // + the rejoin after the heal
  }
}
