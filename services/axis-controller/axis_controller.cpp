// lmt-axis-controller: the mount's supervisor (common/supervisor/axis_supervisor.hpp) on DDS, as a component (service/component.hpp).
// AxisState, TrackReference, OperatorCommand and the plant's liveliness go in; AxisCommand,
// ControllerStatus, Event and CommandAck come out; the ephemeris's PointingModelState sets the
// pointing model a slew's sky az/alt go through. Everything it decides is the supervisor's:
// this file only carries it.
//   realtime: answers the newest AxisState; a state the track does not cover yet is held.
//   lockstep: answers every state in order; an answer waits for the reference that covers it.
// The answer is computed in the AxisState data-available listener, on the DDS thread that
// delivered the state (Cyclone's receive thread), as ddsperf's pong answers: no other thread
// is woken on the loop's path. The control thread takes references, operator commands and the
// plant's liveliness, and (lockstep) answers a state that has to wait for its reference, so
// that the receive thread never blocks. A service::LoopGuard keeps the supervisor to one thread
// at a time and never blocks the listener (a co-located plant answers inside our own write).
// A scenario's timeline ("commands") is fed to the supervisor at the step where each command's
// t_s falls, as lmt-sim does. On a clean stop it disposes its AxisCommand instance, so that the
// plant brakes without a fault.
#include <spdlog/spdlog.h>

#include <atomic>
#include <deque>
#include <mutex>
#include <numbers>
#include <optional>

#include "bus/bus.hpp"
#include "bus/codec.hpp"
#include "dds/security.hpp"
#include "service/commands.hpp"
#include "service/daemon.hpp"
#include "services/axis-controller/component.hpp"
#include "service/events.hpp"
#include "service/inlet.hpp"
#include "service/loop_guard.hpp"
#include "service/notify.hpp"
#include "service/one_voice.hpp"
#include "config/assembly.hpp"
#include "supervisor/alarms.hpp"
#include "supervisor/axis_supervisor.hpp"
#include "supervisor/state_continuity.hpp"

using namespace lmt;
namespace sv = lmt::supervisor;

