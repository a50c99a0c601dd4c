// lmt-mirror-controller: the liquid mirror's spin law on DDS, as a component
// (service/component.hpp). Answers every MirrorState with a MirrorCommand (motor voltage),
// publishes MirrorStatus, and owns the operator commands mirror-focal-length and mirror-stop.
// A DDS adapter over mirror::MirrorSupervisor
// (common/mirror/supervisor.hpp: the modes and their transition table, re-arm, resume, stalls).
//
// --state-file FILE keeps the operator's current target (a focal length, or stopped) across a
// crash: written (atomically) whenever it changes, marked ended by a clean stop (SIGTERM/SIGINT).
// A restarted controller resumes it only when its first MirrorState shows the plant's mirror
// WATCHDOG fault (its fault_code) (Event "recovered"). A watchdog fault while this controller was answering (it
// stalled) is recovered by itself too, at most 3 times in 10 minutes (then "stall_fault").
//
// The answer is computed in the MirrorState data-available listener, on the DDS thread that
// delivered the state (as ddsperf's pong; no other thread is woken on the loop's path); the
// main thread takes the operator commands. A service::LoopGuard keeps the supervisor to one thread
// at a time and never blocks the listener (a co-located plant answers inside our own write).
#include <spdlog/spdlog.h>

#include <filesystem>
#include <mutex>
#include <optional>
#include <vector>

#include "mirror/supervisor.hpp"
#include "bus/bus.hpp"
#include "service/commands.hpp"
#include "service/daemon.hpp"
#include "services/mirror-controller/component.hpp"
#include "service/one_voice.hpp"
#include "service/events.hpp"
#include "service/inlet.hpp"
#include "service/loop_guard.hpp"
#include "service/notify.hpp"
#include "config/scenario.hpp"

using namespace lmt;

namespace {

// supervisor.hpp's MirrorMode is the IDL's, in the same order.
static_assert(static_cast<int>(mirror::MirrorMode::kStopped) == lmt_MIRROR_STOPPED &&
              static_cast<int>(mirror::MirrorMode::kSpinningUp) == lmt_MIRROR_SPINNING_UP &&
              static_cast<int>(mirror::MirrorMode::kSettling) == lmt_MIRROR_SETTLING &&
              static_cast<int>(mirror::MirrorMode::kReady) == lmt_MIRROR_READY &&
              static_cast<int>(mirror::MirrorMode::kSpinningDown) == lmt_MIRROR_SPINNING_DOWN &&
              static_cast<int>(mirror::MirrorMode::kFault) == lmt_MIRROR_FAULT);

static_assert(static_cast<int>(supervisor::FaultCode::watchdog) == lmt_FAULT_WATCHDOG &&
              static_cast<int>(supervisor::FaultCode::stall) == lmt_FAULT_STALL);

class MirrorControllerDaemon final : public service::Component {
 public:
  MirrorControllerDaemon(const service::DaemonOptions& o, double ready_hold_s,
                         std::optional<std::filesystem::path> state_file, service::ShutdownSignal& shutdown)
      : opts_(o),
        shutdown_(shutdown),
        state_file_(std::move(state_file)),
        env_(config::Environment::load(o.config_dir, default_deploy_dir())),
        supervisor_(env_.mirror.params, env_.mirror.control, ready_hold_s),
        lockstep_(o.mode == "lockstep"),
        bus_(o.domain, o.mode == "realtime"),
        clock_(Clock::Source::sim),
        events_(bus_, "lmt-mirror-controller", o.mount_id, clock_),
        state_in_(bus_, dds::qos::loop_state_reader(bus_.realtime), o.mount_id, &events_,
                  {.data = [this] { loop_guard_.notify(); }, .liveliness = {}, .deadline_missed = {}}),
        command_out_(bus_, dds::qos::axis_command_writer(), o.mount_id),
        status_out_(bus_, dds::qos::status(), o.mount_id),
        commands_(bus_, "lmt-mirror-controller", o.mount_id, clock_),
        guard_(bus_.participant),
        waitset_(bus_.participant),
        command_ready_(commands_.reader()) {
    waitset_.attach(command_ready_, 2);
    waitset_.attach(guard_, 3);
    shutdown_.on_signal([this] { guard_.trigger(); }, this);
    commands_.own_long("mirror-focal-length",
                       [this](const std::string& id, const Json& a) { return supervisor_.do_focal_length(a, id); });
    commands_.own("mirror-stop", [this](const Json& a) { supervisor_.do_stop(a); });
  }
  ~MirrorControllerDaemon() override {
    shutdown_.on_signal(nullptr, this);  // the signal thread outlives this object
    std::lock_guard lock(loop_guard_);
    answering_ = false;  // the listener touches nothing more
  }

