// lmt-mirror-controller: the liquid mirror's spin law (common/mirror) on DDS. Answers every
// MirrorState with a MirrorCommand (motor voltage), publishes MirrorStatus, and owns the operator
// commands mirror-focal-length and mirror-stop.
//
// --state-file FILE keeps the operator's current target (a focal length, or stopped) across a
// crash: written (atomically) whenever it changes, marked ended by a clean stop (SIGTERM/SIGINT).
// A restarted controller that finds a target not ended and whose first MirrorState shows the
// plant's mirror WATCHDOG fault (its predecessor stopped answering; the fluid coasts) re-arms,
// sets the target again -- planned from the measured rate -- and publishes the Event
// "recovered". Any other fault, or no fault, or no saved target: nothing by itself.
// A watchdog fault while this controller was answering (it stalled) is recovered by itself too,
// at most 3 times in 10 minutes (Event "recovered"; then "stall_fault" and the operator acts).
#include <spdlog/spdlog.h>

#include <cmath>
#include <filesystem>
#include <limits>
#include <optional>

#include "mirror/spin_control.hpp"
#include "service/bus.hpp"
#include "service/commands.hpp"
#include "service/daemon.hpp"
#include "service/events.hpp"
#include "service/recovery.hpp"
#include "sim/scenario.hpp"

using namespace lmt;

namespace {

const char* mode_name(lmt_MirrorMode m) {
  switch (m) {
    case lmt_MIRROR_STOPPED: return "STOPPED";
    case lmt_MIRROR_SPINNING_UP: return "SPINNING_UP";
    case lmt_MIRROR_SETTLING: return "SETTLING";
    case lmt_MIRROR_READY: return "READY";
    case lmt_MIRROR_SPINNING_DOWN: return "SPINNING_DOWN";
    case lmt_MIRROR_FAULT: return "FAULT";
  }
  return "?";
}

constexpr double kAverage_s = 1.0;  // averaging time of the reported focal error
constexpr double kFlatRate = 0.1;   // rad/s: slower, the surface is reported flat (f > 490 m)
// The plant's mirror watchdog fault (plant/daemon): the only fault a restart recovers by itself.
constexpr std::string_view kWatchdogFault = "watchdog:";
constexpr std::size_t kStallRecoveries = 3;  // automatic recoveries from a stall ...
constexpr double kStallWindow_s = 600.0;     // ... within this much wall time

/// The operator's target: a focal length, or stopped (a controlled spin-down to rest).
struct Target {
  bool stopped = false;
  double focal_length_m = 0;
  std::string describe() const {
    return stopped ? std::string("stopped (spin-down to rest)") : fmt::format("focal length {} m", focal_length_m);
  }
};

class MirrorControllerDaemon {
 public:
  MirrorControllerDaemon(const service::DaemonOptions& o, double ready_hold_s,
                         std::optional<std::filesystem::path> state_file, service::ShutdownSignal& shutdown)
      : opts_(o),
        shutdown_(shutdown),
        state_file_(std::move(state_file)),
        env_(sim::Environment::load(o.config_dir, default_deploy_dir())),
        law_(env_.mirror.params, env_.mirror.control),
        ready_hold_s_(ready_hold_s),
        lockstep_(o.mode == "lockstep"),
        bus_(o.domain, o.mode == "realtime"),
        clock_(Clock::Source::sim),
        state_reader_(bus_.participant, bus_.mirror_state, dds::qos::axis_state(bus_.realtime)),
        command_writer_(bus_.participant, bus_.mirror_command, dds::qos::axis_command_writer()),
        status_writer_(bus_.participant, bus_.mirror_status, dds::qos::status()),
        commands_(bus_, "lmt-mirror-controller", o.mount_id, clock_),
        events_(bus_, "lmt-mirror-controller", o.mount_id, clock_),
        guard_(bus_.participant),
        waitset_(bus_.participant),
        state_ready_(state_reader_),
        command_ready_(commands_.reader()) {
    waitset_.attach(state_ready_, 1);
    waitset_.attach(command_ready_, 2);
    waitset_.attach(guard_, 3);
    shutdown_.on_signal([this] { guard_.trigger(); });
    commands_.own("mirror-focal-length", [this](const Json& a) { do_focal_length(a); });
    commands_.own("mirror-stop", [this](const Json& a) { do_stop(a); });
  }
  ~MirrorControllerDaemon() { shutdown_.on_signal(nullptr); }  // the signal thread outlives this object

