// lmt-plant: the simulated mount as a component (service/component.hpp). Publishes AxisState
// and SimClock every step and applies the newest AxisCommand (zero-order hold).
//   realtime: steps every 1 ms of wall time (clock_nanosleep, absolute: sim time stays on the
//             wall clock; a period that starts a whole period late is an overrun, caught up
//             under control: it waits for its own answer, not for the wall clock); the answer
//             to state k is applied from step k if it arrives within 0.6 ms
//             and before the next period starts (else a deadline miss: the previous torque is
//             held); a command watchdog brakes the axes and raises a fault when no valid command
//             came for 50 ms; deadline misses and latency (state published -> its answer, a full
//             histogram) are reported. A period that starts over 20 ms late is the plant's own
//             stall (held by the host, SIGSTOP): one WARN Event plant_stalled, and the time it
//             was held is not counted against the controller by either watchdog. Nothing on the
//             step thread allocates, logs or writes a
//             file while the loop runs: the state file, the stats file and the percentiles are a
//             background thread's (service::LoopStats). --rt-priority / --rt-cpu / --mlock.
//   lockstep: waits for the answer to state k before integrating k -> k+1 (deterministic).
// The answers are taken in the AxisCommand / MirrorCommand data-available listener, on the DDS
// thread that delivered them (Cyclone's receive thread), as ddsperf's ping takes its pong. In
// realtime no thread is woken on the loop's path: the step thread sleeps (absolute) to the
// answer's deadline and integrates with what came. In lockstep the listener that completes the
// answers to state k integrates k -> k+1, and the step thread publishes state k+1 (a write
// must not block the receive thread). The plant also reads its mount's OperatorCommand itself
// (plant::Interlock: the operator's estop brakes it at once, and only the operator's reset, or a
// re-arming command of the supervisor's table, lets the controller's clear_fault release a
// latch); it answers none of them (the axis controller owns them). The mirror's MirrorCommand
// checks, fault latch and command watchdog are plant::MirrorInterlock's. A service::LoopGuard
// keeps the plant to one thread at a time (the listener's or the step thread) and never blocks a
// listener.
#include <spdlog/spdlog.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstring>
#include <condition_variable>
#include <filesystem>
#include <limits>
#include <mutex>
#include <numbers>
#include <optional>
#include <thread>

#include <time.h>

#include <cerrno>

#include "mirror/drive.hpp"
#include "motion/limits.hpp"
#include "plant/command_watchdog.hpp"
#include "plant/interlock.hpp"
#include "plant/mirror_interlock.hpp"
#include "plant/plant.hpp"
#include "bus/bus.hpp"
#include "service/daemon.hpp"
#include "plant/daemon/component.hpp"
#include "service/events.hpp"
#include "service/inlet.hpp"
#include "service/loop_guard.hpp"
#include "service/loop_stats.hpp"
#include "service/notify.hpp"
#include "service/one_voice.hpp"
#include "config/scenario.hpp"
#include "config/assembly.hpp"
#include "util/clock.hpp"
#include "util/log.hpp"

using namespace lmt;

