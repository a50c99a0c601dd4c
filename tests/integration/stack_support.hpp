#pragma once
// What the multi-process tests share: an observer of a domain's AxisState, ControllerStatus and
// Event samples, stars placed for realtime runs, and the realtime stack.
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <fstream>
#include <cmath>
#include <mutex>
#include <numbers>
#include <optional>
#include <thread>

#include "astro/observer.hpp"
#include "harness.hpp"
#include "bus/bus.hpp"
#include "config/scenario.hpp"
#include "util/clock.hpp"

namespace lmt::testing {

constexpr double kRad = std::numbers::pi / 180.0;

inline const config::Environment& env() {
  static const config::Environment e = config::Environment::load(default_deploy_dir() / "config", default_deploy_dir());
  return e;
}

/// Watches AxisState, ControllerStatus and Events on a domain from a thread of the test: of one
/// mount when `mount_id` is given (a fleet), else of every sample (a single-mount stack).
class Observer {
 public:
  explicit Observer(int domain, std::string mount_id = "")
      : mount_id_(std::move(mount_id)),
        bus_(domain, false),
        states_(bus_.participant, bus_.axis_state(), dds::qos::every_mount(dds::qos::axis_state(false))),
        status_(bus_.participant, bus_.controller_status(), dds::qos::status()),
        events_reader_(bus_.participant, bus_.event(), dds::qos::events_reader()),
        thread_([this] { loop(); }) {}
  ~Observer() {
    stop_ = true;
    thread_.join();
  }
  struct Last {
    std::uint64_t seq = 0;
    TimeNs t_ns = 0;
    Eigen::Vector2d q = Eigen::Vector2d::Zero(), qd = Eigen::Vector2d::Zero();
    Eigen::Vector2d q_tube = Eigen::Vector2d::Zero();  ///< the optics' side (q without a structural mode)
    bool braked = false, fault = false;
    std::uint64_t deadline_misses = 0, overruns = 0;
    double p50 = 0, p99 = 0;
    std::string mode, controller;
    bool on_target = false;
    Eigen::Vector2d err = Eigen::Vector2d::Zero();
    bool parked = false, estop = false;
    Eigen::Vector2d offset_arcsec = Eigen::Vector2d::Zero();
    long n_states = 0;
    std::string target;
    Eigen::Vector2d ref = Eigen::Vector2d::Zero();
    TimeNs status_t_ns = 0;  ///< of the last ControllerStatus (its AxisState's time)
    int fault_code = 0;         ///< the plant's (idl FaultCode)
    bool operator_needed = false;  ///< the plant's latch holds for an operator's re-arm
    std::string status_fault_reason;  ///< ControllerStatus's
    std::string pointing_model;       ///< the model the axis controller slews with
    std::int64_t pointing_model_id = 0;
    std::uint64_t track_id = 0;
    Eigen::Vector2d guide_arcsec = Eigen::Vector2d::Zero();  ///< east, north on the sky
  };
  /// The extremes of the plant's states seen since the last call (rad, rad/s).
  struct Extremes {
    Eigen::Vector2d q_min = Eigen::Vector2d::Constant(1e9), q_max = Eigen::Vector2d::Constant(-1e9);
    Eigen::Vector2d qd_abs_max = Eigen::Vector2d::Zero();
    long states_over_speed = 0;  ///< states with an axis faster than set_speed_limit's
  };
  void set_speed_limit(const Eigen::Vector2d& v) {
    std::lock_guard<std::mutex> l(m_);
    speed_limit_ = v;
  }
  Extremes take_extremes() {
    std::lock_guard<std::mutex> l(m_);
    return std::exchange(extremes_, Extremes{});
  }
  struct Event {
    std::string source, code, text;
    int severity = 0;
    TimeNs t_ns = 0;  ///< the Event's own stamp (the system's clock of its source)
  };
  Last last() {
    std::lock_guard<std::mutex> l(m_);
    return last_;
  }
  /// Max |err| (arcsec) over the status samples seen since the last call.
  double take_max_err() {
    std::lock_guard<std::mutex> l(m_);
    return std::exchange(max_err_, 0.0);
  }
  /// Every Event seen so far.
  std::vector<Event> events() {
    std::lock_guard<std::mutex> l(m_);
    return events_;
  }
  /// The first event with this code seen so far.
  std::optional<Event> event(const std::string& code) {
    std::lock_guard<std::mutex> l(m_);
    for (const auto& e : events_)
      if (e.code == code) return e;
    return std::nullopt;
  }
  /// How many events with this code have been seen so far.
  std::size_t event_count(const std::string& code) {
    std::lock_guard<std::mutex> l(m_);
    return static_cast<std::size_t>(
        std::count_if(events_.begin(), events_.end(), [&](const Event& e) { return e.code == code; }));
  }
  bool wait_event(const std::string& code, double timeout_s) {
    const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
    while (std::chrono::steady_clock::now() < end) {
      if (event(code)) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    return false;
  }
  /// Every event as text, for failure messages.
  std::string event_text() {
    std::string t;
    for (const auto& e : events()) t += e.source + " " + e.code + ": " + e.text + "\n";
    return t;
  }
  /// Steps at which the plant first reported braked after being free, with the step before.
  std::vector<std::pair<std::uint64_t, TimeNs>> brake_events() {
    std::lock_guard<std::mutex> l(m_);
    return brakes_;
  }
  template <class Pred>
  bool wait(Pred p, double timeout_s) {
    const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
    while (std::chrono::steady_clock::now() < end) {
      if (p(last())) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    return false;
  }

 private:
  void loop() {
    while (!stop_) {
      states_.take_each([this](const lmt_AxisState& s) {
        if (!mine(s.mount_id)) return;
        std::lock_guard<std::mutex> l(m_);
        if (s.braked && !last_.braked && last_.n_states > 0) brakes_.push_back({s.seq, s.t_ns});
        last_.seq = s.seq;
        last_.t_ns = s.t_ns;
        last_.q = {s.q[0], s.q[1]};
        last_.q_tube = {s.q_tube[0], s.q_tube[1]};
        last_.qd = {s.qd[0], s.qd[1]};
        last_.braked = s.braked;
        last_.fault = s.fault;
        last_.deadline_misses = s.deadline_misses;
        last_.overruns = s.overruns;
        last_.p50 = s.latency_us_p50;
        last_.p99 = s.latency_us_p99;
        last_.fault_code = static_cast<int>(s.fault_code);
        last_.operator_needed = s.operator_needed;
        for (int i = 0; i < 2; ++i) {
          extremes_.q_min[i] = std::min(extremes_.q_min[i], s.q[i]);
          extremes_.q_max[i] = std::max(extremes_.q_max[i], s.q[i]);
          extremes_.qd_abs_max[i] = std::max(extremes_.qd_abs_max[i], std::abs(s.qd[i]));
        }
        if (std::abs(s.qd[0]) > speed_limit_[0] || std::abs(s.qd[1]) > speed_limit_[1]) ++extremes_.states_over_speed;
        ++last_.n_states;
      });
      status_.take_each([this](const lmt_ControllerStatus& s) {
        static const char* modes[] = {"IDLE", "SLEWING", "TRACKING", "HOLDING", "FAULT"};
        if (!mine(s.mount_id)) return;
        std::lock_guard<std::mutex> l(m_);
        last_.mode = modes[s.mode];
        last_.controller = s.controller;
        last_.on_target = s.on_target;
        last_.err = {s.err_arcsec[0], s.err_arcsec[1]};
        last_.parked = s.parked;
        last_.estop = s.estop;
        last_.offset_arcsec = {s.offset_arcsec[0], s.offset_arcsec[1]};
        last_.target = s.target;
        last_.ref = {s.ref[0], s.ref[1]};
        last_.status_t_ns = s.t_ns;
        last_.status_fault_reason = s.fault_reason;
        last_.pointing_model = s.pointing_model;
        last_.pointing_model_id = s.pointing_model_id;
        last_.track_id = s.track_id;
        last_.guide_arcsec = {s.guide_arcsec[0], s.guide_arcsec[1]};
        max_err_ = std::max({max_err_, std::abs(s.err_arcsec[0]), std::abs(s.err_arcsec[1])});
      });
      events_reader_.take_each([this](const lmt_Event& e) {
        if (!mine(e.mount_id)) return;
        std::lock_guard<std::mutex> l(m_);
        events_.push_back({e.source, e.code, e.text, static_cast<int>(e.severity), e.t_ns});
      });
      std::this_thread::sleep_for(std::chrono::milliseconds(2));
    }
  }
  bool mine(const char* id) const { return mount_id_.empty() || (id != nullptr && mount_id_ == id); }
  std::string mount_id_;
  bus::Bus bus_;
  dds::Reader<lmt_AxisState> states_;
  dds::Reader<lmt_ControllerStatus> status_;
  dds::Reader<lmt_Event> events_reader_;
  std::mutex m_;
  std::vector<Event> events_;
  Last last_;
  Extremes extremes_;
  Eigen::Vector2d speed_limit_ = Eigen::Vector2d::Constant(1e9);
  double max_err_ = 0;
  std::vector<std::pair<std::uint64_t, TimeNs>> brakes_;
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

/// The catalogue stars between lo_deg and hi_deg altitude at `site` now and for the next 15
/// minutes, for realtime runs: nearest first to where lmt-plant starts without a state file, q =
/// (0, 0), by the larger of the two axes' moves (both have the same rate limits, so that is the
/// slew's length; the azimuth the nearest turn from 0). The join is then a short slew, not one
/// whose length depends on the hour at which the test runs.
inline std::vector<std::string> stars_up_now(const astro::Site& site, double lo_deg = 35, double hi_deg = 70) {
  astro::ErfaObserver obs(site);
  const TimeNs now = Clock::wall_now();
  std::vector<std::pair<double, std::string>> up;
  for (const auto& s : env().catalogue.stars()) {
    const auto p0 = obs.observe(s, now), p1 = obs.observe(s, now + 900 * kNsPerSecond);
    if (p0.alt_rad > lo_deg * kRad && p0.alt_rad < hi_deg * kRad && p1.alt_rad > lo_deg * kRad &&
        p1.alt_rad < hi_deg * kRad)
      up.emplace_back(std::max(std::abs(std::remainder(p0.az_rad, 2 * std::numbers::pi)), p0.alt_rad), s.name);
  }
  std::stable_sort(up.begin(), up.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
  std::vector<std::string> out;
  for (auto& u : up) out.push_back(std::move(u.second));
  return out;
}
/// The nearest of stars_up_now at the seed's site ("" when none is up).
inline std::string star_up_now(double lo_deg = 35, double hi_deg = 70) {
  const auto up = stars_up_now(env().site, lo_deg, hi_deg);
  return up.empty() ? "" : up.front();
}
inline std::string star_down_now() {
  astro::ErfaObserver obs(env().site);
  const TimeNs now = Clock::wall_now();
  for (const auto& s : env().catalogue.stars())
    if (obs.observe(s, now).alt_rad < -20 * kRad) return s.name;
  return "";
}

/// A copy of deploy/config's four files in `cfg` (created): a test's own configuration to edit.
inline std::filesystem::path copy_deploy_config(const std::filesystem::path& cfg) {
  std::filesystem::create_directories(cfg);
  for (const char* f : {"telescope.json", "controllers.json", "site.json", "mirror.json"})
    std::filesystem::copy_file(default_deploy_dir() / "config" / f, cfg / f);
  return cfg;
}

/// A copy of deploy/config in the test's directory with a quicker mirror than the prototype's
/// (fluid spin-up lag 0.5 s instead of 5 s, acceleration limit 0.25 rad/s^2), so that a mirror
/// test takes seconds; the shipped mirror's figures come from lmt-sim and test_mirror.
inline std::filesystem::path quick_mirror_config(Stack& st) {
  const auto cfg = copy_deploy_config(st.dir() / "config");
  Json m = load_json_file(cfg / "mirror.json");
  m["params"]["mirror"]["spin_up_time_constant_s"] = 0.5;
  m["params"]["limits"]["acceleration_max_rad_s2"] = 0.25;
  m["control"]["acceleration_rad_s2"] = 0.2;
  m["control"]["jerk_rad_s3"] = 0.5;
  std::ofstream(cfg / "mirror.json") << m.dump(2);
  return cfg;
}

inline void start_realtime_stack(Stack& st) {
  st.start("lmt-plant", {"--mode", "realtime"});
  st.start("lmt-ephemeris", {"--mode", "realtime"});
  st.start("lmt-axis-controller", {"--mode", "realtime"});
  for (const char* d : {"lmt-plant", "lmt-ephemeris", "lmt-axis-controller"})
    ASSERT_TRUE(st.wait_log(d, "ready")) << d << ":\n" << st.log(d);
}

}  // namespace lmt::testing