  int run() {
    load_saved_target();
    spdlog::info("lmt-mirror-controller ready: mount '{}', domain {}, mode {}, default focal length {} m{}", opts_.mount_id,
                 opts_.domain, opts_.mode, env_.mirror.params.focal_length_m,
                 saved_ ? "; saved target " + saved_->describe() + " to resume if the plant's watchdog latched" : "");
    while (!shutdown_.stop_requested()) {
      waitset_.wait(std::chrono::milliseconds(100));
      commands_.poll();
      struct S {
        TimeNs t_ns;
        std::uint64_t seq;
        mirror::MirrorMeasurement m;
        bool fault;
        std::string reason;
      };
      std::vector<S> states;
      state_reader_.take_each([&](const lmt_MirrorState& s) {
        if (s.mount_id == nullptr || opts_.mount_id != s.mount_id) return;
        states.push_back({s.t_ns, s.seq, {s.omega_rad_s, s.current_a}, s.fault, s.fault_reason ? s.fault_reason : ""});
      });
      if (!lockstep_ && states.size() > 1) states.erase(states.begin(), states.end() - 1);  // realtime: newest
      for (const auto& s : states) answer(s.t_ns, s.seq, s.m, s.fault, s.reason);
    }
    publish_status();
    // Stopped on purpose (SIGTERM/SIGINT): the saved target ends with it. Only a crash leaves it.
    if (saved_ && !target_) target_ = saved_;
    if (target_) save_target(true);
    spdlog::info("lmt-mirror-controller stopped after {} control steps", steps_);
    return 0;
  }

 private:
  void answer(TimeNs t_ns, std::uint64_t seq, const mirror::MirrorMeasurement& m, bool fault, const std::string& why) {
    if (!std::isfinite(m.w_c_rad_s) || !std::isfinite(m.i_a)) {
      if (++bad_ < 10 || bad_ % 1000 == 0) spdlog::warn("MirrorState seq {}: not finite; not answered", seq);
      return;
    }
    clock_.set_sim_time(t_ns);
    if (saved_) resume_saved_target(m, fault, why);
    else if (fault && !fault_ && !rearmed_ && steps_ > 0) recover_from_stall(m, why);
    const double t = static_cast<double>(seq) * env_.mirror.params.step_s;
    const double V = law_.update(t, m);
    lmt_MirrorCommand c{};
    c.mount_id = service::c_str(opts_.mount_id);
    c.t_ns = t_ns;
    c.seq = seq;
    c.voltage_v = V;
    c.clear_fault = rearmed_;
    command_writer_.write(c);
    ++steps_;
    omega_ = m.w_c_rad_s;
    // The focal error estimate, averaged over kAverage_s (exponentially): the fluid model is
    // driven by the measured, noisy container rate.
    const double dt = steps_ > 1 ? t - t_ : 0.0;
    const double a = dt > 0 ? dt / (kAverage_s + dt) : 1.0;
    const bool on_rate = law_.phase() == mirror::SpinController::Phase::kOnRate;
    if (on_rate && !was_on_rate_) focal_error_avg_um_ = focal_error_um();  // the average starts on rate
    was_on_rate_ = on_rate;
    focal_error_avg_um_ += a * (focal_error_um() - focal_error_avg_um_);
    t_ = t;
    if (!fault) rearmed_ = false;
    fault_ = fault;
    fault_reason_ = why;
    update_mode();
    if (steps_ % 100 == 0) publish_status();
  }

  /// Focal length of the fluid from the law's fluid model (eq. 82); 0 (flat) below kFlatRate.
  double focal_now() const {
    const double w = law_.fluid_rate_estimate();
    return std::abs(w) < kFlatRate ? 0.0 : mirror::focal_length(w, env_.mirror.params.g_m_s2);
  }
  double target_focal() const {
    const double f = law_.target_focal_length();
    return std::isfinite(f) ? f : 0.0;
  }
  double focal_error_um() const {
    return target_focal() > 0 && focal_now() > 0 ? (focal_now() - target_focal()) * 1e6 : 0.0;
  }
  double depth_of_focus_um() const {
    return target_focal() > 0 ? env_.mirror.params.depth_of_focus_m(target_focal()) * 1e6 : 0.0;
  }

  void update_mode() {
    using P = mirror::SpinController::Phase;
    lmt_MirrorMode m = mode_;
    if (fault_ && !rearmed_) {
      m = lmt_MIRROR_FAULT;
    } else {
      switch (law_.phase()) {
        case P::kInactive:
        case P::kStopped: m = lmt_MIRROR_STOPPED; break;
        case P::kStopping: m = lmt_MIRROR_SPINNING_DOWN; break;
        case P::kSlewing: m = lmt_MIRROR_SPINNING_UP; break;
        case P::kOnRate: {
          // READY once the focal error has stayed inside the depth of focus for ready_hold_s.
          const bool in = std::abs(focal_error_avg_um_) <= depth_of_focus_um();
          if (!in) in_band_since_.reset();
          else if (!in_band_since_) in_band_since_ = t_;
          m = in_band_since_ && t_ - *in_band_since_ >= ready_hold_s_ ? lmt_MIRROR_READY : lmt_MIRROR_SETTLING;
          break;
        }
      }
    }
    if (m != lmt_MIRROR_READY && m != lmt_MIRROR_SETTLING) in_band_since_.reset();
    if (m != mode_) {
      spdlog::info("mirror {} -> {} (rate {:.6f} rad/s, focal length {:.6f} m, target {:.6f} m)", mode_name(mode_),
                   mode_name(m), omega_, focal_now(), target_focal());
      mode_ = m;
      publish_status();
    }
  }

