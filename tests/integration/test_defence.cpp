// Faults and hostile inputs (issue 13), with real daemons: a rogue participant -- this test, built
// against idl/lmt.idl -- publishes what a faulty or hostile peer would, against a realtime
// tracking stack (lmt-plant, lmt-ephemeris, lmt-axis-controller, lmt-telemetry). One stack serves
// the cases in turn; after each the mount tracks again (or is stopped with a clear Event), and
// each refusal is one Event. At the end: no axis exceeded v_max in the telemetry record, and no
// daemon grew without bound. A reused command id (domain 2) and the Event history (domain 3)
// have tests of their own. Domains 1-3.
#include <gtest/gtest.h>
#include <signal.h>
#include <sqlite3.h>

#include <fstream>
#include <limits>
#include <regex>
#include <set>
#include <sstream>
#include <tuple>

#include "service/events.hpp"
#include "stack_support.hpp"
#include "telemetry/database.hpp"

using namespace lmt;
using namespace lmt::testing;

namespace {

const std::string kMount = "lmt1";
const std::string kRogueTarget = "rogue", kRogueFault = "watchdog: believe me";

/// Resident set size of a process, MiB.
/// Events of `code` (from `source`, if given) seen so far.
std::vector<Observer::Event> events_of(Observer& obs, const std::string& code, const std::string& source = "") {
  std::vector<Observer::Event> v;
  for (const auto& e : obs.events())
    if (e.code == code && (source.empty() || e.source == source)) v.push_back(e);
  return v;
}

/// How many distinct 32-hex-digit GUIDs a text names.
std::size_t guids_in(const std::string& text) {
  const std::regex guid("[0-9a-f]{32}");
  std::set<std::string> g;
  for (auto it = std::sregex_iterator(text.begin(), text.end(), guid); it != std::sregex_iterator(); ++it)
    g.insert(it->str());
  return g.size();
}

bool tracking_on_target(Observer& obs, double timeout_s) {
  const TimeNs after = obs.last().status_t_ns;
  return obs.wait([&](const Observer::Last& l) { return l.status_t_ns > after && l.mode == "TRACKING" && l.on_target; },
                  timeout_s);
}

/// The rogue: its own participant, writers of the streams the stack's own daemons write.
struct Rogue {
  explicit Rogue(int domain)
      : bus(domain, false),
        // In every mount's partition (a wildcard matches the mount's own: dds::qos::in_mount), as
        // a rogue that knows the deployment would be.
        states(bus.participant, bus.axis_state(), dds::qos::every_mount(dds::qos::axis_state(false))),
        refs_in(bus.participant, bus.track_reference(), dds::qos::track_reference_reader()),
        command_writer(bus.participant, bus.axis_command(), dds::qos::every_mount(dds::qos::axis_command())),
        state_writer(bus.participant, bus.axis_state(),
                     dds::qos::every_mount(dds::qos::axis_state(true))),  // as a realtime plant offers
        ref_writer(bus.participant, bus.track_reference(), dds::qos::track_reference()) {}

  /// For `seconds`: answers each newest AxisState with u_max on azimuth and clear_fault.
  void drive_plant(double seconds) {
    const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
    while (std::chrono::steady_clock::now() < end) {
      std::optional<std::uint64_t> seq;
      states.take_each([&](const lmt_AxisState& s) { seq = s.seq; });
      if (seq) {
        lmt_AxisCommand c{};
        bus::put(c.mount_id, kMount, "mount_id");
        c.t_ns = Clock::wall_now();
        c.seq = *seq;
        c.tau[0] = env().telescope.limits.u_max[0];
        c.enable = true;
        c.clear_fault = true;
        command_writer.write(c);
      }
      std::this_thread::sleep_for(std::chrono::microseconds(200));
    }
  }