namespace {

constexpr double kClockPeriodS = 0.01;              // SimClock every 10 ms of sim time
constexpr std::uint64_t kStaleSteps = 10;          // realtime: older answers are not applied
constexpr std::int64_t kPlantStallNs = 20'000'000;      // a period this late: the plant itself was held
constexpr std::int64_t kCatchUpPoll_ns = 20'000;        // catching up: how often a late period looks for its answer
static_assert(static_cast<int>(FaultCode::watchdog) == lmt_FAULT_WATCHDOG &&
                  static_cast<int>(FaultCode::state_jump) == lmt_FAULT_STATE_JUMP,
              "the interlocks' FaultCode follows idl FaultCode");

class PlantDaemon final : public service::Component {
 public:
  PlantDaemon(const service::DaemonOptions& o, std::optional<TimeNs> start,
              std::optional<std::filesystem::path> state_file, std::optional<std::filesystem::path> stats_file,
              service::ShutdownSignal& shutdown)
      : opts_(o),
        shutdown_(shutdown),
        env_(config::Environment::load(o.config_dir, default_deploy_dir())),
        state_file_(std::move(state_file)),
        scenario_(load_scenario(o, start, state_file_, env_)),
        plant_(env_.telescope.params, scenario_.plant, scenario_.x0),
        u_max_(env_.telescope.limits.u_max),
        limits_(env_.telescope.limits),
        bus_(o.domain, o.mode == "realtime"),
        events_(bus_, "lmt-plant", o.mount_id, event_clock_),
        state_out_(bus_, dds::qos::axis_state_writer(bus_.realtime), o.mount_id),
        clock_writer_(bus_.participant, bus_.sim_clock(), dds::qos::in_mount(dds::qos::sim_clock(), "SimClock", o.mount_id)),
        command_in_(bus_, dds::qos::loop_command_reader(bus_.realtime), o.mount_id, &events_,
                    {.data = [this] { loop_guard_.notify(); },
                     .liveliness =
                         [this](service::StreamVoice::Change change, const service::StreamVoice& voice) {
                           if (change == service::StreamVoice::Change::voice_lapsed)
                             events_.warning("controller_lost",
                                             fmt::format("the followed AxisCommand writer {} lost its liveliness "
                                                         "(500 ms); the command watchdog brakes the axes",
                                                         voice.voice_guid()));
                           if (change == service::StreamVoice::Change::voice_alive)
                             spdlog::info("the followed AxisCommand writer is alive");
                         },
                     .deadline_missed = {}}),
        mirror_(env_.mirror.params),
        mirror_out_(bus_, dds::qos::axis_state_writer(bus_.realtime), o.mount_id),
        mirror_in_(bus_, dds::qos::loop_command_reader(bus_.realtime), o.mount_id, &events_,
                   {.data = [this] { loop_guard_.notify(); }, .liveliness = {}, .deadline_missed = {}}),
        operator_listener_(dds::on_data_available([this] { loop_guard_.notify(); })),
        operator_reader_(bus_.participant, bus_.operator_command(), dds::qos::command(), &operator_listener_),
        guard_(bus_.participant),
        waitset_(bus_.participant),
        command_ready_(command_in_.reader()),
        mirror_ready_(mirror_in_.reader()) {
    waitset_.attach(command_ready_, 1);
    waitset_.attach(guard_, 2);
    waitset_.attach(mirror_ready_, 3);
    shutdown_.on_signal([this] { guard_.trigger(); }, this);
    steps_limit_ = o.duration_s ? std::lround(*o.duration_s / scenario_.step_s)
                                : (o.scenario ? scenario_.steps() : -1);
    config::arm_interlock(interlock_, env_, scenario_.limits, scenario_.step_s);
    interlock_.set_time(plant_.t());
    stats_file_ = std::move(stats_file);
    explicit_start_ = start.has_value() || o.scenario.has_value();
    saved_q_[0] = scenario_.x0.q[0];
    saved_q_[1] = scenario_.x0.q[1];
    sim_t_ns_ = scenario_.start;
    // Off the loop's thread: the state file every 100 ms; the windowed percentiles and the stats
    // file once a second.
    if (state_file_) background_.every(std::chrono::milliseconds(100), [this] { save_state(); });
    background_.every(std::chrono::milliseconds(1000), [this] {
      events_.flush();  // the summary of a burst of Events that has ended
      stats_.update_window();
      if (!stats_file_) return;
      if (const std::string err = save_json_file_atomically(*stats_file_, stats_.to_json(sim_t_ns_.load()));
          !err.empty())
        spdlog::error("--stats-file: {}", err);
    });
  }

  ~PlantDaemon() override {
    shutdown_.on_signal(nullptr, this);  // the signal thread outlives this object
    std::lock_guard lock(loop_guard_);
    loop_ = Loop::ended;  // the listeners touch nothing more
  }

  /// Lockstep at most `hz` steps per wall second (0: as fast as the answers come).
  void set_lockstep_rate(double hz) { lockstep_period_ns_ = hz > 0 ? std::llround(1e9 / hz) : 0; }

  void activate() override {
    spdlog::info("lmt-plant ready: mount '{}', domain {}, mode {}, start {}, step {} s{}", opts_.mount_id,
                 opts_.domain, opts_.mode, format_utc_iso8601(scenario_.start, 3), scenario_.step_s,
                 steps_limit_ >= 0 ? fmt::format(", {} steps", steps_limit_) : std::string());
    notify_.ready();
    background_.start();
  }

  int run() override {
    if (opts_.mode == "lockstep") run_lockstep();
    else run_realtime();
    return 0;
  }

  void deactivate() override {
    {
      std::lock_guard lock(loop_guard_);  // the loop has ended: its last states go to the recorder
      state_out_.flush();
      mirror_out_.flush();
    }
    background_.stop();  // its last run writes the state file
    spdlog::info("lmt-plant stopped at step {} (t = {:.3f} s), {} commands, {} rejected, {} deadline misses",
                 plant_.steps(), plant_.t(), commands_, rejected_, deadline_misses_);
  }

 private:
  static config::Scenario load_scenario(const service::DaemonOptions& o, std::optional<TimeNs> start,
                                     const std::optional<std::filesystem::path>& state_file, const config::Environment& env) {
    if (o.scenario) {
      if (start) throw ConfigError("--start: not with --scenario (the scenario gives the start)");
      if (state_file) throw ConfigError("--state-file: not with --scenario (the scenario gives the initial state)");
      config::Scenario s = config::Scenario::load(*o.scenario);
      s.x0 = config::initial_state(s, env);  // "start_on_track": on the track at t = 0, as lmt-sim starts it
      return s;
    }
    // No scenario: start now (or at --start), the ideal plant, at rest at q = (0, 0) or where the
    // state file says the axes were (the mount does not move while its daemon is down).
    config::Scenario s;
    s.name = "operator";
    s.start = start ? *start : Clock::wall_now() / 1'000'000 * 1'000'000;
    s.duration_s = 0;
    if (state_file && std::filesystem::exists(*state_file)) {
      const Json saved_json = load_json_file(*state_file);
      ObjectReader r(saved_json, state_file->filename().string());
      const auto q = r.numbers("q_rad", 2, Range::closed(-4 * std::numbers::pi, 4 * std::numbers::pi));
      const TimeNs saved = r.integer("t_ns", 0, std::numeric_limits<std::int64_t>::max());
      r.finish();
      s.x0.q = {q[0], q[1]};
      spdlog::info("axes at q = ({:.6f}, {:.6f}) deg, from {} (saved at {}), at rest", q[0] * 180 / std::numbers::pi,
                   q[1] * 180 / std::numbers::pi, state_file->string(), format_utc_iso8601(saved, 3));
    }
    return s;
  }

