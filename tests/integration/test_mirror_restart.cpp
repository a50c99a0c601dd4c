// lmt-mirror-controller killed and restarted with real daemons (DDS domain 160, lockstep): with
// --state-file, a controller killed with SIGKILL leaves the plant's mirror coasting under its
// watchdog fault; a new one with the same state file re-arms, sets the saved focal length again
// and returns to READY without an operator (Event "recovered"). A clean SIGTERM stop ends the
// saved target: the next restart leaves the fault to the operator. A controller that only
// stalled past the watchdog recovers by itself (domain 161).
#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <mutex>
#include <thread>
#include <vector>

#include "harness.hpp"
#include "bus/bus.hpp"
#include "stack_support.hpp"
#include "util/clock.hpp"

using namespace lmt;
using namespace lmt::testing;
namespace fs = std::filesystem;

namespace {

constexpr int kDomain = 160;

/// Watches MirrorState (the plant's side: rate, fault) and MirrorStatus (the controller's) of
/// mount lmt1 from a thread of the test.
class MirrorWatch {
 public:
  explicit MirrorWatch(int domain)
      : bus_(domain, false),
        states_(bus_.participant, bus_.mirror_state(), dds::qos::every_mount(dds::qos::axis_state(false))),
        status_(bus_.participant, bus_.mirror_status(), dds::qos::status()),
        thread_([this] { loop(); }) {}
  ~MirrorWatch() {
    stop_ = true;
    thread_.join();
  }
  struct Plant {
    std::uint64_t seq = 0;
    TimeNs t_ns = 0;
    double omega = 0;
    bool fault = false;
    std::string reason;
  };
  struct Status {
    std::string state;
    TimeNs t_ns = 0;
    double omega = 0, focal = 0, target = 0, error_um = 0, dof_um = 0;
  };
  Plant plant() {
    std::lock_guard<std::mutex> l(m_);
    return plant_;
  }
  /// The status samples received since the last call.
  std::vector<Status> take_status() {
    std::lock_guard<std::mutex> l(m_);
    return std::exchange(status_log_, {});
  }
  /// Lowest plant-measured rate while the fault was set, since the last call.
  double take_min_faulted_omega() {
    std::lock_guard<std::mutex> l(m_);
    return std::exchange(min_faulted_omega_, 1e9);
  }
  template <class Pred>
  bool wait_plant(Pred p, double timeout_s) {
    const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
    while (std::chrono::steady_clock::now() < end) {
      if (p(plant())) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
    return false;
  }

 private:
  void loop() {
    static const char* names[] = {"STOPPED", "SPINNING_UP", "SETTLING", "READY", "SPINNING_DOWN", "FAULT"};
    while (!stop_) {
      states_.take_each([this](const lmt_MirrorState& s) {
        std::lock_guard<std::mutex> l(m_);
        plant_ = {s.seq, s.t_ns, s.omega_rad_s, s.fault, s.fault_reason};
        if (s.fault) min_faulted_omega_ = std::min(min_faulted_omega_, s.omega_rad_s);
      });
      status_.take_each([this](const lmt_MirrorStatus& s) {
        std::lock_guard<std::mutex> l(m_);
        status_log_.push_back({names[s.state], s.t_ns, s.omega_rad_s, s.focal_length_m, s.focal_length_target_m,
                               s.focal_error_um, s.depth_of_focus_um});
      });
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
  }
  bus::Bus bus_;
  dds::Reader<lmt_MirrorState> states_;
  dds::Reader<lmt_MirrorStatus> status_;
  std::mutex m_;
  Plant plant_;
  std::vector<Status> status_log_;
  double min_faulted_omega_ = 1e9;
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

/// Waits for a status sample in `state` (received after the last take); returns it.
std::optional<MirrorWatch::Status> wait_status(MirrorWatch& w, const std::string& state, double timeout_s,
                                               std::vector<std::string>* seen = nullptr) {
  const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
  while (std::chrono::steady_clock::now() < end) {
    for (const auto& s : w.take_status()) {
      if (seen && (seen->empty() || seen->back() != s.state)) seen->push_back(s.state);
      if (s.state == state) return s;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  return std::nullopt;
}

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

std::string joined(const std::vector<std::string>& v) {
  std::string s;
  for (const auto& x : v) s += (s.empty() ? "" : " -> ") + x;
  return s;
}

long count_events(Observer& obs, const std::string& code) {
  long n = 0;
  for (const auto& e : obs.events()) n += e.code == code;
  return n;
}

}  // namespace

TEST(MirrorRestart, AKilledControllerResumesItsFocalLengthAndACleanStopDoesNot) {
  // The quicker mirror of test_stack's Mirror test (fluid lag 0.5 s, acceleration limit
  // 0.25 rad/s^2), lockstep: the run takes seconds.
  Stack st(kDomain, "mirrorrestart");
  const auto cfg = quick_mirror_config(st);
  const fs::path state = st.dir() / "mirror-state.json";

  Observer obs(kDomain);
  MirrorWatch mw(kDomain);
  const std::vector<std::string> common = {"--mode", "lockstep", "--config-dir", cfg.string()};
  const std::vector<std::string> mirror_args = {"--mode",       "lockstep", "--config-dir",          cfg.string(),
                                                "--ready-hold", "1",        "--state-file", state.string()};
  std::vector<std::string> plant_args = common;
  plant_args.insert(plant_args.end(), {"--start", "2023-03-02T04:00:00Z"});
  st.start("lmt-plant", plant_args);
  st.start("lmt-axis-controller", common);
  const pid_t mc1 = st.start("lmt-mirror-controller", mirror_args, "mc1");
  ASSERT_TRUE(st.wait_log("mc1", "ready")) << st.log("mc1");
  ASSERT_TRUE(mw.wait_plant([](const MirrorWatch::Plant& p) { return p.seq > 100; }, 20)) << st.log("lmt-plant");

  auto r = st.lmtctl({"mirror", "focal-length", "1.0"});
  ASSERT_EQ(r.status, 0) << r.out << r.err;
  auto ready = wait_status(mw, "READY", 120);
  ASSERT_TRUE(ready) << st.log("mc1");
  ASSERT_DOUBLE_EQ(ready->target, 1.0);
  ASSERT_TRUE(fs::exists(state));
  {
    const Json saved = load_json_file(state);
    EXPECT_EQ(saved.at("target"), "focal-length");
    EXPECT_DOUBLE_EQ(saved.at("focal_length_m").get<double>(), 1.0);
    EXPECT_FALSE(saved.at("ended").get<bool>());
  }

  // SIGKILL: the plant stops waiting for the dead controller once its writer's liveliness is
  // lost, then latches its watchdog and coasts.
  const double omega_ready = mw.plant().omega;
  const auto t_kill = std::chrono::steady_clock::now();
  st.kill9(mc1);
  ASSERT_TRUE(mw.wait_plant(
      [](const MirrorWatch::Plant& p) { return p.fault && p.reason.rfind("watchdog:", 0) == 0; }, 20))
      << st.log("lmt-plant");
  const double t_fault_wall = seconds_since(t_kill);
  const MirrorWatch::Plant at_fault = mw.plant();
  (void)mw.take_status();
  (void)mw.take_min_faulted_omega();

  // A new controller with the same state file: re-armed, the saved focal length again, READY.
  const auto t_restart = std::chrono::steady_clock::now();
  const pid_t mc2 = st.start("lmt-mirror-controller", mirror_args, "mc2");
  std::vector<std::string> seen;
  ready = wait_status(mw, "READY", 120, &seen);
  ASSERT_TRUE(ready) << joined(seen) << "\n" << st.log("mc2");
  const double t_back_wall = seconds_since(t_restart);
  const double omega_low = mw.take_min_faulted_omega();
  EXPECT_DOUBLE_EQ(ready->target, 1.0);
  EXPECT_NEAR(ready->focal, 1.0, 1e-4);
  EXPECT_LE(std::abs(ready->error_um), ready->dof_um);
  EXPECT_FALSE(mw.plant().fault) << mw.plant().reason;
  ASSERT_TRUE(obs.wait_event("recovered", 5)) << obs.event_text();
  const auto ev = *obs.event("recovered");
  EXPECT_EQ(ev.source, "lmt-mirror-controller");
  EXPECT_NE(ev.text.find("watchdog"), std::string::npos) << ev.text;
  EXPECT_NE(ev.text.find("focal length 1 m"), std::string::npos) << ev.text;
  EXPECT_NE(st.log("lmt-plant").find("cleared by a re-armed mirror controller"), std::string::npos);
  const double sim_back_s = static_cast<double>(ready->t_ns - at_fault.t_ns) * 1e-9;

  std::printf("mirror READY at %.6f rad/s; SIGKILL -> plant watchdog fault in %.2f s (wall); restarted controller "
              "READY again after %.2f s wall, %.2f s simulated from the fault; lowest rate while coasting %.6f rad/s "
              "(%.6f rad/s lost); states %s\nevent: %s %s: %s\n",
              omega_ready, t_fault_wall, t_back_wall, sim_back_s, omega_low, omega_ready - omega_low,
              joined(seen).c_str(), ev.source.c_str(), ev.code.c_str(), ev.text.c_str());

  // A clean stop ends the saved target: the next controller does not resume it.
  EXPECT_EQ(st.stop(mc2), 0) << st.log("mc2");
  {
    const Json saved = load_json_file(state);
    EXPECT_DOUBLE_EQ(saved.at("focal_length_m").get<double>(), 1.0);
    EXPECT_TRUE(saved.at("ended").get<bool>()) << saved.dump();
  }
  // An orderly stop is not a fault: the controller disposed its instance, the plant lets the
  // mirror coast and says so (INFO), and its watchdog does not latch.
  ASSERT_TRUE(obs.wait_event("mirror_controller_stopped", 10)) << obs.event_text() << st.log("lmt-plant");
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  EXPECT_FALSE(mw.plant().fault) << mw.plant().reason;
  (void)mw.take_status();
  st.start("lmt-mirror-controller", mirror_args, "mc3");
  ASSERT_TRUE(st.wait_log("mc3", "had ended")) << st.log("mc3");
  seen.clear();
  // It takes the coasting mirror over at the rate it finds, not at the saved 1 m.
  const auto taken = wait_status(mw, "SETTLING", 20, &seen);
  ASSERT_TRUE(taken) << joined(seen) << "\n" << st.log("mc3");
  EXPECT_GT(std::abs(taken->target - 1.0), 0.01) << "the saved target was resumed";
  std::this_thread::sleep_for(std::chrono::seconds(1));
  EXPECT_FALSE(mw.plant().fault);
  EXPECT_EQ(count_events(obs, "recovered"), 1) << obs.event_text();
  std::printf("after a clean SIGTERM stop: plant coasting without a fault, the next controller did not resume the "
              "saved target (took over at f = %.4f m, rate %.6f rad/s)\n",
              taken->target, mw.plant().omega);
}

TEST(MirrorRestart, AStalledControllerRecoversByItself) {
  // SIGSTOP for 1.5 s, beyond the 500 ms liveliness lease: the lockstep plant steps on without
  // it and latches its mirror watchdog. Running again, the controller re-arms by itself.
  Stack st(161, "mirrorstall");
  const auto cfg = quick_mirror_config(st);
  Observer obs(161);
  MirrorWatch mw(161);
  const std::vector<std::string> common = {"--mode", "lockstep", "--config-dir", cfg.string()};
  std::vector<std::string> plant_args = common;
  plant_args.insert(plant_args.end(), {"--start", "2023-03-02T04:00:00Z"});
  st.start("lmt-plant", plant_args);
  st.start("lmt-axis-controller", common);
  std::vector<std::string> mirror_args = common;
  mirror_args.insert(mirror_args.end(), {"--ready-hold", "1"});
  const pid_t mc = st.start("lmt-mirror-controller", mirror_args);
  ASSERT_TRUE(st.wait_log("lmt-mirror-controller", "ready"));
  ASSERT_TRUE(mw.wait_plant([](const MirrorWatch::Plant& p) { return p.seq > 100; }, 20)) << st.log("lmt-plant");
  ASSERT_EQ(st.lmtctl({"mirror", "focal-length", "1.0"}).status, 0);
  ASSERT_TRUE(wait_status(mw, "READY", 120)) << st.log("lmt-mirror-controller");

  ::kill(mc, SIGSTOP);
  const bool faulted = mw.wait_plant(
      [](const MirrorWatch::Plant& p) { return p.fault && p.reason.rfind("watchdog:", 0) == 0; }, 20);
  ::kill(mc, SIGCONT);
  ASSERT_TRUE(faulted) << st.log("lmt-plant");
  (void)mw.take_status();
  const auto t0 = std::chrono::steady_clock::now();
  ASSERT_TRUE(obs.wait_event("recovered", 10)) << st.log("lmt-mirror-controller");
  const auto ready = wait_status(mw, "READY", 120);
  ASSERT_TRUE(ready) << st.log("lmt-mirror-controller");
  EXPECT_DOUBLE_EQ(ready->target, 1.0);
  EXPECT_FALSE(mw.plant().fault);
  const auto e = *obs.event("recovered");
  EXPECT_NE(e.text.find("stalled"), std::string::npos) << e.text;
  std::printf("mirror controller stalled past the watchdog; recovered by itself and READY again %.2f s (wall) "
              "later: %s\n",
              seconds_since(t0), e.text.c_str());
}