  /// For `seconds` at 1 kHz: a second plant on the same mount, 10 deg away, with a watchdog
  /// fault and a fault text that says so.
  void be_a_second_plant(double seconds) {
    const long n = std::lround(seconds * 1000);
    for (long k = 0; k < n; ++k) {
      lmt_AxisState s{};
      bus::put(s.mount_id, kMount, "mount_id");
      s.t_ns = Clock::wall_now();
      s.seq = static_cast<std::uint64_t>(k);
      s.q[0] = 10 * kRad;
      s.q[1] = 20 * kRad;
      s.fault = true;
      s.fault_code = lmt_FAULT_WATCHDOG;
      bus::put(s.fault_reason, kRogueFault, "fault_reason");
      s.braked = true;
      state_writer.write(s);
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
  }

  /// The newest TrackReference sample the stack's ephemeris has written.
  std::optional<lmt_TrackReference> newest_reference() {
    std::optional<lmt_TrackReference> last;
    refs_in.take_each([&](const lmt_TrackReference& r) {
      if (!last || r.track_id > last->track_id || (r.track_id == last->track_id && r.seq > last->seq)) {
        last = r;  // bounded strings: the copy holds its own
      }
    });
    return last;
  }

  void write_reference(const lmt_TrackReference& r) {
    lmt_TrackReference w = r;
    bus::put(w.mount_id, kMount, "mount_id");
    bus::put(w.target, kRogueTarget, "target");
    ref_writer.write(w);
  }

  bus::Bus bus;
  dds::Reader<lmt_AxisState> states;
  dds::Reader<lmt_TrackReference> refs_in;
  dds::Writer<lmt_AxisCommand> command_writer;
  dds::Writer<lmt_AxisState> state_writer;
  dds::Writer<lmt_TrackReference> ref_writer;
};

/// A synthetic track streamed 10 Hz, 3 s ahead, from a thread: what a (buggy) ephemeris sends.
/// `spoil(seq, sample)` may change a sample before it goes out.
class Streamer {
 public:
  Streamer(Rogue& rogue, const Eigen::Vector2d& q0)
      : rogue_(rogue), id_(static_cast<std::uint64_t>(Clock::wall_now())), q0_(q0), thread_([this] { loop(); }) {}
  ~Streamer() {
    stop_ = true;
    thread_.join();
  }
  void spoil(std::function<void(std::uint64_t, lmt_TrackReference&)> f) {
    std::lock_guard<std::mutex> l(m_);
    spoil_ = std::move(f);
  }
  std::uint64_t next_seq() const { return next_.load(); }