  /// Where the axes are, for a restart of this daemon: written (atomically) every 100 ms by the
  /// background thread, from what the step thread left in saved_q_ / sim_t_ns_.
  void save_state() {
    if (!state_file_) return;
    const Json j{{"_doc", "lmt-plant: the axes' position when last saved (every 100 ms); read at start"},
                 {"q_rad", {saved_q_[0].load(std::memory_order_relaxed), saved_q_[1].load(std::memory_order_relaxed)}},
                 {"t_ns", sim_t_ns_.load(std::memory_order_relaxed)}};
    if (const std::string err = save_json_file_atomically(*state_file_, j); !err.empty())
      spdlog::error("--state-file: {}", err);
  }

  TimeNs now_ns() const { return scenario_.start + seconds_to_ns(plant_.t()); }

  /// Validates a command; returns false (and says why, rate-limited) when it must not be applied.
  bool valid(const lmt_AxisCommand& c) {
    for (int i = 0; i < 2; ++i) {
      if (!std::isfinite(c.tau[i]) || std::abs(c.tau[i]) > u_max_[i] * (1 + 1e-12)) {
        ++rejected_;
        if (rejected_ < 10 || rejected_ % 1000 == 0)
          spdlog::warn("AxisCommand seq {}: tau[{}] = {} rejected: allowed finite, |tau| <= {} N m ({} rejected)",
                       c.seq, i, c.tau[i], u_max_[i], rejected_);
        return false;
      }
    }
    return true;
  }

  void publish_state() {
    // One measurement per step (the encoders' noise is drawn once): a republished state is the same.
    if (measured_step_ != plant_.steps()) {
      measured_ = plant_.measure();
      measured_step_ = plant_.steps();
    }
    const model::AxisState& m = measured_;
    lmt_AxisState s{};
    s.t_ns = now_ns();
    s.seq = static_cast<std::uint64_t>(plant_.steps());
    for (int i = 0; i < 2; ++i) {
      s.q[i] = m.q[i];
      s.qd[i] = m.qd[i];
      s.tau_applied[i] = interlock_.torque()[i];
      s.q_tube[i] = plant_.true_state().q[i];  // the optics (tube side of a structural mode)
    }
    s.braked = interlock_.braked();
    s.fault = interlock_.fault().latched();
    bus::put(s.fault_reason, interlock_.fault().reason, "AxisState.fault_reason", bus::Oversize::truncate);
    s.fault_code = static_cast<lmt_FaultCode>(interlock_.fault().code);
    s.operator_needed = interlock_.fault().operator_needed;
    s.commands_received = commands_;
    s.deadline_misses = deadline_misses_;
    const auto w = stats_.latency_window();
    s.latency_us_p50 = w.p50;
    s.latency_us_p99 = w.p99;
    s.latency_us_p999 = w.p999;
    s.latency_us_max = w.max;
    s.overruns = stats_.overruns();
    state_out_.write(s);
    // SimClock every kClockPeriodS of sim time, not every step: its readers (the ephemeris,
    // lmtctl, the web console, the INDI driver) need "now" to a few ms, and a per-step clock cost
    // each of them a wake-up per step (in lockstep the ephemeris spent 7.7-10.7 us of CPU per
    // step on it; tests/bench/README.md, rows 16a/16b). The controllers take their time from
    // AxisState.t_ns. Also after a jump back (a republished or restarted sequence).
    if (!last_clock_step_ || s.seq < *last_clock_step_ || s.seq - *last_clock_step_ >= clock_every_) {
      lmt_SimClock c{};
      static_assert(sizeof c.mount_id == sizeof s.mount_id);
      std::memcpy(c.mount_id, s.mount_id, sizeof c.mount_id);
      c.t_ns = s.t_ns;
      c.step = s.seq;
      c.step_s = scenario_.step_s;
      clock_writer_.write(c);
      last_clock_step_ = s.seq;
    }
    publish_mirror_state();
  }

  void publish_mirror_state() {
    if (mirror_measured_step_ != plant_.steps()) {
      mirror_measured_ = mirror_.measure();
      mirror_measured_step_ = plant_.steps();
    }
    lmt_MirrorState ms{};
    ms.t_ns = now_ns();
    ms.seq = static_cast<std::uint64_t>(plant_.steps());
    ms.omega_rad_s = mirror_measured_.w_c_rad_s;
    ms.current_a = mirror_measured_.i_a;
    ms.voltage_applied = mirror_.applied_voltage();
    ms.fault = mirror_interlock_.fault().latched();
    bus::put(ms.fault_reason, mirror_interlock_.fault().reason, "MirrorState.fault_reason",
                 bus::Oversize::truncate);
    ms.fault_code = static_cast<lmt_FaultCode>(mirror_interlock_.fault().code);
    mirror_out_.write(ms);
  }