namespace {

/// The encoders' figures the state continuity allows for (a scenario's plant; ideal otherwise).
sv::StateContinuity::Noise encoder_noise(const std::optional<config::Scenario>& s) {
  sv::StateContinuity::Noise n;
  if (!s) return n;
  const auto& e = s->plant.encoder;
  n.position_rad = e.position_noise_rad;
  n.velocity_rad_s = e.velocity_noise_rad_s;
  for (int i = 0; i < 2; ++i) n.quantum_rad[i] = e.counts_per_rev[i] > 0 ? 2 * std::numbers::pi / e.counts_per_rev[i] : 0.0;
  return n;
}

/// The control loop's wait ends within 100 ms; one this long is a stall of this process.
constexpr std::int64_t kOwnStallNs = 400'000'000;

static_assert(static_cast<int>(sv::Mode::idle) == lmt_MODE_IDLE && static_cast<int>(sv::Mode::fault) == lmt_MODE_FAULT,
              "supervisor::Mode follows idl ControllerMode");
static_assert(static_cast<int>(sv::FaultCode::none) == lmt_FAULT_NONE &&
                  static_cast<int>(sv::FaultCode::overaccel) == lmt_FAULT_OVERACCEL &&
                  static_cast<int>(sv::FaultCode::state_jump) == lmt_FAULT_STATE_JUMP,
              "supervisor::FaultCode follows idl FaultCode");
static_assert(static_cast<int>(sv::Severity::error) == lmt_EVENT_ERROR, "supervisor::Severity follows idl");

class AxisControllerDaemon final : public sv::Outputs, public service::Component {
 public:
  AxisControllerDaemon(const service::DaemonOptions& o, service::ShutdownSignal& shutdown)
      : opts_(o),
        shutdown_(shutdown),
        env_(config::Environment::load(o.config_dir, default_deploy_dir())),
        scenario_(o.scenario ? std::optional<config::Scenario>(config::Scenario::load(*o.scenario)) : std::nullopt),
        model_(env_.telescope.params),
        lockstep_(o.mode == "lockstep"),
        bus_(o.domain, o.mode == "realtime"),
        clock_(Clock::Source::sim),
        events_(bus_, "lmt-axis-controller", o.mount_id, clock_),
        state_in_(bus_, dds::qos::loop_state_reader(bus_.realtime), o.mount_id, &events_,
                  {.data = [this] { loop_guard_.notify(); },
                   .liveliness = {},  // the voice keeps it; the control thread reads it
                   .deadline_missed =
                       [this](const dds_requested_deadline_missed_status_t& st) {
                         state_deadline_misses_ = st.total_count;
                         if (st.total_count < 10 || st.total_count % 1000 == 0)
                           spdlog::warn("AxisState deadline (2 ms) missed: {} so far", st.total_count);
                       }}),
        command_out_(bus_, dds::qos::axis_command_writer(), o.mount_id),
        ref_in_(bus_, dds::qos::track_reference_reader(), o.mount_id, &events_),
        status_out_(bus_, dds::qos::status(), o.mount_id),
        model_reader_(bus_.participant, bus_.pointing_model(), dds::qos::pointing_model()),
        commands_(bus_, "lmt-axis-controller", o.mount_id, clock_),
        event_reader_(bus_.participant, bus_.event(), dds::qos::events_reader()),
        alarm_writer_(optional_alarm_writer(bus_)),
        alarms_(o.mount_id),
        supervisor_(config::supervisor_config(env_, scenario_ ? &*scenario_ : nullptr), model_, commands_.desk(), *this),
        continuity_(model_, env_.telescope.limits, scenario_ ? scenario_->step_s : sv::SupervisorConfig{}.step_s,
                    encoder_noise(scenario_), !scenario_ || scenario_->limits),
        guard_(bus_.participant),
        wake_(bus_.participant),
        waitset_(bus_.participant),
        ref_ready_(ref_in_.reader()),
        command_ready_(commands_.reader()),
        model_ready_(model_reader_) {
    waitset_.attach(ref_ready_, 2);
    waitset_.attach(command_ready_, 3);
    waitset_.attach(model_ready_, 6);
    waitset_.attach(guard_, 4);
    waitset_.attach(wake_, 5);
    shutdown_.on_signal([this] { guard_.trigger(); }, this);
    if (lockstep_ && scenario_ && !scenario_->commands.empty()) {
      ack_reader_.emplace(bus_.participant, bus_.command_ack(), dds::qos::command());
    }
    if (scenario_ && !scenario_->limits)
      spdlog::warn("scenario '{}' runs without soft limits (\"limits\": false)", scenario_->name);
    commands_.own("ack_alarm", [this](const Json& a) { do_ack_alarm(a); });
  }

  ~AxisControllerDaemon() override {
    shutdown_.on_signal(nullptr, this);  // the signal thread outlives this object
    std::lock_guard lock(loop_guard_);
    answering_ = false;  // the listener touches nothing more
  }

  void activate() override {
    spdlog::info("lmt-axis-controller ready: mount '{}', domain {}, mode {}, law {}{}", opts_.mount_id, opts_.domain,
                 opts_.mode, supervisor_.bank().active(), scenario_ ? ", scenario " + scenario_->name : std::string());
    notify_.ready();
  }

  int run() override {
    std::unique_lock lock(loop_guard_);
    answering_ = true;
    take_states();  // the states that came before
    while (!shutdown_.stop_requested()) {
      // A state waiting for a timeline's track also looks for its refusal (CommandAck) every 50 ms.
      const auto timeout = std::chrono::milliseconds(awaited_track_ ? 50 : 100);
      lock.unlock();
      const std::int64_t before_ns = Clock::monotonic_ns();
      waitset_.wait(timeout);
      // Far longer than the wait's timeout: this process was held.
      const std::int64_t now_ns = Clock::monotonic_ns();
      lock.lock();
      if (now_ns - before_ns > kOwnStallNs) supervisor_.own_stall(static_cast<double>(now_ns - before_ns) * 1e-9, now_ns);
      events_.flush();
      wake_.clear();
      take_inputs();
      answer_pending();  // lockstep: a state that waits for its reference
      supervisor_.plant_liveliness(state_in_.voice_alive() ? 1 : 0, Clock::monotonic_ns());
      take_alarms();
      notify_.alive();
    }
    answering_ = false;
    return 0;
  }