  void do_focal_length(const Json& args) {
    ObjectReader r(args, "mirror-focal-length");
    const Json& v = r.raw("focal_length_m");
    r.finish();
    if (!v.is_number())
      throw ConfigError("focal_length_m: expected a number of metres, got " + std::string(v.type_name()));
    law_.set_target_focal_length(v.get<double>());  // rejects non-finite, <= 0, beyond the drive
    if (mode_ == lmt_MIRROR_FAULT) rearm();
    spdlog::info("mirror: focal length target {} m ({:.6f} rad/s)", v.get<double>(), law_.target_rate());
    operator_target({false, v.get<double>()});
  }

  void do_stop(const Json& args) {
    ObjectReader(args, "mirror-stop").finish();
    law_.stop();
    if (mode_ == lmt_MIRROR_FAULT) rearm();
    spdlog::info("mirror: controlled spin-down");
    operator_target({true, 0.0});
  }

  /// The plant's mirror watchdog latched while this controller was answering: it stalled for
  /// 50 ms (a loaded host) and runs again. As the axis controller: re-armed by itself, at most
  /// kStallRecoveries times in kStallWindow_s; any other fault stays the operator's.
  void recover_from_stall(const mirror::MirrorMeasurement& m, const std::string& why) {
    if (why.rfind(kWatchdogFault, 0) != 0) return;
    if (!stall_budget_.take()) {
      events_.error("stall_fault", fmt::format("the plant's mirror watchdog latched again ({} recoveries within {} s "
                                               "already): latched until an operator's command",
                                               stall_budget_.used(), stall_budget_.window_s()));
      return;
    }
    rearm();
    events_.warning("recovered", fmt::format("the plant's mirror watchdog latched (this controller gave no valid "
                                             "command for 50 ms: stalled); running again, re-armed ({} of {} within {} "
                                             "s), the target planned again from the measured rate {:.4f} rad/s",
                                             stall_budget_.used(), stall_budget_.count(), stall_budget_.window_s(),
                                             m.w_c_rad_s));
  }

  /// Re-armed after the plant's fault: the drive was held at 0 V, so the law's reference, fluid
  /// model and integral are stale; the next update seeds them from the measured state (the
  /// target kept), so the new target is planned from the measured rate, without a voltage jump.
  void rearm() {
    law_.release();
    rearmed_ = true;
  }

  // ---- the operator's target across a crash (--state-file) ----------------------------------

  void operator_target(const Target& t) {
    if (saved_) spdlog::info("saved target {} superseded by the operator", saved_->describe());
    saved_.reset();
    target_ = t;
    save_target(false);
  }

  /// Writes the current target (atomically: FILE.tmp, then renamed over FILE).
  void save_target(bool ended) {
    if (!state_file_ || !target_) return;
    Json j{{"_doc", "lmt-mirror-controller: the operator's mirror target; a restart after a crash resumes it when the "
                    "plant's mirror watchdog latched (--state-file)"},
           {"target", target_->stopped ? "stopped" : "focal-length"},
           {"ended", ended},
           {"t_ns", clock_.now()}};
    if (!target_->stopped) j["focal_length_m"] = target_->focal_length_m;
    if (const std::string err = save_json_file_atomically(*state_file_, j); !err.empty())
      spdlog::error("--state-file: {}", err);
  }

  /// At start: a saved target that had not ended waits for the first MirrorState.
  void load_saved_target() {
    if (!state_file_ || !std::filesystem::exists(*state_file_)) return;
    const Json j = load_json_file(*state_file_);
    ObjectReader r(j, state_file_->filename().string());
    Target t;
    t.stopped = r.one_of("target", {"focal-length", "stopped"}) == "stopped";
    if (!t.stopped) t.focal_length_m = r.number("focal_length_m", Range::positive());
    const bool ended = r.boolean_or("ended", false);
    (void)r.integer_or("t_ns", 0, std::numeric_limits<std::int64_t>::max(), 0);
    r.finish();
    if (ended) {
      spdlog::info("{}: target {} had ended (a clean stop); nothing to resume", state_file_->string(), t.describe());
      return;
    }
    saved_ = t;
  }