  /// Takes mirror commands; applies the newest valid one answering a state <= k. Returns true
  /// when one answers state k itself.
  bool take_mirror_commands(std::uint64_t k) {
    bool answered = false;
    mirror_in_.take(
        [&](const lmt_MirrorCommand& c, const dds_sample_info_t&) {
          answered =
              mirror_interlock_.command({c.seq, c.voltage_v, c.clear_fault}, k, Clock::monotonic_ns()).answered ||
              answered;
        },
        [&](const lmt_MirrorCommand&, const dds_sample_info_t&, bool by_voice) {
          if (by_voice) publish(mirror_interlock_.controller_stopped());
        });
    return answered;
  }

  /// Lockstep waits for the mirror controller's answer only while one is matched and alive: a
  /// killed one loses its writer's 500 ms liveliness long before its participant's lease ends.
  bool mirror_controller_alive() const {
    if (mirror_in_.reader().matched() == 0) return false;
    dds_liveliness_changed_status_t st{};
    if (dds_get_liveliness_changed_status(mirror_in_.reader().handle(), &st) < 0) return true;
    return st.alive_count > 0;
  }

  void apply(const lmt_AxisCommand& c, dds_instance_handle_t writer) {
    if (writer != controller_handle_) {  // rare: a (new) voice; its GUID names it in the Events
      controller_handle_ = writer;
      interlock_.set_controller("AxisCommand writer " + dds::writer_guid(command_in_.reader().handle(), writer));
    }
    report(interlock_.apply({{c.tau[0], c.tau[1]}, c.enable, c.clear_fault, c.estop}));
  }

  /// The operator's commands to this mount, as the drive hears them itself: estop brakes and
  /// latches; reset (and the supervisor's re-arming commands) re-arm a latch. A command whose
  /// arguments its owner would refuse does nothing here either. No CommandAck: the axis
  /// controller owns them.
  void take_operator_commands() {
    operator_reader_.take_each_with_info([&](const lmt_OperatorCommand& c, const dds_sample_info_t& info) {
      if (opts_.mount_id != c.mount_id) return;
      std::string why;
      const auto action = config::drive_action(c.name, c.args, env_, why);
      if (!why.empty()) {
        spdlog::warn("OperatorCommand '{}' ({}): not for the drive: {}", bounded(c.name, 64),
                     bounded(c.command_id, 64), why);
        return;
      }
      if (action == plant::OperatorAction::none) return;
      const bool was_braked = interlock_.braked();
      report(interlock_.operator_command(
          action, config::operator_label(c.name, c.command_id,
                                      dds::writer_guid(operator_reader_.handle(), info.publication_handle) +
                                          ", operator " +
                                          supervisor::CommandDesk::operator_label(c.operator_name))));
      if (action == plant::OperatorAction::estop)
        spdlog::info("estop latency: command written -> drive braked {:.3f} ms (braked before: {})",
                     static_cast<double>(dds_time() - info.source_timestamp) * 1e-6, was_braked);
    });
  }

  /// A scenario's timeline, as the drive hears it: the commands due at state k (t_s <= k h), as
  /// lmt-sim's ClosedLoop feeds them to its interlock.
  void feed_timeline(std::uint64_t k) {
    const auto& cmds = scenario_.commands;
    while (next_command_ < cmds.size() && cmds[next_command_].t_s <= static_cast<double>(k) * scenario_.step_s) {
      const auto& c = cmds[next_command_++];
      std::string why;
      report(interlock_.operator_command(config::drive_action(c.name, c.args.dump(), env_, why),
                                         config::operator_label(c.name, c.id, supervisor::CommandDesk::kTimeline)));
    }
  }

  /// The axis controller disposed its instance: it stopped in order, and says so.
  /// Only the followed controller's dispose counts (another writer's is refused and reported).
  void controller_stopped(const lmt_AxisCommand&, const dds_sample_info_t&, bool by_voice) {
    if (by_voice) report(interlock_.controller_stopped());
  }

  /// An Event of the interlock, stamped with the plant's sim time.
  void report(const std::optional<plant::InterlockEvent>& e) {
    if (!e) return;
    spdlog::info("interlock at step {}: {}", plant_.steps(), e->code);
    publish(e);
  }
  /// An Event of an interlock (the axes' or the mirror's), stamped with the plant's sim time.
  void publish(const std::optional<plant::InterlockEvent>& e) {
    if (!e) return;
    event_clock_.set_sim_time(now_ns());
    switch (e->level) {
      case plant::InterlockEvent::Level::error: events_.error(e->code, e->text); break;
      case plant::InterlockEvent::Level::warning: events_.warning(e->code, e->text); break;
      case plant::InterlockEvent::Level::info: events_.info(e->code, e->text); break;
    }
  }

  void step() {
    mirror_.step(mirror_interlock_.voltage(), scenario_.step_s);
    if (interlock_.braked()) {
      plant_.step_braked();
    } else {
      plant_.step(interlock_.torque());
      const model::AxisState& x = plant_.true_state();
      report(interlock_.check_end_stops(x.q, x.qd));
      report(interlock_.check_envelope(x.qd));
    }
    interlock_.set_time(plant_.t());
    stats_.add_step();
    const model::AxisState& x = plant_.true_state();
    saved_q_[0].store(x.q[0], std::memory_order_relaxed);
    saved_q_[1].store(x.q[1], std::memory_order_relaxed);
    sim_t_ns_.store(now_ns(), std::memory_order_relaxed);
  }

