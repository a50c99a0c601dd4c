// An operator timeline (deploy/scenarios/night-timeline.json: every command of the system) run by
// lmt-sim and by the daemons in lockstep, which take the timeline from the scenario as lmt-sim
// does: the final state agrees to 1e-9 rad, and each owner's acknowledgements and each source's
// Events are the same sequences (DDS orders samples per writer, not across them). Domain 200;
// the same with the plant and the controller co-located in one process (lmt-drive, the answers
// from the listeners, Cyclone's intra-process delivery), domain 185.
#include <gtest/gtest.h>

#include <algorithm>
#include <map>

#include "sim/simulation.hpp"
#include "stack_support.hpp"

using namespace lmt;
using namespace lmt::testing;

namespace {

/// Every CommandAck on a domain, in arrival order, from a thread of the test.
class AckCollector {
 public:
  explicit AckCollector(int domain)
      : bus_(domain, false), reader_(bus_.participant, bus_.command_ack(), dds::qos::command()), thread_([this] {
          while (!stop_) {
            reader_.take_each([this](const lmt_CommandAck& a) {
              std::lock_guard<std::mutex> l(m_);
              acks_.push_back({a.owner, a.command_id,
                               static_cast<supervisor::AckState>(a.state), a.reason});
            });
            std::this_thread::sleep_for(std::chrono::milliseconds(5));
          }
        }) {}
  ~AckCollector() {
    stop_ = true;
    thread_.join();
  }
  struct Ack {
    std::string owner, id;
    supervisor::AckState state;
    std::string reason;
  };
  std::vector<Ack> acks() {
    std::lock_guard<std::mutex> l(m_);
    return acks_;
  }