  void deactivate() override {
    const auto lock = service::stop_answering(loop_guard_, answering_, state_in_);
    status(supervisor_.status());
    command_out_.end();  // an orderly stop: the plant brakes, and it is not a fault
    spdlog::info("lmt-axis-controller stopped after {} control steps, {} law switches, {} AxisState deadline misses",
                 supervisor_.steps(), supervisor_.bank().switches(), state_deadline_misses_.load());
  }

  // ---- supervisor::Outputs ------------------------------------------------------------------

  void event(TimeNs, sv::Severity severity, const std::string& code, const std::string& text) override {
    events_.publish(static_cast<lmt_EventSeverity>(severity), code, text);
  }

  void status(const sv::Status& s) override {
    lmt_ControllerStatus st{};
    st.t_ns = s.t_ns;
    st.mode = static_cast<lmt_ControllerMode>(s.mode);
    bus::put(st.controller, s.controller, "ControllerStatus.controller", bus::Oversize::truncate);
    bus::put(st.target, s.target, "ControllerStatus.target", bus::Oversize::truncate);
    for (int i = 0; i < 2; ++i) {
      st.q[i] = s.q[i];
      st.qd[i] = s.qd[i];
      st.ref[i] = s.ref[i];
      st.err_arcsec[i] = s.err_arcsec[i];
      st.offset_arcsec[i] = s.offset_arcsec[i];
    }
    st.on_target = s.on_target;
    st.fault = s.fault;
    bus::put(st.fault_reason, s.fault_reason, "ControllerStatus.fault_reason", bus::Oversize::truncate);
    st.fault_code = static_cast<lmt_FaultCode>(s.fault_code);
    st.steps = s.steps;
    st.switches = s.switches;
    st.parked = s.parked;
    st.estop = s.estop;
    st.eta_s = s.eta_s;
    bus::put(st.motion_command, s.motion_command, "ControllerStatus.motion_command", bus::Oversize::truncate);
    st.track_id = s.track_id;
    st.pointing_model_id = s.pointing_model_id;
    st.guide_arcsec[0] = s.guide_arcsec[0];
    st.guide_arcsec[1] = s.guide_arcsec[1];
    bus::put(st.pointing_model, s.pointing_model, "ControllerStatus.pointing_model", bus::Oversize::truncate);
    status_out_.write(st);
  }

 private:
  static sv::Measured measured(const lmt_AxisState& s) {
    sv::Measured m;
    m.t_ns = s.t_ns;
    m.seq = s.seq;
    m.x = {{s.q[0], s.q[1]}, {s.qd[0], s.qd[1]}};
    m.fault = s.fault;
    m.fault_code = static_cast<sv::FaultCode>(s.fault_code);
    m.fault_reason = s.fault_reason;
    m.operator_needed = s.operator_needed;
    m.commands_received = s.commands_received;
    m.braked = s.braked;
    return m;
  }

  void take_references() {
    ref_in_.take([this](const lmt_TrackReference& r, const dds_sample_info_t&) {
      sv::TrackSample t;
      t.track_id = r.track_id;
      t.seq = r.seq;
      t.t_ns = r.t_ns;
      t.q = {r.q[0], r.q[1]};
      if (flexure_plant_) t.q += config::static_flexure(*flexure_plant_, t.q);  // as lmt-sim's ClosedLoop
      t.qd = {r.qd[0], r.qd[1]};
      t.qdd = {r.qdd[0], r.qdd[1]};
      t.target = r.target;
      t.last = r.last;
      supervisor_.reference(t);
      if (awaited_track_ && r.track_id >= static_cast<std::uint64_t>(awaited_track_->from_ns)) awaited_track_.reset();
    });
  }