  bool done() const { return steps_limit_ >= 0 && plant_.steps() >= steps_limit_; }

  void wait_for_peers() {
    // A lockstep run starts when the controller listens to the states and answers them.
    while (!shutdown_.stop_requested() && (state_out_.writer().matched() == 0 || command_in_.reader().matched() == 0)) {
      waitset_.wait(std::chrono::milliseconds(20));
      notify_.alive();
    }
  }

  /// What the answers' listener (a DDS thread) leaves to whoever holds loop_guard_.
  void take_answers() {
    if (loop_ == Loop::realtime || loop_ == Loop::lockstep) take_operator_commands();
    if (loop_ == Loop::realtime) take_answers_realtime();
    else if (loop_ == Loop::lockstep) lockstep_take();
  }

  /// Lockstep, with loop_guard_ held: takes the answers to state k; once both are in (the mirror's only
  /// while a mirror controller is alive), integrates k -> k+1 and publishes state k+1.
  void lockstep_take() {
    const auto k = static_cast<std::uint64_t>(plant_.steps());
    feed_timeline(k);
    command_in_.take([&](const lmt_AxisCommand& c, const dds_sample_info_t& info) {
      if (c.seq != k) return;
      ++commands_;
      record_latency(k, c.seq, info);
      if (valid(c)) apply(c, info.publication_handle);
      answered_ = true;
    }, [&](const lmt_AxisCommand& key, const dds_sample_info_t& info, bool by_voice) {
      controller_stopped(key, info, by_voice);
    });
    if (take_mirror_commands(k) || !mirror_controller_alive()) mirror_answered_ = true;
    if (!(answered_ && mirror_answered_)) return;
    publish(mirror_interlock_.check_watchdog_lockstep(k));
    step();
    answered_ = mirror_answered_ = false;
    if (done() || shutdown_.stop_requested()) {
      loop_ = Loop::ended;
      return;
    }
    // The step thread publishes state k+1: a write may block (Cyclone throttles a writer whose
    // readers, e.g. a recorder, lag), and the receive thread is the one that would process their
    // acknowledgements. (Its own lock, not loop_guard_: this runs with loop_guard_ held.)
    {
      std::lock_guard lock(publish_mutex_);
      publish_due_ = true;
    }
    publish_cv_.notify_one();
  }

  /// Lockstep, with loop_guard_ held: publishes state k and waits for its answers.
  void lockstep_publish() {
    mark_published(static_cast<std::uint64_t>(plant_.steps()));
    publish_state();
    answered_ = false;
    mirror_answered_ = !mirror_controller_alive();  // no mirror controller: nothing to wait for
    last_publish_ns_ = Clock::monotonic_ns();
  }

  /// Lockstep with a rate: sleeps until this state's slot (t0 + n / rate, never reset, so a late
  /// step is caught up and the mean rate holds). The run stays deterministic: only when a state
  /// is published changes, not what is in it.
  void pace_lockstep() {
    if (lockstep_period_ns_ == 0) return;
    const std::int64_t now = Clock::monotonic_ns();
    if (paced_ == 0) pace_t0_ns_ = now;
    const std::int64_t slot = pace_t0_ns_ + static_cast<std::int64_t>(++paced_) * lockstep_period_ns_;
    if (slot > now) std::this_thread::sleep_for(std::chrono::nanoseconds(slot - now));
  }

  void run_lockstep() {
    wait_for_peers();
    {
      std::lock_guard lock(loop_guard_);
      if (!shutdown_.stop_requested() && !done()) {
        loop_ = Loop::lockstep;
        lockstep_publish();
        lockstep_take();  // answers that came before the listener was looked at
      }
    }
    // The listener integrates; this thread publishes each next state, republishes one that no
    // answer came to for 500 ms (e.g. a controller restarted and missed it) and sees the run end.
    while (!shutdown_.stop_requested()) {
      bool due = false;
      {
        std::unique_lock lock(publish_mutex_);
        publish_cv_.wait_for(lock, std::chrono::milliseconds(100), [this] { return publish_due_; });
        due = std::exchange(publish_due_, false);
      }
      if (due) pace_lockstep();
      std::lock_guard lock(loop_guard_);
      notify_.alive();
      if (loop_ != Loop::lockstep) break;
      if (due) {
        lockstep_publish();
        continue;
      }
      lockstep_take();  // a mirror controller that died is waited for no more
      if (loop_ == Loop::lockstep && Clock::monotonic_ns() - last_publish_ns_ > 500'000'000) {
        if (answered_) publish_mirror_state();  // a mirror controller restarted and missed it
        else publish_state();                   // e.g. a controller restarted and missed it
        last_publish_ns_ = Clock::monotonic_ns();
      }
    }
    {
      std::lock_guard lock(loop_guard_);
      loop_ = Loop::ended;
    }
    report_until_stopped();
  }