  void activate() override {
    if (state_file_ && std::filesystem::exists(*state_file_))
      supervisor_.restore(
          mirror::SavedMirrorTarget::from_json(load_json_file(*state_file_), state_file_->filename().string()));
    spdlog::info("lmt-mirror-controller ready: mount '{}', domain {}, mode {}, default focal length {} m{}",
                 opts_.mount_id, opts_.domain, opts_.mode, env_.mirror.params.focal_length_m,
                 supervisor_.resume_pending() ? "; a saved target to resume if the plant's watchdog latched" : "");
    notify_.ready();
  }

  int run() override {
    std::unique_lock lock(loop_guard_);
    answering_ = true;
    take_states();  // the states that came before
    while (!shutdown_.stop_requested()) {
      lock.unlock();
      waitset_.wait(std::chrono::milliseconds(100));
      lock.lock();
      commands_.poll();
      send_acks();
      save();
      notify_.alive();
    }
    answering_ = false;
    return 0;
  }

  void deactivate() override {
    const auto lock = service::stop_answering(loop_guard_, answering_, state_in_);
    publish_status();
    supervisor_.shutdown();  // stopped on purpose: the saved target ends with it
    send_acks();
    save();
    command_out_.end();  // an orderly stop: the plant lets the mirror coast, not a fault
    spdlog::info("lmt-mirror-controller stopped after {} control steps", supervisor_.steps());
  }

 private:
  /// What the MirrorState listener (a DDS thread) leaves to whoever holds loop_guard_: takes the
  /// states and answers them.
  void take_states() {
    if (!answering_) return;  // not yet (run() takes them) or no more
    states_.clear();
    state_in_.take([&](const lmt_MirrorState& s, const dds_sample_info_t&) {
      states_.push_back({s.t_ns, s.seq, {s.omega_rad_s, s.current_a}, s.fault,
                         static_cast<supervisor::FaultCode>(s.fault_code), s.fault_reason,
                         Clock::monotonic_ns()});
    });
    if (!lockstep_ && states_.size() > 1) states_.erase(states_.begin(), states_.end() - 1);  // realtime: newest
    if (states_.empty()) return;
    commands_.poll();
    for (const auto& s : states_) answer(s);
    send_acks();
  }

  /// The open mirror-focal-length's later answers (IN_PROGRESS with its ETA, then its final one).
  void send_acks() {
    for (const auto& a : supervisor_.take_acks())
      commands_.desk().ack(a.command_id, a.state, a.reason, a.expected_duration_s);
  }

  void answer(const mirror::MirrorInput& in) {
    const mirror::MirrorOutput out = supervisor_.step(in);
    if (!out.answered) return;
    clock_.set_sim_time(in.t_ns);
    lmt_MirrorCommand c{};
    c.t_ns = in.t_ns;
    c.seq = in.seq;
    c.voltage_v = out.voltage_v;
    c.clear_fault = out.clear_fault;
    command_out_.write(c);
    for (const auto& e : out.events) {
      using S = mirror::MirrorEvent::Severity;
      if (e.severity == S::kError) events_.error(e.code, e.text);
      else if (e.severity == S::kWarning) events_.warning(e.code, e.text);
      else events_.info(e.code, e.text);
    }
    if (out.publish_status) publish_status();
    save();
  }