  /// The scenario's timeline commands due at state k (t_s <= k h): this daemon's go to the
  /// supervisor; for a track (lmt-ephemeris's, started at this state's instant) a lockstep
  /// answer waits until its first sample, or its refusal, has arrived, as lmt-sim has it then
  /// (awaited_track_; answer() returns false while it waits).
  void feed_timeline(const sv::Measured& s) {
    if (!scenario_) return;
    const auto& cmds = scenario_->commands;
    while (next_command_ < cmds.size() && cmds[next_command_].t_s <= static_cast<double>(s.seq) * scenario_->step_s) {
      const auto& c = cmds[next_command_++];
      if (commands_.desk().owns(c.name))
        commands_.desk().handle(c.id, sv::CommandDesk::kTimeline, c.name, c.args.dump(), sv::CommandDesk::kTimeline);
      else if (c.name == "track" && lockstep_) awaited_track_ = AwaitedTrack{c.id, s.t_ns};
    }
  }

  /// What the AxisState listener (a DDS thread) leaves to whoever holds loop_guard_: takes the states
  /// and answers them, unless (lockstep) an older one still waits for its reference.
  void take_states() {
    if (!answering_) return;  // not yet (run() takes them) or no more
    state_in_.take([&](const lmt_AxisState& s, const dds_sample_info_t& info) {
      // Cross-checked against its own continuation: a jump brakes the mount at its answer.
      if (auto why = continuity_.judge(static_cast<std::uint64_t>(info.publication_handle), s.seq, {s.q[0], s.q[1]},
                                       {s.qd[0], s.qd[1]}, s.braked))
        state_jump_ = std::move(why);
      pending_.push_back(measured(s));
    });
    // Lockstep answers every state in order; realtime answers only the newest (older answers
    // would be stale by the time they arrive).
    if (!lockstep_ && pending_.size() > 1) pending_.erase(pending_.begin(), pending_.end() - 1);
    if (pending_.empty()) return;
    take_inputs();
    answer_pending();
    if (!pending_.empty()) wake_.trigger();  // the control thread answers it once it can
    supervisor_.plant_liveliness(state_in_.voice_alive() ? 1 : 0, Clock::monotonic_ns());
  }

  /// References and operator commands that have come, before a state is answered.
  void take_inputs() {
    // A track is judged against sim time (begun before this controller started?), so outside
    // a scenario references wait in the reader until the first AxisState has told the time.
    if (scenario_ || seen_state_) take_references();
    commands_.poll();
    take_pointing_model();
    if (awaited_track_) take_acks();
  }

  /// The ephemeris's pointing model in force, for the slews to come (its id then shows in
  /// ControllerStatus, which completes the ephemeris's `pointing-load`). One that does not parse
  /// is refused with an ERROR Event, and the slews keep the model they had.
  void take_pointing_model() {
    model_reader_.take_each([this](const lmt_PointingModelState& s) {
      if (opts_.mount_id != s.mount_id || s.id == supervisor_.pointing_model_id()) return;
      const bus::PointingModelState m = bus::decode(s);
      try {
        std::shared_ptr<const astro::PointingModel> pm;
        if (!m.model.empty())
          pm = std::make_shared<const astro::PointingModel>(astro::PointingModel::parse(m.model, "PointingModelState.model"));
        supervisor_.set_pointing_model(pm, m.id);
        spdlog::info("pointing model {} '{}' ({}): slews on the sky go through it from now on", m.id,
                     pm ? pm->name() : "none", m.source);
      } catch (const ConfigError& e) {
        events_.error("pointing_model_refused",
                      fmt::format("PointingModelState {} from the ephemeris refused, slews keep model '{}': {}", m.id,
                                  supervisor_.status().pointing_model, e.what()));
      }
    });
  }

  /// Answers the pending states in order. One that must wait (lockstep: for a reference, or for
  /// a timeline's track) stays first in line; the control thread retries it when a reference or
  /// a command comes (an acknowledgement: every 50 ms). The DDS thread that delivers them never
  /// waits.
  void answer_pending() {
    while (!pending_.empty() && answer(pending_.front())) pending_.pop_front();
  }