  /// Marks state k published now (for its answer's latency).
  void mark_published(std::uint64_t k) {
    published_[k % published_.size()] = Clock::monotonic_ns();
    published_wall_[k % published_.size()] = dds_time();
  }
  /// The latency of an answer to state `seq` taken now, while the plant is at step k; and per
  /// hop, on the wall clock the writer stamps (one host): state published -> the controller
  /// wrote its answer; that write -> taken here.
  void record_latency(std::uint64_t k, std::uint64_t seq, const dds_sample_info_t& info) {
    if (k - seq >= published_.size()) return;
    const std::size_t slot = seq % published_.size();
    stats_.record_latency_ns(Clock::monotonic_ns() - published_[slot]);
    stats_.record_hop_ns(0, info.source_timestamp - published_wall_[slot]);
    stats_.record_hop_ns(1, dds_time() - info.source_timestamp);
  }

  /// Sleeps until the absolute CLOCK_MONOTONIC instant t_ns (steady_clock's clock).
  static void sleep_until_ns(std::int64_t t_ns) {
    const timespec ts{static_cast<time_t>(t_ns / 1'000'000'000), static_cast<long>(t_ns % 1'000'000'000)};
    while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) == EINTR) {
    }
  }

  void run_realtime() {
    // Each period k, scheduled at t0 + k h on CLOCK_MONOTONIC: publish state k, wait for the
    // command answering it until 0.6 h after the publication but never past the next period's
    // start, apply the newest valid command (zero-order hold), integrate, sleep (absolute) to
    // the next period. A late answer is a deadline miss (the previous torque is held). A period
    // that starts a whole period late is an overrun: it waits only for its own answer (never
    // for the wall clock), so the loop catches up at the pace the controller answers, each
    // period under its own command, and sim time t0 + k h never slips against the wall clock.
    const std::int64_t period_ns = seconds_to_ns(scenario_.step_s);
    const std::int64_t budget_ns = seconds_to_ns(0.6 * scenario_.step_s);
    // Realtime only: a lockstep plant never sleeps, and at SCHED_FIFO it would starve every
    // normal thread on 2 cores (the recorder lost samples, lmtctl got no status: measured).
    spdlog::info("step thread: {}", service::apply_realtime(opts_.realtime, "lmt-plant-step"));
    std::int64_t next_ns = Clock::monotonic_ns();
    if (!explicit_start_) {
      // Sim time is UTC: period 0 is scheduled at the start instant on the wall clock (the time
      // taken to start up is caught up at once).
      next_ns += std::max<std::int64_t>(scenario_.start - Clock::wall_now(), -1'000'000'000);
    }
    std::unique_lock lock(loop_guard_);
    rt_watchdog_ = plant::CommandWatchdog(Clock::monotonic_ns());  // from now
    loop_ = Loop::realtime;
    while (!shutdown_.stop_requested() && !done()) {
      const auto k = static_cast<std::uint64_t>(plant_.steps());
      const std::int64_t t_pub = Clock::monotonic_ns();
      notify_.alive(t_pub);
      const bool on_time = t_pub - next_ns < period_ns / 2;
      stats_.record_start_lateness_ns(t_pub - next_ns);
      if (t_pub - next_ns >= period_ns) stats_.add_overrun();
      plant_stall(t_pub - next_ns, on_time);
      answered_ = false;
      mark_published(k);
      publish_state();
      take_answers_realtime();  // late answers to older states, taken before the listener saw them
      if (t_pub - next_ns >= period_ns) {
        // Behind (the plant itself was held): the late periods are caught up under control, each
        // waiting for its own answer (up to the budget), at the pace the controller answers, as
        // the mount would have been commanded had the simulator not been held. Integrated at
        // once, they held one torque over the whole stall with no watchdog (the stall is the
        // plant's own) and then applied answers to states up to 10 steps old: NBC-STSM's
        // dead-beat step tripped OVERACCEL 2-5 ms after such a catch-up (measured).
        const std::int64_t deadline = t_pub + budget_ns;
        while (!answered_ && Clock::monotonic_ns() < deadline) {
          lock.unlock();
          sleep_until_ns(std::min(deadline, Clock::monotonic_ns() + kCatchUpPoll_ns));
          lock.lock();
        }
      } else {
        // The listener takes the answer meanwhile; the step thread wakes only at the deadline.
        const std::int64_t deadline = std::min(t_pub + budget_ns, next_ns + period_ns);
        if (!answered_ && Clock::monotonic_ns() < deadline) {
          lock.unlock();
          sleep_until_ns(deadline);
          lock.lock();
          plant_stall(Clock::monotonic_ns() - deadline, false);  // held in its sleep: before the watchdog looks
        }
      }
      if (!answered_) {
        ++deadline_misses_;
        stats_.add_miss();
      }
      // Both watchdogs look at one instant, and a hold of the plant before it (SIGSTOP after the
      // answer's deadline was checked: measured, a watchdog trip blamed on the controller) is
      // seen as the plant's own stall first.
      const std::int64_t now = Clock::monotonic_ns();
      plant_stall(now - (next_ns + period_ns), false);
      rt_watchdog_.period(on_time);
      if (!interlock_.braked() && rt_watchdog_.expired(now, period_ns))
        report(interlock_.watchdog(fmt::format("no valid AxisCommand for 50 ms (last applied seq {})", applied_seq_)));
      publish(mirror_interlock_.check_watchdog(on_time, now, period_ns));
      step();
      next_ns += period_ns;
      if (Clock::monotonic_ns() < next_ns) {
        lock.unlock();
        sleep_until_ns(next_ns);
        stats_.record_wakeup_ns(Clock::monotonic_ns() - next_ns);
        lock.lock();
      }
    }
    loop_ = Loop::ended;
    lock.unlock();
    report_until_stopped();
  }

  /// Realtime, with loop_guard_ held: takes the commands that came and applies the newest valid one
  /// answering a state <= k (not older than 10 steps); answered_ once one answers state k.
  void take_answers_realtime() {
    const auto k = static_cast<std::uint64_t>(plant_.steps());
    take_operator_commands();
    feed_timeline(k);
    command_in_.take([&](const lmt_AxisCommand& c, const dds_sample_info_t& info) {
      if (c.seq > k) return;
      ++commands_;
      record_latency(k, c.seq, info);
      if (!valid(c) || c.seq < applied_seq_) return;
      if (k - c.seq > kStaleSteps) return;  // an answer to a state over 10 ms old is not applied
      rt_watchdog_.valid(Clock::monotonic_ns());
      applied_seq_ = c.seq;
      answered_ = answered_ || c.seq == k;
      apply(c, info.publication_handle);
    }, [&](const lmt_AxisCommand& key, const dds_sample_info_t& info, bool by_voice) {
      controller_stopped(key, info, by_voice);
    });
    take_mirror_commands(k);
  }

  /// Realtime, each period: a start `late_ns` late beyond kPlantStallNs is the plant's own stall.
  /// The time it was held is not the controllers' (both watchdogs are moved on by it, once per
  /// stall), and when the loop has caught up (on time again) one WARN Event says so. It is no
  /// trip: nothing latches, and no escalation counts it.
  /// (Also after the sleep to the answer's deadline, with on_time false: a stall there is seen
  /// before the watchdog's check of the same period.)
  void plant_stall(std::int64_t late_ns, bool on_time) {
    if (!caught_up_once_) {  // the start-up's catch-up (period 0 is scheduled at the start instant)
      caught_up_once_ = on_time;
      return;
    }
    if (late_ns > kPlantStallNs && stalled_ns_ == 0) {
      spdlog::info("own stall: the step thread ran {:.3f} s late", static_cast<double>(late_ns) * 1e-9);
      stalled_ns_ = late_ns;
      rt_watchdog_.plant_stalled(late_ns);
      mirror_interlock_.plant_stalled(late_ns);
    } else if (on_time && stalled_ns_ > 0) {
      event_clock_.set_sim_time(now_ns());
      events_.warning("plant_stalled",
                      fmt::format("lmt-plant's step thread ran {:.3f} s late (the plant itself held: host overload, "
                                  "SIGSTOP) and has caught up; its own stall, not the controller's: no watchdog "
                                  "trip, nothing latched",
                                  static_cast<double>(stalled_ns_) * 1e-9));
      stalled_ns_ = 0;
    }
  }

  void report_until_stopped() {
    if (shutdown_.stop_requested()) return;
    spdlog::info("run complete at step {} (t = {:.3f} s); reporting the final state until stopped", plant_.steps(),
                 plant_.t());
    // Every 100 ms: the waitset wakes on each answer the controller sends, which must not make
    // this loop republish at the rate the controller answers.
    auto next = std::chrono::steady_clock::now();
    while (!shutdown_.stop_requested()) {
      if (std::chrono::steady_clock::now() >= next) {
        publish_state();
        next = std::chrono::steady_clock::now() + std::chrono::milliseconds(100);
      }
      waitset_.wait(std::max(std::chrono::nanoseconds(0), std::chrono::duration_cast<std::chrono::nanoseconds>(
                                                               next - std::chrono::steady_clock::now())));
      command_in_.reader().take_each([](const lmt_AxisCommand&) {});
      mirror_in_.reader().take_each([](const lmt_MirrorCommand&) {});
      notify_.alive();
    }
  }

  service::DaemonOptions opts_;
  service::ShutdownSignal& shutdown_;
  config::Environment env_;
  std::optional<std::filesystem::path> state_file_;
  config::Scenario scenario_;
  plant::MountPlant plant_;
  Eigen::Vector2d u_max_;
  motion::SoftLimits limits_;  ///< where the hard end-stops are
  bus::Bus bus_;
  Clock event_clock_{Clock::Source::sim};  ///< the sim time events are stamped with
  service::EventPort events_;              ///< before the listener that publishes through it
  service::Outlet<lmt_AxisState> state_out_;
  dds::Writer<lmt_SimClock> clock_writer_;
  /// SimClock's period in steps (kClockPeriodS / step, at least 1) and the step it last carried (none yet).
  const std::uint64_t clock_every_ =
      std::max<std::uint64_t>(1, static_cast<std::uint64_t>(std::llround(kClockPeriodS / scenario_.step_s)));
  std::optional<std::uint64_t> last_clock_step_;
  /// The loop's state is used by the step thread and the answers' listener, one at a time
  /// (loop_guard_; before the listeners, which may run as soon as their readers exist, and
  /// outlive them).
  enum class Loop { not_yet, realtime, lockstep, ended } loop_ = Loop::not_yet;  ///< whose answers the listener takes
  service::LoopGuard loop_guard_{[this] { take_answers(); }};
  /// Only the mount's own controllers drive it: one voice per stream (each inlet's).
  service::Inlet<lmt_AxisCommand> command_in_;
  mirror::MirrorDrive mirror_;
  service::Outlet<lmt_MirrorState> mirror_out_;
  service::Inlet<lmt_MirrorCommand> mirror_in_;
  dds::Listener operator_listener_;  ///< before the reader it is attached to
  dds::Reader<lmt_OperatorCommand> operator_reader_;  ///< the operator's estop and re-arm, heard by the drive itself
  dds::GuardCondition guard_;
  dds::WaitSet waitset_;
  dds::ReadCondition command_ready_, mirror_ready_;
  /// The mirror's fault latch and command watchdog (realtime: older answers are not applied).
  plant::MirrorInterlock mirror_interlock_{{.v_max = env_.mirror.params.V_max_v,
                                            .step_s = scenario_.step_s,
                                            .stale_steps = opts_.mode == "realtime" ? std::optional(kStaleSteps)
                                                                                    : std::nullopt}};
  mirror::MirrorMeasurement mirror_measured_;
  long mirror_measured_step_ = -1;
  long steps_limit_ = -1;
  plant::Interlock interlock_{!opts_.scenario};  ///< a scenario run starts moving at once; otherwise brakes on until commanded
  std::uint64_t commands_ = 0, rejected_ = 0, deadline_misses_ = 0;
  model::AxisState measured_;
  long measured_step_ = -1;
  std::array<std::int64_t, 4096> published_{};       ///< monotonic ns each state was published
  std::array<dds_time_t, 4096> published_wall_{};     ///< the same on the wall clock (per-hop figures)
  bool explicit_start_ = false;                       ///< --start or a scenario: sim time is not UTC
  std::array<std::atomic<double>, 2> saved_q_{};      ///< for the state file (background thread)
  std::optional<std::filesystem::path> stats_file_;
  std::int64_t lockstep_period_ns_ = 0;  ///< --lockstep-rate: the least wall time per step (0: none)
  std::int64_t pace_t0_ns_ = 0;          ///< the first paced step's wall time
  std::uint64_t paced_ = 0;              ///< steps paced since
  service::LoopStats stats_;
  std::atomic<std::int64_t> sim_t_ns_{0};  ///< for the background thread
  bool answered_ = false;         ///< the answer to the current state came
  bool mirror_answered_ = false;  ///< lockstep: the mirror's too (or no mirror controller is alive)
  std::int64_t last_publish_ns_ = 0;
  std::mutex publish_mutex_;  ///< lockstep: the listener hands the next state's publication to the step thread
  std::condition_variable publish_cv_;
  bool publish_due_ = false;
  plant::CommandWatchdog rt_watchdog_{Clock::monotonic_ns()};  ///< realtime
  std::int64_t stalled_ns_ = 0;    ///< realtime: the plant's own stall in progress (how late it started)
  bool caught_up_once_ = false;    ///< realtime: on time once since the loop started
  dds_instance_handle_t controller_handle_ = 0;  ///< the AxisCommand writer the interlock names
  std::size_t next_command_ = 0;   ///< a scenario's timeline: the next command the drive hears
  std::uint64_t applied_seq_ = 0;  ///< realtime: the newest answer applied
  service::Notifier::Part notify_{"lmt-plant"};  ///< systemd: READY=1, WATCHDOG=1 from the loop
  service::Background background_;          ///< last: stopped before anything it reads goes
};

}  // namespace