 private:
  bus::Bus bus_;
  dds::Reader<lmt_CommandAck> reader_;
  std::mutex m_;
  std::vector<Ack> acks_;
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

std::string owner_of(const std::string& command) { return command == "track" ? "lmt-ephemeris" : "lmt-axis-controller"; }

/// The night timeline on the stack (the plant and the axis controller as two processes, or
/// co-located in lmt-drive) against lmt-sim.
void night_timeline(int kDomain, bool colocated) {
  const char* law = "tida-pbc";
  Stack st(kDomain, colocated ? "timeline-colocated" : "timeline");
  Json sc = load_json_file(default_deploy_dir() / "scenarios" / "night-timeline.json");
  sc["controller"] = law;
  // The timeline's commands are issued inside the stack, and their acks (volatile, as every
  // CommandAck) reach only the readers matched by then. Lockstep runs its first 0.5 s of sim time
  // in about 10 ms of wall time co-located, sooner than this process's collector discovers the
  // daemons, so the whole timeline starts 20 s of sim time later here (the same in lmt-sim).
  constexpr double kLeadS = 20;
  for (auto& c : sc["commands"]) c["t_s"] = c["t_s"].get<double>() + kLeadS;
  sc["duration_s"] = sc["duration_s"].get<double>() + kLeadS;
  const auto file = st.dir() / "scenario.json";
  std::ofstream(file) << sc.dump(2);
  const config::Scenario s = config::Scenario::from_json(sc, "scenario");

  AckCollector acks(kDomain);
  Observer obs(kDomain);
  const std::vector<std::string> args{"--mode", "lockstep", "--scenario", file.string()};
  if (colocated) {
    // The whole loop, as deployed: the plant and both controllers (their log is lmt-drive's).
    st.start("lmt-drive", drive_line({args, args, args}, kDomain), "lmt-axis-controller");
    st.start("lmt-ephemeris", args);
  } else {
    for (const char* d : {"lmt-plant", "lmt-ephemeris", "lmt-axis-controller"}) st.start(d, args);
  }
  const auto n = static_cast<std::uint64_t>(s.steps());
  ASSERT_TRUE(obs.wait([&](const Observer::Last& l) { return l.seq >= n; }, 300))
      << "stack reached step " << obs.last().seq << "\n"
      << st.log("lmt-axis-controller") << st.log("lmt-ephemeris");
  std::this_thread::sleep_for(std::chrono::milliseconds(500));  // the last acks and Events in flight

  const sim::RunResult batch =
      sim::run_closed_loop(s, env(), astro::ReferenceTrajectory::empty(supervisor::Track::kPeriod_s), law, {});
  const auto d = obs.last();
  const double dq = (d.q - batch.final_state.q).cwiseAbs().maxCoeff();
  const double dqd = (d.qd - batch.final_state.qd).cwiseAbs().maxCoeff();
  std::printf("night timeline, %s: stack vs lmt-sim after %lu steps: |dq| = %.3e rad, |dqd| = %.3e rad/s\n", law,
              static_cast<unsigned long>(n), dq, dqd);
  EXPECT_LE(dq, 1e-9);
  EXPECT_LE(dqd, 1e-9);

  // Acknowledgements: per command, the same sequence of states and reasons from its owner.
  std::map<std::string, std::vector<std::pair<supervisor::AckState, std::string>>> want, got;
  for (const auto& a : batch.acks) want[a.command_id].push_back({a.state, a.reason});
  for (const auto& a : acks.acks()) got[a.id].push_back({a.state, a.reason});
  ASSERT_EQ(want.size(), s.commands.size());
  for (const auto& c : s.commands) {
    EXPECT_EQ(got[c.id], want[c.id]) << c.id;
    for (const auto& a : acks.acks())
      if (a.id == c.id) {
        EXPECT_EQ(a.owner, owner_of(c.name)) << c.id;
      }
    std::printf("  %6.2f s %-10s %s %s\n", c.t_s, c.name.c_str(), supervisor::ack_state_name(want[c.id].back().first),
                want[c.id].back().second.c_str());
  }
  // Events: per source, the same codes and texts in the same order.
  std::map<std::string, std::vector<std::string>> want_ev, got_ev;
  for (const auto& e : batch.events) want_ev[e.source].push_back(e.code + ": " + e.text);
  for (const auto& e : obs.events()) got_ev[e.source].push_back(e.code + ": " + e.text);
  for (const auto& [source, list] : want_ev) EXPECT_EQ(got_ev[source], list) << source;
  for (const auto& [source, list] : got_ev) EXPECT_TRUE(want_ev.count(source)) << source << ": " << list.front();

  // The run is over: the plant reports its final state every 100 ms until stopped, and each
  // report reaches another process at once, from its write (the sample's source timestamp, the
  // wall clock of this one host) to this reader's take, polled every 2 ms. Co-located, the
  // drive's loop streams go out every 10th write (service::Outlet); a report in a partial batch
  // is not held for the next nine, 1 s at this rate (measured p50 1.1-1.3 ms, with or without
  // a flush after each report: Cyclone 0.10.2's reliable writer heartbeats the unsent sample
  // and the reader asks for it, behaviour Cyclone does not document and this check guards).
  if (colocated) {
    EXPECT_NE(st.log("lmt-axis-controller").find("its streams go to other processes every 10 writes"), std::string::npos)
        << "lmt-drive holds the whole loop and batches its streams";
  }
  bus::Bus late(kDomain, false);
  dds::Reader<lmt_AxisState> reports(late.participant, late.axis_state(), dds::qos::every_mount(dds::qos::axis_state(false)));
  const auto matched_by = std::chrono::steady_clock::now() + std::chrono::seconds(30);
  while (reports.matched() == 0 && std::chrono::steady_clock::now() < matched_by)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  ASSERT_GT(reports.matched(), 0u) << "no AxisState writer matched in 30 s";
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  reports.take_each([](const lmt_AxisState&) {});
  std::vector<double> delay_ms;
  const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(10);
  while (delay_ms.size() < 20 && std::chrono::steady_clock::now() < until) {
    reports.take_each_with_info([&](const lmt_AxisState&, const dds_sample_info_t& info) {
      delay_ms.push_back(static_cast<double>(Clock::wall_now() - info.source_timestamp) * 1e-6);
    });
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  ASSERT_GE(delay_ms.size(), 20u) << "the final state is reported every 100 ms";
  std::sort(delay_ms.begin(), delay_ms.end());
  std::printf("final state reports: %zu, write -> take p50 %.1f ms, max %.1f ms\n", delay_ms.size(),
              delay_ms[delay_ms.size() / 2], delay_ms.back());
  EXPECT_LT(delay_ms[delay_ms.size() / 2], 10.0) << "the final state's reports wait for a batch";
}

}  // namespace

TEST(Timeline, TheNightTimelineInLockstepEqualsLmtSim) { night_timeline(200, false); }

TEST(Timeline, TheNightTimelineCoLocatedInLockstepEqualsLmtSim) { night_timeline(185, true); }