  // ---- the mount's alarm list (supervisor/alarms.hpp) ------------------------------------------

  static std::optional<dds::Writer<lmt_AlarmState>> optional_alarm_writer(bus::Bus& bus) {
    try {
      return std::optional<dds::Writer<lmt_AlarmState>>(std::in_place, bus.participant, bus.alarm_state(),
                                                        dds::qos::alarm_state());
    } catch (const dds::DdsError& e) {
      if (e.code() != DDS_RETCODE_NOT_ALLOWED_BY_SECURITY) throw;
      spdlog::warn("this identity may not write AlarmState (a keystore older than the alarms): no alarm list");
      return std::nullopt;
    }
  }

  /// The Events of this mount, from every daemon (its own too), into the alarm list; on the
  /// control thread (never the 1 kHz answers), as it wakes (every 100 ms at most). Under DDS
  /// Security an Event whose source is not its writer's identity's daemon is refused, as the
  /// clients refuse it. The list is published again every kAlarmRepublishNs, so that a console
  /// that saw an alarm before its mount's first status lists it all the same.
  void take_alarms() {
    event_reader_.take_each_with_info([this](const lmt_Event& e, const dds_sample_info_t& info) {
      if (opts_.mount_id != e.mount_id) return;
      if (const auto why = dds::event_source_refusal(event_reader_.handle(), info.publication_handle, e.source)) {
        if (forged_events_++ % 1000 == 0) spdlog::warn("an Event not taken into the alarm list: {}", *why);
        return;
      }
      publish_alarms(alarms_.event(bus::decode(e), clock_.now()));
    });
    const std::int64_t now = Clock::monotonic_ns();
    if (now - alarms_republished_ns_ >= kAlarmRepublishNs) {  // its own clock: changes never postpone it
      alarms_republished_ns_ = now;
      sv::AlarmBoard::Change all;
      for (const auto& [k, a] : alarms_.alarms()) all.changed.push_back(a);
      publish_alarms(all);
    }
  }

  void publish_alarms(const sv::AlarmBoard::Change& c) {
    if (!alarm_writer_ || c.empty()) return;
    lmt_AlarmState s{};
    for (const auto& a : c.changed) {
      bus::encode(a, s);
      alarm_writer_->write(s);
    }
    for (const auto& a : c.removed) {  // its last state, then gone
      bus::encode(a, s);
      alarm_writer_->write(s);
      alarm_writer_->dispose(s);
      alarm_writer_->unregister(s);
    }
  }

  /// ack_alarm {"source", "code"}: an operator acknowledges a listed alarm; an INFO Event
  /// alarm_acknowledged names who, for the log and the record.
  void do_ack_alarm(const Json& args) {
    ObjectReader r(args, "ack_alarm");
    const std::string source = r.string("source"), code = r.string("code");
    r.finish();
    if (source.size() > 64 || code.size() > 64) throw ConfigError("ack_alarm: source and code are 1 to 64 characters");
    const std::string who = sv::CommandDesk::operator_label(commands_.desk().current_operator());
    const auto c = alarms_.acknowledge(source, code, who, clock_.now());
    publish_alarms(c);
    events_.info("alarm_acknowledged", fmt::format("{} {} acknowledged by {}", source, code, who));
  }

  void take_acks() {
    ack_reader_->take_each([this](const lmt_CommandAck& a) {
      if (awaited_track_ && awaited_track_->command_id == a.command_id &&
          std::string_view(a.sender) == sv::CommandDesk::kTimeline &&
          (a.state == lmt_ACK_REJECTED || a.state == lmt_ACK_FAILED))
        awaited_track_.reset();
    });
  }