  /// Writes what the supervisor asks the state file to hold (atomically: FILE.tmp, then renamed).
  void save() {
    const auto s = supervisor_.take_save();
    if (!s || !state_file_) return;
    if (const std::string err = save_json_file_atomically(*state_file_, s->to_json()); !err.empty())
      spdlog::error("--state-file: {}", err);
  }

  void publish_status() {
    const mirror::MirrorStatusView v = supervisor_.status();
    lmt_MirrorStatus st{};
    st.t_ns = clock_.now();
    st.state = static_cast<lmt_MirrorMode>(v.mode);
    st.omega_rad_s = v.omega_rad_s;
    st.omega_ref_rad_s = v.omega_ref_rad_s;
    st.omega_target_rad_s = v.omega_target_rad_s;
    st.focal_length_m = v.focal_length_m;
    st.focal_length_target_m = v.focal_length_target_m;
    st.focal_error_um = v.focal_error_um;
    st.depth_of_focus_um = v.depth_of_focus_um;
    st.ready = v.ready;
    st.fault = v.fault;
    bus::put(st.fault_reason, v.fault_reason, "MirrorStatus.fault_reason", bus::Oversize::truncate);
    st.fault_code = static_cast<lmt_FaultCode>(v.fault_code);
    st.eta_s = v.eta_s;
    bus::put(st.command, v.command, "MirrorStatus.command", bus::Oversize::truncate);
    status_out_.write(st);
  }

  service::DaemonOptions opts_;
  service::ShutdownSignal& shutdown_;
  service::Notifier::Part notify_{"lmt-mirror-controller"};  ///< systemd: READY=1, WATCHDOG=1 from the loop
  std::optional<std::filesystem::path> state_file_;
  config::Environment env_;
  mirror::MirrorSupervisor supervisor_;
  bool lockstep_;
  bus::Bus bus_;
  Clock clock_;
  /// The supervisor and what it writes through are used by one thread at a time: the
  /// MirrorState listener's or the main thread (loop_guard_; before the listener, which may run
  /// as soon as its reader exists, and outlives it).
  bool answering_ = false;
  service::LoopGuard loop_guard_{[this] { take_states(); }};
  service::EventPort events_;  ///< before the inlet whose voice reports through it
  /// One plant: a second MirrorState writer is never believed (the inlet's voice).
  service::Inlet<lmt_MirrorState> state_in_;
  service::Outlet<lmt_MirrorCommand> command_out_;
  service::Outlet<lmt_MirrorStatus> status_out_;
  service::CommandPort commands_;
  dds::GuardCondition guard_;
  dds::WaitSet waitset_;
  dds::ReadCondition command_ready_;
  std::vector<mirror::MirrorInput> states_;  ///< taken by the listener (kept: no allocation once grown)
};

}  // namespace

service::ComponentSpec lmt::daemons::mirror_controller_component() {
  return {
      "lmt-mirror-controller", "The liquid mirror's spin controller (feedback linearisation of its DC motor).",
      {{"ready-hold", "S", "READY once the focal error stayed inside the depth of focus this long (default 5)"},
       {"state-file", "FILE",
        "keep the operator's target here; a restart after a crash resumes it if the plant's mirror watchdog latched "
        "(not with --scenario)"}},
      [](const CommandLine& cli, const service::DaemonOptions& o,
         service::ShutdownSignal& shutdown) -> std::unique_ptr<service::Component> {
        const double hold = cli.number("ready-hold", Range{0.0, 3600.0, false, false}, 5.0);
        std::optional<std::filesystem::path> state_file;
        if (auto f = cli.str("state-file")) {
          if (o.scenario) throw ConfigError("--state-file: not with --scenario");
          state_file = *f;
        }
        return std::make_unique<MirrorControllerDaemon>(o, hold, state_file, shutdown);
      }};
}