  /// The first MirrorState after a restart with a saved target: resumed only when the plant's
  /// mirror latched its watchdog fault (the previous controller stopped answering, the fluid
  /// coasts). Anything else is the operator's to act on; the saved target is then ended.
  void resume_saved_target(const mirror::MirrorMeasurement& m, bool fault, const std::string& why) {
    const Target t = *saved_;
    saved_.reset();
    if (!fault || why.rfind(kWatchdogFault, 0) != 0) {
      spdlog::info("saved target {} not resumed: the plant's mirror shows {} (rate {:.6f} rad/s); the operator acts",
                   t.describe(), fault ? "the fault '" + why + "'" : std::string("no fault"), m.w_c_rad_s);
      target_ = t;
      save_target(true);
      target_.reset();
      return;
    }
    try {
      if (t.stopped) law_.stop();
      else law_.set_target_focal_length(t.focal_length_m);
    } catch (const ConfigError& e) {
      spdlog::error("saved target {} not resumed: {}; the operator acts", t.describe(), e.what());
      return;
    }
    rearm();
    target_ = t;
    save_target(false);
    events_.info("recovered",
                 fmt::format("restarted after a crash: the plant's mirror had latched '{}' (container at {:.4f} rad/s); "
                             "re-armed and set the saved target {} again ({:.6f} rad/s), planned from the measured rate",
                             why, m.w_c_rad_s, t.describe(), law_.target_rate()));
  }

  void publish_status() {
    lmt_MirrorStatus st{};
    st.mount_id = service::c_str(opts_.mount_id);
    st.t_ns = clock_.now();
    st.state = mode_;
    st.omega_rad_s = omega_;
    st.omega_ref_rad_s = law_.reference().w;
    st.omega_target_rad_s = law_.target_rate();
    st.focal_length_m = focal_now();
    st.focal_length_target_m = target_focal();
    st.focal_error_um = focal_error_avg_um_;
    st.depth_of_focus_um = depth_of_focus_um();
    st.ready = mode_ == lmt_MIRROR_READY;
    st.fault = fault_;
    st.fault_reason = service::c_str(fault_reason_);
    status_writer_.write(st);
  }

  service::DaemonOptions opts_;
  service::ShutdownSignal& shutdown_;
  std::optional<std::filesystem::path> state_file_;
  sim::Environment env_;
  mirror::SpinController law_;
  double ready_hold_s_;
  bool lockstep_;
  service::Bus bus_;
  Clock clock_;
  dds::Reader<lmt_MirrorState> state_reader_;
  dds::Writer<lmt_MirrorCommand> command_writer_;
  dds::Writer<lmt_MirrorStatus> status_writer_;
  service::CommandPort commands_;
  service::EventPort events_;
  dds::GuardCondition guard_;
  dds::WaitSet waitset_;
  dds::ReadCondition state_ready_, command_ready_;
  lmt_MirrorMode mode_ = lmt_MIRROR_STOPPED;
  std::optional<double> in_band_since_;
  double omega_ = 0, t_ = 0;
  double focal_error_avg_um_ = 0;
  bool was_on_rate_ = false;
  bool fault_ = false, rearmed_ = false;
  service::RecoveryBudget stall_budget_{kStallRecoveries, kStallWindow_s};  ///< recoveries from a stall
  std::string fault_reason_;
  std::uint64_t steps_ = 0, bad_ = 0;
  std::optional<Target> target_;  ///< the operator's current target (what --state-file keeps)
  std::optional<Target> saved_;   ///< a saved target not ended, until the first MirrorState
};

}  // namespace

int main(int argc, char** argv) {
  service::ShutdownSignal shutdown;  // first: blocks the signals for every later thread
  return service::run_main(
      "lmt-mirror-controller", "The liquid mirror's spin controller (feedback linearisation of its DC motor).",
      {{"ready-hold", "S", "READY once the focal error stayed inside the depth of focus this long (default 5)"},
       {"state-file", "FILE",
        "keep the operator's target here; a restart after a crash resumes it if the plant's mirror watchdog latched "
        "(not with --scenario)"}},
      argc, argv, [&](const CommandLine& cli, const service::DaemonOptions& o) {
        const double hold = cli.number("ready-hold", Range{0.0, 3600.0, false, false}, 5.0);
        std::optional<std::filesystem::path> state_file;
        if (auto f = cli.str("state-file")) {
          if (o.scenario) throw ConfigError("--state-file: not with --scenario");
          state_file = *f;
        }
        MirrorControllerDaemon d(o, hold, state_file, shutdown);
        return d.run();
      });
}