 private:
  void loop() {
    while (!stop_) {
      while (static_cast<TimeNs>(id_) + static_cast<TimeNs>(next_) * 100'000'000 < Clock::wall_now() + 3 * kNsPerSecond) {
        const std::uint64_t k = next_;
        const double t = static_cast<double>(k) * 0.1;
        lmt_TrackReference r{};
        r.t_ns = static_cast<TimeNs>(id_) + static_cast<TimeNs>(k) * 100'000'000;
        r.seq = k;
        r.track_id = id_;
        const Eigen::Vector2d v(0.002 * kRad, 0.001 * kRad);
        for (int i = 0; i < 2; ++i) {
          r.q[i] = q0_[i] + v[i] * t;
          r.qd[i] = v[i];
        }
        {
          std::lock_guard<std::mutex> l(m_);
          if (spoil_) spoil_(k, r);
        }
        rogue_.write_reference(r);
        ++next_;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
  }
  Rogue& rogue_;
  std::uint64_t id_;
  Eigen::Vector2d q0_;
  std::atomic<std::uint64_t> next_{0};
  std::mutex m_;
  std::function<void(std::uint64_t, lmt_TrackReference&)> spoil_;
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

double max_recorded_speed(const std::filesystem::path& db) {
  telemetry::Database d(db, true);
  telemetry::Statement q = d.prepare("SELECT MAX(MAX(ABS(qd_0), ABS(qd_1))) FROM AxisState");
  return q.step() ? sqlite3_column_double(q.get(), 0) : -1;
}

}  // namespace

// Rogue AxisCommand, a second plant, rogue TrackReference samples; then, the stack's ephemeris
// gone, a buggy one (this test) whose implausible samples are refused one by one, and a track
// that cannot be followed; then a stall of the controller itself.
TEST(Defence, RoguePeersAndImplausibleInputsAreRefusedWithOneEventAndTheMountTracksOn) {
  const std::string star = star_up_now();
  ASSERT_FALSE(star.empty());
  const int domain = 1;
  Stack st(domain, "defence");
  Observer obs(domain);
  const auto db = st.dir() / "record.db";
  const pid_t rec = st.start("lmt-telemetry", {"--mode", "realtime", "--db", db.string()});
  const pid_t plant = st.start("lmt-plant", {"--mode", "realtime"});
  const pid_t eph = st.start("lmt-ephemeris", {"--mode", "realtime"});
  const pid_t ctrl = st.start("lmt-axis-controller", {"--mode", "realtime"});
  for (const char* d : {"lmt-telemetry", "lmt-plant", "lmt-ephemeris", "lmt-axis-controller"})
    ASSERT_TRUE(st.wait_log(d, "ready")) << d << ":\n" << st.log(d);
  Rogue rogue(domain);
  ASSERT_EQ(st.lmtctl({"--timeout", "30", "track", "--star", star}).status, 0) << st.log("lmt-ephemeris");
  ASSERT_EQ(st.lmtctl({"--timeout", "90", "wait", "on-target"}).status, 0) << st.log("lmt-axis-controller");
  const double v_max = env().telescope.limits.v_max_deg_s.maxCoeff() * kRad;
  std::map<pid_t, double> rss0;
  for (pid_t p : {rec, plant, eph, ctrl}) rss0[p] = rss_mib(p);

  // 1. AxisCommand from a second writer: 1 s of u_max answers to the newest states.
  rogue.drive_plant(1.0);
  ASSERT_TRUE(obs.wait_event("second_writer", 5)) << st.log("lmt-plant");
  auto sw = events_of(obs, "second_writer", "lmt-plant");
  ASSERT_EQ(sw.size(), 1u) << obs.event_text();
  EXPECT_NE(sw[0].text.find("AxisCommand"), std::string::npos) << sw[0].text;
  EXPECT_EQ(guids_in(sw[0].text), 2u) << sw[0].text;
  EXPECT_TRUE(tracking_on_target(obs, 5)) << obs.event_text();
  EXPECT_LT(obs.last().qd.cwiseAbs().maxCoeff(), v_max);
  std::printf("rogue AxisCommand: refused, one Event: %s\n", sw[0].text.c_str());

  // 2. A second plant on the same mount id: 1 s of states elsewhere, faulted, "watchdog:".
  const std::size_t recovered_before = events_of(obs, "recovered").size();  // the host may stall us by itself
  rogue.be_a_second_plant(1.0);
  obs.wait([&](const Observer::Last&) { return !events_of(obs, "second_writer", "lmt-axis-controller").empty(); }, 5);
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  sw = events_of(obs, "second_writer", "lmt-axis-controller");
  ASSERT_EQ(sw.size(), 1u) << obs.event_text();
  EXPECT_NE(sw[0].text.find("AxisState"), std::string::npos) << sw[0].text;
  EXPECT_EQ(guids_in(sw[0].text), 2u) << sw[0].text;
  EXPECT_TRUE(events_of(obs, "plant_restarted").empty()) << obs.event_text();
  EXPECT_EQ(events_of(obs, "recovered").size(), recovered_before) << obs.event_text();  // its fault not believed
  EXPECT_TRUE(tracking_on_target(obs, 5)) << obs.event_text();
  std::printf("second plant: not believed, one Event: %s\n", sw[0].text.c_str());

  // 3. TrackReference from a second writer: a spike in the current track, a far seq, a huge id.
  const auto r = rogue.newest_reference();
  ASSERT_TRUE(r);
  lmt_TrackReference bad = *r;
  bad.seq = r->seq + 1;
  bad.t_ns = r->t_ns + 100'000'000;
  bad.q[0] += 3 * kRad;
  rogue.write_reference(bad);
  bad.seq = r->seq + 100000;
  bad.t_ns = r->t_ns + 100000LL * 100'000'000;
  rogue.write_reference(bad);
  bad = *r;
  bad.track_id = std::numeric_limits<std::uint64_t>::max();
  rogue.write_reference(bad);
  obs.wait([&](const Observer::Last&) { return events_of(obs, "second_writer", "lmt-axis-controller").size() >= 2; }, 5);
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  sw = events_of(obs, "second_writer", "lmt-axis-controller");
  ASSERT_EQ(sw.size(), 2u) << obs.event_text();  // the same rogue participant, another stream: its own Event
  EXPECT_NE(sw[1].text.find("TrackReference"), std::string::npos) << sw[1].text;
  EXPECT_TRUE(tracking_on_target(obs, 5)) << obs.event_text();
  std::printf("rogue TrackReference: refused, one Event\n");

  // 4. The stack's ephemeris stops; this test becomes the only, buggy, ephemeris of a new track.
  EXPECT_EQ(st.stop(eph), 0);
  std::this_thread::sleep_for(std::chrono::milliseconds(800));
  const Eigen::Vector2d q0 = obs.last().ref + Eigen::Vector2d(0.01, 0.01) * kRad;
  Streamer streamer(rogue, q0);
  ASSERT_TRUE(obs.wait_event("voice_changed", 5)) << obs.event_text();
  ASSERT_TRUE(tracking_on_target(obs, 30)) << obs.event_text() << st.log("lmt-axis-controller");
  const auto refusals = [&] { return events_of(obs, "reference_refused").size(); };
  ASSERT_EQ(refusals(), 0u) << obs.event_text();
  //   a spike of +3 deg in azimuth at the next sample
  const std::uint64_t spike = streamer.next_seq() + 2;
  streamer.spoil([&](std::uint64_t k, lmt_TrackReference& s) {
    if (k == spike) s.q[0] += 3 * kRad;
    if (k == spike + 5) s.seq += 100000;  // far ahead
    if (k == spike + 10) s.track_id = std::numeric_limits<std::uint64_t>::max();
  });
  ASSERT_TRUE(obs.wait([&](const Observer::Last&) { return refusals() >= 3; }, 5)) << obs.event_text();
  std::this_thread::sleep_for(std::chrono::seconds(4));  // past the spoiled samples' instants
  EXPECT_EQ(refusals(), 3u) << obs.event_text();
  EXPECT_TRUE(tracking_on_target(obs, 5)) << obs.event_text();
  EXPECT_EQ(obs.last().mode, "TRACKING");
  std::printf("implausible samples: %zu refused, one Event each; tracking on\n", refusals());
  //   a track that cannot be followed: every sample from now on 3 deg off
  std::this_thread::sleep_for(std::chrono::seconds(6));  // the refusals' Event burst has ended
  const std::uint64_t from = streamer.next_seq();
  streamer.spoil([&](std::uint64_t k, lmt_TrackReference& s) {
    if (k >= from) s.q[0] += 3 * kRad;
  });
  ASSERT_TRUE(obs.wait_event("track_unfollowable", 5)) << obs.event_text();
  ASSERT_TRUE(obs.wait([](const Observer::Last& l) { return l.mode == "HOLDING"; }, 10)) << obs.event_text();
  std::this_thread::sleep_for(std::chrono::seconds(2));
  EXPECT_EQ(obs.last().mode, "HOLDING");
  EXPECT_EQ(events_of(obs, "track_unfollowable").size(), 1u);
  std::printf("unfollowable track: stopped, HOLDING: %s\n", events_of(obs, "track_unfollowable")[0].text.c_str());

  // 5. The controller itself stalls for 3 s: it says so, and does not blame the plant.
  ::kill(ctrl, SIGSTOP);
  std::this_thread::sleep_for(std::chrono::seconds(3));
  ::kill(ctrl, SIGCONT);
  ASSERT_TRUE(obs.wait_event("controller_stalled", 5)) << st.log("lmt-axis-controller");
  std::this_thread::sleep_for(std::chrono::seconds(3));
  EXPECT_TRUE(events_of(obs, "plant_lost").empty()) << obs.event_text();
  std::printf("own stall: %s\n", events_of(obs, "controller_stalled")[0].text.c_str());

  // No daemon grew without bound; no axis exceeded v_max in the record.
  for (pid_t p : {rec, plant, ctrl}) {
    const double grew = rss_mib(p) - rss0[p];
    std::printf("pid %d: RSS %.1f -> %.1f MiB\n", p, rss0[p], rss_mib(p));
    EXPECT_LT(grew, 30.0) << p;
  }
  EXPECT_EQ(st.stop(rec), 0) << st.log("lmt-telemetry");
  const double v = max_recorded_speed(db);
  std::printf("largest axis speed in the record: %.4f deg/s (v_max %.1f)\n", v / kRad, v_max / kRad);
  EXPECT_GT(v, 0);
  EXPECT_LE(v, v_max * 1.01);  // a slew plans v_max itself; a law may pass it by a hair, never by the rogue's 6x
}

// Case 7: a rogue reuses the command id of a slew in progress. The owner refuses it, to the rogue
// (CommandAck.sender names the rogue's writer); lmtctl, which sent the slew, takes only its own
// ACCEPTED, IN_PROGRESS and COMPLETE, and the slew completes where lmtctl sent it.
TEST(Defence, AReusedCommandIdIsRefusedToItsSenderAndTheSlewCompletesWithoutCrossTalk) {
  const int domain = 2;
  Stack st(domain, "defence-ids");
  Observer obs(domain);
  st.start("lmt-plant", {"--mode", "realtime"});
  st.start("lmt-axis-controller", {"--mode", "realtime"});
  for (const char* d : {"lmt-plant", "lmt-axis-controller"}) ASSERT_TRUE(st.wait_log(d, "ready")) << d << ":\n" << st.log(d);
  ASSERT_TRUE(obs.wait([](const Observer::Last& l) { return l.status_t_ns > 0; }, 20));
  bus::Bus bus(domain, false);
  dds::Reader<lmt_CommandAck> acks(bus.participant, bus.command_ack(), dds::qos::command());
  dds::Writer<lmt_OperatorCommand> rogue(bus.participant, bus.operator_command(), dds::qos::command());
  const std::string rogue_guid = dds::guid_of(rogue.handle());
  const std::string id = "slew-" + std::to_string(::getpid());
  const double az = std::fmod(obs.last().q[0] / kRad + 40 + 360, 360), alt = 50;
  const pid_t ctl = st.start("lmtctl", {"--timeout", "60", "--command-id", id, "slew", "--az", std::to_string(az),
                                        "--alt", std::to_string(alt)},
                             "lmtctl-slew");
  ASSERT_TRUE(st.wait_log("lmtctl-slew", "IN_PROGRESS", 20)) << st.log("lmtctl-slew");
  ASSERT_GT(rogue.matched(), 0u);
  const std::string name = "slew", args = R"({"az_deg": 200, "alt_deg": 30})";
  lmt_OperatorCommand c{};
  bus::put(c.mount_id, kMount, "mount_id");
  bus::put(c.command_id, id, "command_id");
  c.t_ns = Clock::wall_now();
  bus::put(c.name, name, "name");
  bus::put(c.args, args, "args");
  rogue.write(c);

  const int status = st.wait_exit(ctl, 90);
  const std::string out = st.log("lmtctl-slew");
  EXPECT_EQ(status, 0) << out;
  EXPECT_NE(out.find("COMPLETE"), std::string::npos) << out;
  EXPECT_EQ(out.find("REJECTED"), std::string::npos) << out;  // the rogue's answer never taken for lmtctl's
  // Every ack of this id, as anyone on the bus sees it: the rogue's one refusal, lmtctl's three.
  std::vector<std::tuple<std::string, int, std::string>> seen;  // sender, state, reason
  const auto end = std::chrono::steady_clock::now() + std::chrono::seconds(5);
  while (seen.size() < 4 && std::chrono::steady_clock::now() < end) {
    acks.take_each([&](const lmt_CommandAck& a) {
      if (id == a.command_id)
        seen.emplace_back(a.sender, static_cast<int>(a.state), a.reason);
    });
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  std::vector<int> to_rogue, to_lmtctl;
  std::set<std::string> lmtctl_senders;
  for (const auto& [sender, state, reason] : seen) {
    if (sender == rogue_guid) {
      to_rogue.push_back(state);
      EXPECT_NE(reason.find("command_id '" + id + "' already used (by another sender)"), std::string::npos) << reason;
    } else {
      to_lmtctl.push_back(state);
      lmtctl_senders.insert(sender);
    }
  }
  EXPECT_EQ(to_rogue, std::vector<int>{lmt_ACK_REJECTED});
  // ACCEPTED, IN_PROGRESS (again at each re-plan: the brakes' release, with the new ETA), COMPLETE.
  ASSERT_GE(to_lmtctl.size(), 3u);
  EXPECT_EQ(to_lmtctl.front(), lmt_ACK_ACCEPTED);
  EXPECT_EQ(to_lmtctl.back(), lmt_ACK_COMPLETE);
  for (std::size_t i = 1; i + 1 < to_lmtctl.size(); ++i) EXPECT_EQ(to_lmtctl[i], lmt_ACK_IN_PROGRESS) << i;
  ASSERT_EQ(lmtctl_senders.size(), 1u);
  EXPECT_EQ(guids_in(*lmtctl_senders.begin()), 1u);  // a writer's GUID
  // The slew went where lmtctl sent it, not where the rogue asked.
  const auto l = obs.last();
  EXPECT_NEAR(std::remainder(l.q[0] / kRad - az, 360.0), 0.0, 0.05);
  EXPECT_NEAR(l.q[1] / kRad, alt, 0.05);
  std::printf("reused id: the rogue REJECTED, lmtctl COMPLETE at az %.3f alt %.3f\n", l.q[0] / kRad, l.q[1] / kRad);
}

// The Event history keeps the first and the last of each code: a daemon's EventPort (this test)
// publishes three Events of one code, then 120 of others. A late lmtctl events shows the first
// and the last of that code, which the last 100 Events alone no longer hold, and every other
// code, in time order.
TEST(Defence, TheEventHistoryKeepsTheFirstAndTheLastOfEachCode) {
  const int domain = 3;
  Stack st(domain, "defence-events");
  bus::Bus bus(domain, false);
  const Clock clock;
  service::EventPort events(bus, "lmt-test", kMount, clock);
  for (int k = 1; k <= 3; ++k) events.warning("early", "early " + std::to_string(k));
  constexpr int kOthers = 120;
  for (int k = 0; k < kOthers; ++k) events.info("code_" + std::to_string(k), "other " + std::to_string(k));
  std::vector<nlohmann::json> got;
  for (int attempt = 0; attempt < 3 && got.size() < kOthers + 2; ++attempt) {  // a late join, on a loaded host
    const auto r = st.lmtctl({"--json", "events"});
    ASSERT_EQ(r.status, 0) << r.err;
    got.clear();
    std::istringstream in(r.out);
    for (std::string line; std::getline(in, line);)
      if (!line.empty()) got.push_back(nlohmann::json::parse(line));
  }
  std::set<std::string> texts;
  for (const auto& e : got) texts.insert(e.at("text").get<std::string>());
  EXPECT_TRUE(texts.count("early 1")) << "the first of its code";
  EXPECT_TRUE(texts.count("early 3")) << "the last of its code";
  EXPECT_FALSE(texts.count("early 2")) << "neither first nor last, and not among the last 100";
  for (int k = 0; k < kOthers; ++k) EXPECT_TRUE(texts.count("other " + std::to_string(k))) << k;
  EXPECT_EQ(got.size(), kOthers + 2u);  // each once
  for (std::size_t i = 1; i < got.size(); ++i) EXPECT_LE(got[i - 1].at("t_ns"), got[i].at("t_ns")) << i;
}