  /// Answers state s; false when (lockstep) the answer has to wait for a reference.
  bool answer(const sv::Measured& s) {
    clock_.set_sim_time(s.t_ns);
    seen_state_ = true;
    feed_timeline(s);
    if (awaited_track_) return false;
    if (state_jump_) supervisor_.state_jump(*std::exchange(state_jump_, std::nullopt));
    const auto st = supervisor_.step(s, !lockstep_);
    // Lockstep: the answer waits for the reference that covers this instant.
    if (st.outcome == sv::AxisSupervisor::Outcome::no_reference && lockstep_) return false;
    if (st.outcome != sv::AxisSupervisor::Outcome::answered) return true;
    lmt_AxisCommand c{};
    c.t_ns = st.drive.t_ns;
    c.seq = st.drive.seq;
    c.tau[0] = st.drive.tau[0];
    c.tau[1] = st.drive.tau[1];
    c.enable = st.drive.enable;
    c.clear_fault = st.drive.clear_fault;
    c.estop = st.drive.estop;
    command_out_.write(c);
    return true;
  }

  service::DaemonOptions opts_;
  service::ShutdownSignal& shutdown_;
  service::Notifier::Part notify_{"lmt-axis-controller"};  ///< systemd: READY=1, WATCHDOG=1 from the loop
  config::Environment env_;
  std::optional<config::Scenario> scenario_;
  /// A scenario's plant with a structural mode: the pointing model's static-flexure term from it.
  std::optional<plant::MountPlant> flexure_plant_ =
      scenario_ && scenario_->plant.structure.enabled()
          ? std::optional<plant::MountPlant>(std::in_place, env_.telescope.params, scenario_->plant, model::AxisState{})
          : std::nullopt;
  model::MountModel model_;
  bool lockstep_;
  bus::Bus bus_;
  Clock clock_;
  service::EventPort events_;
  std::atomic<std::uint32_t> state_deadline_misses_{0};  ///< from the listener (a DDS thread)
  /// The supervisor and what it writes through are used by one thread at a time: the AxisState
  /// listener's or the control thread (loop_guard_; before the listener, which may run as soon as its
  /// reader exists, and outlives it).
  bool answering_ = false;
  service::LoopGuard loop_guard_{[this] { take_states(); }};
  /// One plant, one ephemeris: a second is never believed (each inlet's voice).
  service::Inlet<lmt_AxisState> state_in_;
  service::Outlet<lmt_AxisCommand> command_out_;
  service::Inlet<lmt_TrackReference> ref_in_;
  service::Outlet<lmt_ControllerStatus> status_out_;
  dds::Reader<lmt_PointingModelState> model_reader_;
  service::CommandPort commands_;
  dds::Reader<lmt_Event> event_reader_;  ///< the mount's Events: its alarm list
  std::optional<dds::Writer<lmt_AlarmState>> alarm_writer_;  ///< none: DDS Security grants none
  sv::AlarmBoard alarms_;
  static constexpr std::int64_t kAlarmRepublishNs = 5'000'000'000;
  std::int64_t alarms_republished_ns_ = 0;
  std::uint64_t forged_events_ = 0;
  std::optional<dds::Reader<lmt_CommandAck>> ack_reader_;  ///< lockstep timeline: a track refused by lmt-ephemeris
  sv::AxisSupervisor supervisor_;
  sv::StateContinuity continuity_;            ///< the followed AxisState against its own prediction
  std::optional<std::string> state_jump_;     ///< a jump seen, for the next answer
  dds::GuardCondition guard_;
  dds::GuardCondition wake_;  ///< for the control thread: a state waits for its reference (lockstep)
  dds::WaitSet waitset_;
  dds::ReadCondition ref_ready_, command_ready_, model_ready_;
  std::deque<sv::Measured> pending_;  ///< states taken, not answered yet (in order)
  bool seen_state_ = false;
  std::size_t next_command_ = 0;
  struct AwaitedTrack {
    std::string command_id;
    TimeNs from_ns;  ///< the track's id is at least its start instant
  };
  std::optional<AwaitedTrack> awaited_track_;  ///< lockstep: a timeline's track commanded at this state
};

}  // namespace

service::ComponentSpec lmt::daemons::axis_controller_component() {
  return {"lmt-axis-controller", "The axis controller: three control laws, switchable at runtime.", {},
          [](const CommandLine&, const service::DaemonOptions& o, service::ShutdownSignal& shutdown) {
            return std::make_unique<AxisControllerDaemon>(o, shutdown);
          }};
}