service::ComponentSpec lmt::daemons::plant_component() {
  return {
      "lmt-plant", "The simulated telescope mount on DDS.",
      {{"start", "UTC", "sim time starts at this instant, e.g. 2023-03-02T04:00:00Z (default: now)"},
       {"state-file", "FILE", "keep the axes' position here (every 100 ms) and start from it (not with --scenario)"},
       {"stats-file", "FILE", "write the loop's counters and latency histograms here once a second (JSON)"},
       {"lockstep-rate", "HZ",
        "lockstep: at most HZ steps per wall second, e.g. 1000 for sim time at the wall's pace (default 0: as fast "
        "as the answers come)"}},
      [](const CommandLine& cli, const service::DaemonOptions& o,
         service::ShutdownSignal& shutdown) -> std::unique_ptr<service::Component> {
        std::optional<TimeNs> start;
        if (auto s = cli.str("start")) {
          try {
            start = parse_utc_iso8601(*s);
          } catch (const std::invalid_argument& e) {
            throw ConfigError(std::string("--start: ") + e.what());
          }
        }
        std::optional<std::filesystem::path> state_file;
        if (auto f = cli.str("state-file")) state_file = *f;
        std::optional<std::filesystem::path> stats_file;
        if (auto f = cli.str("stats-file")) stats_file = *f;
        const double lockstep_rate = cli.number("lockstep-rate", Range::closed(0, 1e6), 0);
        if (lockstep_rate > 0 && o.mode != "lockstep") throw ConfigError("--lockstep-rate: only with --mode lockstep");
        auto d = std::make_unique<PlantDaemon>(o, start, state_file, stats_file, shutdown);
        d->set_lockstep_rate(lockstep_rate);
        return d;
      }};
}
