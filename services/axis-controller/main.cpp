// lmt-axis-controller: the ControllerBank on DDS. Answers every AxisState with an AxisCommand,
// follows the TrackReference stream (TRACKING), its own planned motions (SLEWING: a slew, park,
// a stop, or acquiring a track by joining it in position, velocity and acceleration) or a fixed
// position (HOLDING), switches the control law at runtime, and publishes ControllerStatus.
// After any law it applies the soft limits (motion/limits.hpp): a state that is beyond one, or
// that could not stop before it, brakes the axes and latches a fault.
// What it does by itself -- a track that ends or sets, a reference lost, a limit, a restarted
// plant, its own restart -- it publishes as an Event.
// Owns the operator commands slew, stop, estop, reset, offset, park, unpark, controller, gains.
#include <spdlog/spdlog.h>

#include <atomic>
#include <cmath>
#include <numbers>
#include <optional>

#include "control/bank.hpp"
#include "motion/limits.hpp"
#include "motion/profile.hpp"
#include "service/bus.hpp"
#include "service/commands.hpp"
#include "service/daemon.hpp"
#include "service/events.hpp"
#include "service/recovery.hpp"
#include "service/operator_args.hpp"
#include "sim/scenario.hpp"

using namespace lmt;

namespace {

constexpr double kRad = std::numbers::pi / 180.0;
constexpr double kArcsec = kRad / 3600.0;
constexpr double kTrackPeriod_s = 0.1;
// The Rubin auxiliary telescope mount's tracking timeout: past the last reference sample the
// controller extrapolates it this long, then stops and reports.
constexpr double kReferenceTimeout_s = 2.5;
constexpr double kLatePastSample_s = 1.0;
constexpr std::size_t kStallRecoveries = 3;  // automatic recoveries from a stall ...
constexpr double kStallWindow_s = 600.0;     // ... within this much wall time  // a track's samples older than this at first sight are history
constexpr const char* kEstopFault = "emergency stop";  // the plant's latched estop fault starts so
constexpr const char* kWatchdogFault = "watchdog:";    // the plant's command watchdog fault starts so

const char* mode_name(lmt_ControllerMode m) {
  switch (m) {
    case lmt_MODE_IDLE: return "IDLE";
    case lmt_MODE_SLEWING: return "SLEWING";
    case lmt_MODE_TRACKING: return "TRACKING";
    case lmt_MODE_HOLDING: return "HOLDING";
    case lmt_MODE_FAULT: return "FAULT";
  }
  return "?";
}

class AxisControllerDaemon {
 public:
  AxisControllerDaemon(const service::DaemonOptions& o, service::ShutdownSignal& shutdown)
      : opts_(o),
        shutdown_(shutdown),
        env_(sim::Environment::load(o.config_dir, default_deploy_dir())),
        scenario_(o.scenario ? std::optional<sim::Scenario>(sim::Scenario::load(*o.scenario)) : std::nullopt),
        model_(env_.telescope.params),
        bank_(model_, initial_config(), env_.telescope.limits.u_max),
        lockstep_(o.mode == "lockstep"),
        limits_(env_.telescope.limits),
        limits_plan_(motion::axis_limits(env_.telescope.limits)),
        limits_on_(!scenario_ || scenario_->limits),
        bus_(o.domain, o.mode == "realtime"),
        clock_(Clock::Source::sim),
        events_(bus_, "lmt-axis-controller", o.mount_id, clock_),
        state_listener_(dds::Listeners{
            .deadline_missed =
                [this](const dds_requested_deadline_missed_status_t& st) {
                  state_deadline_misses_ = st.total_count;
                  if (st.total_count < 10 || st.total_count % 1000 == 0)
                    spdlog::warn("AxisState deadline (2 ms) missed: {} so far", st.total_count);
                },
            .liveliness_changed =
                [this](const dds_liveliness_changed_status_t& st) {
                  plant_alive_ = static_cast<int>(st.alive_count);  // handled by the control thread
                },
            .publication_matched = {},
            .subscription_matched = {},
            .requested_incompatible_qos =
                [](const dds_requested_incompatible_qos_status_t& st) {
                  spdlog::error("an AxisState writer has an incompatible QoS (policy {}): is every daemon in the "
                                "same --mode?",
                                st.last_policy_id);
                }}),
        state_reader_(bus_.participant, bus_.axis_state, dds::qos::axis_state(bus_.realtime), &state_listener_),
        command_writer_(bus_.participant, bus_.axis_command, dds::qos::axis_command_writer()),
        ref_reader_(bus_.participant, bus_.track_reference, dds::qos::track_reference()),
        status_writer_(bus_.participant, bus_.controller_status, dds::qos::status()),
        commands_(bus_, "lmt-axis-controller", o.mount_id, clock_),
        guard_(bus_.participant),
        waitset_(bus_.participant),
        ref_waitset_(bus_.participant),
        state_ready_(state_reader_),
        ref_ready_(ref_reader_),
        command_ready_(commands_.reader()) {
    waitset_.attach(state_ready_, 1);
    waitset_.attach(ref_ready_, 2);
    waitset_.attach(command_ready_, 3);
    waitset_.attach(guard_, 4);
    ref_waitset_.attach(ref_ready_, 2);  // lockstep: waiting for a reference, not for states
    ref_waitset_.attach(command_ready_, 3);
    ref_waitset_.attach(guard_, 4);
    shutdown_.on_signal([this] { guard_.trigger(); });
    if (scenario_) {
      step_s_ = scenario_->step_s;
      mode_ = lmt_MODE_TRACKING;  // the scenario's track, from t = 0, without an operator
    }
    if (!limits_on_) spdlog::warn("scenario '{}' runs without soft limits (\"limits\": false)", scenario_->name);
    commands_.own_long("slew", [this](const std::string& id, const Json& a) { return do_slew(id, a); });
    commands_.own("stop", [this](const Json& a) { do_stop(a); });
    commands_.own("estop", [this](const Json& a) { do_estop(a); });
    commands_.own("reset", [this](const Json& a) { do_reset(a); });
    commands_.own("offset", [this](const Json& a) { do_offset(a); });
    commands_.own_long("park", [this](const std::string& id, const Json& a) { return do_park(id, a); });
    commands_.own("unpark", [this](const Json& a) { do_unpark(a); });
    commands_.own("controller", [this](const Json& a) { do_controller(a); });
    commands_.own("gains", [this](const Json& a) { do_gains(a); });
  }

  ~AxisControllerDaemon() { shutdown_.on_signal(nullptr); }  // the signal thread outlives this object

  int run() {
    spdlog::info("lmt-axis-controller ready: mount '{}', domain {}, mode {}, law {}{}", opts_.mount_id, opts_.domain,
                 opts_.mode, bank_.active(), scenario_ ? ", scenario " + scenario_->name : std::string());
    while (!shutdown_.stop_requested()) {
      waitset_.wait(std::chrono::milliseconds(100));
      // A track is judged against sim time (begun before this controller started?), so outside
      // a scenario references wait in the reader until the first AxisState has told the time.
      if (scenario_ || first_state_ns_) take_references();
      commands_.poll();
      state_reader_.take_each([this](const lmt_AxisState& s) {
        if (s.mount_id != nullptr && opts_.mount_id == s.mount_id) pending_.push_back(copy(s));
      });
      // Lockstep answers every state in order; realtime answers only the newest (older answers
      // would be stale by the time they arrive).
      if (!lockstep_ && pending_.size() > 1) pending_.erase(pending_.begin(), pending_.end() - 1);
      for (const auto& s : pending_) answer(s);
      pending_.clear();
      watch_plant();
    }
    publish_status();
    spdlog::info("lmt-axis-controller stopped after {} control steps, {} law switches, {} AxisState deadline misses",
                 steps_, bank_.switches(), state_deadline_misses_.load());
    return 0;
  }

 private:
  struct State {
    TimeNs t_ns;
    std::uint64_t seq;
    model::AxisState x;
    bool fault;
    std::string fault_reason;
    std::uint64_t commands_received;  ///< by the plant, from any controller
  };

  control::ControllersConfig initial_config() const {
    control::ControllersConfig c = env_.controllers;
    if (scenario_ && scenario_->controller) c.initial = *scenario_->controller;
    return c;
  }

  State copy(const lmt_AxisState& s) const {
    return {s.t_ns, s.seq, {{s.q[0], s.q[1]}, {s.qd[0], s.qd[1]}}, s.fault, s.fault_reason ? s.fault_reason : "",
            s.commands_received};
  }

  // ---- references -------------------------------------------------------------------------

  void take_references() {
    ref_reader_.take_each([this](const lmt_TrackReference& r) {
      if (r.mount_id == nullptr || opts_.mount_id != r.mount_id) return;
      add_reference(r);
    });
  }

  TimeNs now_ns() const { return last_state_ ? last_state_->t_ns : 0; }

  void add_reference(const lmt_TrackReference& r) {
    if (r.track_id == track_id_ &&
        std::abs(static_cast<double>(r.t_ns - track_t0_ns_) * 1e-9 - static_cast<double>(r.seq) * kTrackPeriod_s) > 1e-3) {
      spdlog::warn("TrackReference seq {} of track {} ignored: t_ns is not the track's start + seq x {} s", r.seq,
                   r.track_id, kTrackPeriod_s);
      return;
    }
    astro::ReferenceSample s;
    s.t_s = static_cast<double>(r.seq) * kTrackPeriod_s;
    s.q = {r.q[0], r.q[1]};
    s.qd = {r.qd[0], r.qd[1]};
    s.qdd = {r.qdd[0], r.qdd[1]};
    if (!(s.q.allFinite() && s.qd.allFinite() && s.qdd.allFinite())) {  // before it can start anything
      if (++bad_references_ < 10 || bad_references_ % 1000 == 0)
        spdlog::warn("TrackReference seq {} of track {}: q/qd/qdd not finite; ignored ({} so far)", r.seq, r.track_id,
                     bad_references_);
      return;
    }
    if (r.track_id != track_id_) {
      if (ignored_tracks_.count(r.track_id)) return;
      if (r.track_id < track_id_) {
        if (++old_samples_ < 10 || old_samples_ % 1000 == 0)
          spdlog::warn("TrackReference of track {} ignored: an older track than the current {}", r.track_id, track_id_);
        return;
      }
      // History (a restart of this controller receives the stream's durable samples): a track is
      // adopted at its first sample near now, and only if it is still being streamed.
      if (!scenario_ && r.t_ns < now_ns() - seconds_to_ns(kLatePastSample_s)) {
        if (r.last) ignored_tracks_.insert(r.track_id);  // it ended before now
        return;
      }
      if (estop_ || parked_) {
        spdlog::warn("track {} of '{}' not followed: {}", r.track_id, r.target ? r.target : "",
                     estop_ ? "the emergency stop is latched (reset first)" : "the mount is parked (unpark first)");
        ignored_tracks_.insert(r.track_id);
        return;
      }
      const bool resumed = !scenario_ && steps_ > 0 && track_id_ == 0 && started_by_restart_;
      track_id_ = r.track_id;
      track_t0_ns_ = r.t_ns - seconds_to_ns(s.t_s);
      offset_.setZero();  // an offset belongs to the track it was set on
      track_ = astro::ReferenceTrajectory::empty(kTrackPeriod_s);
      track_ended_ = false;
      target_ = r.target ? r.target : "";
      if (mode_ == lmt_MODE_FAULT && !estop_) rearm("track");
      if (scenario_) {
        // The paper's experiment: the law is driven straight onto the star from the mount's
        // initial state, as in the batch simulator.
        set_mode(lmt_MODE_TRACKING, "new track " + std::to_string(track_id_) + " of '" + target_ + "'");
      } else {
        begin_acquire(fmt::format("{} track {} of '{}'", resumed ? "resuming" : "new", track_id_, target_));
        if (resumed)
          events_.info("track_resumed",
                       fmt::format("restarted: resuming track {} of '{}' found streaming; joining it from the "
                                   "mount's state",
                                   track_id_, target_));
      }
    }
    const auto& have = track_.samples();
    if (!have.empty() && s.t_s <= have.back().t_s + 1e-9) return;  // already held (a restarted ephemeris)
    if (!have.empty() && s.t_s > have.back().t_s + 1.5 * kTrackPeriod_s) {
      spdlog::warn("track {}: samples {:.1f} s .. {:.1f} s missing (was lmt-ephemeris restarted?); continuing from "
                   "seq {}",
                   track_id_, have.back().t_s, s.t_s, r.seq);
      track_ = astro::ReferenceTrajectory::empty(kTrackPeriod_s);
    }
    try {
      track_.append(s);
      if (r.last) track_ended_ = true;
    } catch (const ConfigError& e) {
      spdlog::warn("TrackReference seq {} ignored: {}", r.seq, e.what());
    }
  }

  /// The track's time (s since its start) of a state.
  double track_time(const State& s, double t_law) const {
    return scenario_ ? t_law - static_cast<double>(track_t0_ns_ - run_start_ns_) * 1e-9
                     : static_cast<double>(s.t_ns - track_t0_ns_) * 1e-9;
  }

  /// The track's reference at track time t: interpolated where the samples cover it; past the
  /// last sample of a track still streaming, extrapolated from it (constant acceleration) for at
  /// most kReferenceTimeout_s; otherwise nothing.
  std::optional<astro::ReferencePoint> track_point(double t) {
    if (track_.covers(t)) {
      extrapolating_ = false;
      return track_.at(t);
    }
    if (track_.samples().empty() || track_ended_) return std::nullopt;
    const auto& last = track_.samples().back();
    const double dt = t - last.t_s;
    if (dt < 0 || dt > kReferenceTimeout_s) return std::nullopt;
    if (!extrapolating_) spdlog::warn("track {}: no reference past {:.1f} s; extrapolating the last sample", track_id_, last.t_s);
    extrapolating_ = true;
    return astro::ReferencePoint{last.q + last.qd * dt + 0.5 * last.qdd * dt * dt, last.qd + last.qdd * dt, last.qdd};
  }

  /// Bounds of the track's velocity, acceleration and jerk per axis, for planning a join: twice
  /// the largest over the samples known, within the share of the limits (track_fraction) that
  /// the ephemeris guarantees a track it accepted never needs more than.
  motion::TargetBounds track_bounds() const {
    const auto& lim = env_.telescope.limits;
    motion::TargetBounds b;
    const auto& v = track_.samples();
    for (std::size_t k = 0; k < v.size(); ++k) {
      b.v = b.v.cwiseMax(v[k].qd.cwiseAbs());
      b.a = b.a.cwiseMax(v[k].qdd.cwiseAbs());
      if (k > 0) b.j = b.j.cwiseMax((v[k].qdd - v[k - 1].qdd).cwiseAbs() / kTrackPeriod_s);
    }
    const double f = lim.track_fraction;
    b.v = (2 * b.v).cwiseMin(f * lim.v_max_deg_s * kRad);
    b.a = (2 * b.a).cwiseMin(f * lim.a_max_deg_s2 * kRad);
    b.j = (2 * b.j).cwiseMin(f * lim.j_max_deg_s3 * kRad);
    return b;
  }

  // ---- control ----------------------------------------------------------------------------

  bool valid(const State& s) {
    if (s.x.q.allFinite() && s.x.qd.allFinite()) return true;
    if (++bad_states_ < 10 || bad_states_ % 1000 == 0)
      spdlog::warn("AxisState seq {}: q/qd not finite; not answered ({} so far)", s.seq, bad_states_);
    return false;
  }

  /// The reference at this state, or nothing when the track does not cover it yet.
  std::optional<control::Reference> reference(const State& s, double t_law) {
    switch (mode_) {
      case lmt_MODE_TRACKING: {
        const auto p = track_point(track_time(s, t_law));
        if (!p) {
          const bool after = !track_.samples().empty() && track_time(s, t_law) > track_.samples().back().t_s;
          if (!after) return std::nullopt;  // not here yet
          if (track_ended_) {
            events_.info("track_complete", fmt::format("track {} of '{}' complete; stopping", track_id_, target_));
          } else {
            ref_lost_ = true;
            events_.warning("reference_lost",
                            fmt::format("track {} of '{}': no reference for {} s past the last sample; stopped (the "
                                        "track is acquired again when its reference returns)",
                                        track_id_, target_, kReferenceTimeout_s));
          }
          return begin_stop(s, t_law, track_ended_ ? "track of '" + target_ + "' ended" : "reference lost");
        }
        const Eigen::Vector2d q = p->q + offset_;
        if (limits_on_ && !limits_.contains(q)) {
          if (q[1] < limits_.lo()[1])
            events_.warning("target_set", fmt::format("'{}' set below the altitude limit {:.4f} deg at {}; track {} "
                                                      "ended, stopping",
                                                      target_, env_.telescope.limits.min_altitude_deg,
                                                      format_utc_iso8601(s.t_ns, 1), track_id_));
          else
            events_.warning("soft_limit", fmt::format("track {} of '{}' leaves the soft limits: {}; stopping",
                                                      track_id_, target_, *limits_.outside(q)));
          track_ended_ = true;
          return begin_stop(s, t_law, "the track left the soft limits");
        }
        return control::Reference{q, p->qd, p->qdd};
      }
      case lmt_MODE_SLEWING: {
        if (!motion_) {
          // Acquiring a track whose reference does not cover now yet: plan the join once it does.
          if (!start_acquire(s, t_law)) return std::nullopt;
        }
        std::optional<astro::ReferencePoint> target;
        if (motion_->onto_track) {
          target = track_point(track_time(s, t_law));
          if (!target) {  // the track's reference is gone (or ended) before the join completed
            motion_.reset();
            ref_lost_ = !track_ended_;  // acquired again if it returns
            if (ref_lost_)
              events_.warning("reference_lost", fmt::format("track {} of '{}': no reference for {} s past the last "
                                                            "sample while acquiring it; stopped",
                                                            track_id_, target_, kReferenceTimeout_s));
            return begin_stop(s, t_law, "the track's reference ended during its acquisition");
          }
          target->q += offset_;
        }
        const auto p = target ? motion_->plan.at(t_law, *target) : motion_->plan.at(t_law);
        if (t_law >= motion_->plan.end_s()) {
          if (motion_->onto_track) {
            motion_.reset();
            set_mode(lmt_MODE_TRACKING, fmt::format("on track {} of '{}'", track_id_, target_));
          } else {
            hold_ = motion_->plan.at(motion_->plan.end_s()).q;
            end_slew_command(lmt_ACK_COMPLETE, "");
            if (parking_) {
              parking_ = false;
              parked_ = true;
            }
            const std::string purpose = motion_->purpose;
            motion_.reset();
            set_mode(lmt_MODE_HOLDING, parked_ ? "parked" : purpose + " complete");
          }
        }
        return control::Reference{p.q, p.qd, p.qdd};
      }
      case lmt_MODE_HOLDING:
        if (ref_lost_ && !track_ended_ && track_point(track_time(s, t_law))) {
          ref_lost_ = false;
          events_.info("reference_back", fmt::format("track {} of '{}': its reference is back; acquiring it again",
                                                     track_id_, target_));
          begin_acquire("reference back");
          return reference(s, t_law);
        }
        return control::Reference{hold_, Eigen::Vector2d::Zero(), Eigen::Vector2d::Zero()};
      case lmt_MODE_IDLE:
      case lmt_MODE_FAULT:
        return control::Reference{s.x.q, Eigen::Vector2d::Zero(), Eigen::Vector2d::Zero()};
    }
    return std::nullopt;
  }

  void answer(const State& s) {
    if (!valid(s)) return;
    clock_.set_sim_time(s.t_ns);
    if (last_state_ && s.seq + 1 < last_state_->seq) plant_restarted(s);
    if (!first_state_ns_) first_state(s);
    last_state_ = s;
    const double t_law = static_cast<double>(s.seq) * step_s_;  // as the batch loop: t = k h
    std::optional<control::Reference> r = reference(s, t_law);
    while (!r && lockstep_ && !shutdown_.stop_requested()) {
      // Lockstep: the answer waits for the reference that covers this instant.
      ref_waitset_.wait(std::chrono::milliseconds(50));
      take_references();
      commands_.poll();
      r = reference(s, t_law);
    }
    ref_valid_ = r.has_value() && mode_ != lmt_MODE_IDLE && mode_ != lmt_MODE_FAULT;
    if (!r) {  // realtime, reference not here yet: hold where the mount is (not on target)
      r = control::Reference{s.x.q, Eigen::Vector2d::Zero(), Eigen::Vector2d::Zero()};
    }
    bool enable = mode_ != lmt_MODE_IDLE && mode_ != lmt_MODE_FAULT;
    Eigen::Vector2d u = enable ? bank_.update(t_law, s.x, *r) : Eigen::Vector2d::Zero();
    // The soft limits, last, after whichever law: brake rather than go on.
    if (enable && limits_on_) {
      if (const auto why = limits_.violation(s.x)) {
        enable = false;
        u.setZero();
        track_ended_ = true;
        motion_.reset();
        events_.error("soft_limit", "soft limit: " + *why + "; axes braked. 'reset', then slew back inside");
        set_mode(lmt_MODE_FAULT, "soft limit: " + *why);
      }
    }
    lmt_AxisCommand c{};
    c.mount_id = service::c_str(opts_.mount_id);
    c.t_ns = s.t_ns;
    c.seq = s.seq;
    c.tau[0] = u[0];
    c.tau[1] = u[1];
    c.enable = enable;
    c.clear_fault = enable && rearmed_;
    c.estop = estop_;
    command_writer_.write(c);
    ++steps_;
    ref_now_ = r->q;
    err_ = r->q - s.x.q;
    if (s.fault && !plant_fault_) spdlog::warn("plant reports a fault: {}", s.fault_reason);
    plant_fault_ = s.fault;
    if (!s.fault) rearmed_ = false;  // the plant has cleared it (or never had one)
    if (s.fault && !rearmed_ && mode_ != lmt_MODE_FAULT) {
      if (!recover_from_stall(s))
        set_mode(lmt_MODE_FAULT, "plant fault: " + s.fault_reason +
                                     "; waiting for an operator command (reset, track, slew, stop)");
    }
    if (steps_ % 100 == 0) publish_status();
  }

  /// The first state this controller sees. After a restart of this controller it tells what the
  /// plant holds: a latched emergency stop stays latched here; a watchdog fault (the previous
  /// controller stopped answering) is cleared, since this start is its remedy, and a track still
  /// streaming is resumed.
  void first_state(const State& s) {
    first_state_ns_ = s.t_ns;
    run_start_ns_ = s.t_ns - seconds_to_ns(static_cast<double>(s.seq) * step_s_);
    if (scenario_) return;
    started_by_restart_ = s.commands_received > 0;  // another controller commanded this plant before
    if (!s.fault) return;
    if (s.fault_reason.rfind(kEstopFault, 0) == 0) {
      estop_ = true;
      mode_ = lmt_MODE_FAULT;
      events_.warning("estop_latched", "started with the plant's emergency stop latched; it stays until 'reset'");
    } else if (s.fault_reason.rfind(kWatchdogFault, 0) == 0) {
      rearmed_ = true;
      hold_ = s.x.q;
      mode_ = lmt_MODE_HOLDING;
      events_.info("recovered", "started with the plant braked by its watchdog (the previous controller stopped "
                                "answering): cleared; holding the current position, resuming any track streaming");
    }
  }

  /// The plant's watchdog braked the axes while this controller was in charge: it gave no valid
  /// command for 50 ms (stalled: a loaded host, a swap storm), and answers again now. Once it
  /// runs again that is safe to resume from the braked state, at most kStallRecoveries times in
  /// kStallWindow_s of wall time; beyond that, or for any other fault, the fault stays latched
  /// for the operator. Returns whether it re-armed.
  bool recover_from_stall(const State& s) {
    if (scenario_ || estop_ || mode_ == lmt_MODE_IDLE || s.fault_reason.rfind(kWatchdogFault, 0) != 0) return false;
    if (!stall_budget_.take()) {
      events_.error("stall_fault", fmt::format("the plant's watchdog braked the axes again ({} recoveries within {} s "
                                               "already): latched until an operator's command",
                                               stall_budget_.used(), stall_budget_.window_s()));
      return false;
    }
    rearmed_ = true;
    events_.warning("recovered",
                    fmt::format("the plant's watchdog braked the axes (this controller gave no valid command for 50 ms: "
                                "stalled); running again, re-armed ({} of {} within {} s) and re-planning the {} "
                                "from the braked state",
                                stall_budget_.used(), stall_budget_.count(), stall_budget_.window_s(),
                                mode_name(mode_)));
    replan(s, "recovered from a stall");
    return true;
  }

  /// The plant's step count went back: lmt-plant restarted (its state may differ from before).
  /// What was being followed is re-planned from the state it reports now.
  void plant_restarted(const State& s) {
    events_.warning("plant_restarted",
                    fmt::format("lmt-plant restarted (step {} after {}); re-planning the {} from its state",
                                s.seq, last_state_->seq, mode_name(mode_)));
    last_state_ = s;
    run_start_ns_ = s.t_ns - seconds_to_ns(static_cast<double>(s.seq) * step_s_);
    if (!scenario_) replan(s, "lmt-plant restarted");
  }

  /// Re-plans what was being followed from state s (the mount braked, or elsewhere than the
  /// plan assumed): a track is acquired again, a slew or a hold slews to its position.
  void replan(const State& s, const std::string& why) {
    const double t_law = static_cast<double>(s.seq) * step_s_;
    if (mode_ == lmt_MODE_TRACKING || (mode_ == lmt_MODE_SLEWING && (!motion_ || motion_->onto_track))) {
      begin_acquire(why);
    } else if (mode_ == lmt_MODE_SLEWING || mode_ == lmt_MODE_HOLDING) {
      const Eigen::Vector2d to = mode_ == lmt_MODE_SLEWING ? motion_->plan.at(motion_->plan.end_s()).q : hold_;
      const std::string purpose = mode_ == lmt_MODE_SLEWING ? motion_->purpose : "restore";
      plan_fixed(s, t_law, to, purpose);
      set_mode(lmt_MODE_SLEWING, fmt::format("{}: {} to {:.4f} {:.4f} deg re-planned ({:.1f} s)", why, purpose,
                                             to[0] / kRad, to[1] / kRad, motion_->plan.duration_s()));
    }
  }

  /// Liveliness of the AxisState writer (500 ms lease): a lost plant is reported once; the plant
  /// holds by itself (its brakes), and the controller answers again when states return.
  void watch_plant() {
    const int alive = plant_alive_.load();
    if (alive == plant_alive_seen_) return;
    if (alive == 0 && plant_alive_seen_ > 0) {
      plant_lost_ = true;
      events_.error("plant_lost", "no AxisState writer alive (500 ms liveliness lease): lmt-plant lost; its "
                                  "brakes hold the mount");
    } else if (alive > 0 && plant_lost_) {
      plant_lost_ = false;
      events_.info("plant_back", "an AxisState writer is alive again");
    }
    plant_alive_seen_ = alive;
  }

  // ---- planned motion ---------------------------------------------------------------------

  /// SLEWING onto the current track: planned at the first state its reference covers.
  void begin_acquire(const std::string& why) {
    motion_.reset();
    end_slew_command(lmt_ACK_FAILED, "superseded: " + why);
    parking_ = false;
    set_mode(lmt_MODE_SLEWING, why + ": acquiring the track");
  }

  bool start_acquire(const State& s, double t_law) {
    const auto target = track_point(track_time(s, t_law));
    if (!target) return false;
    astro::ReferencePoint t = *target;
    t.q += offset_;
    try {
      const motion::TargetBounds b = track_bounds();
      Eigen::Vector2d qd = s.x.qd;
      for (int i = 0; i < 2; ++i) {  // inside the velocity room the target leaves
        const double room = (1 - 1e-9) * (limits_plan_[i].v - b.v[i]);
        qd[i] = t.qd[i] + std::clamp(qd[i] - t.qd[i], -room, room);
      }
      motion_.emplace(Motion{motion::JoinPlan(t_law, s.x.q, qd, t, limits_plan_, b), true, "acquire"});
    } catch (const ConfigError& e) {
      events_.error("acquire_failed", fmt::format("track {} of '{}' cannot be joined: {}", track_id_, target_, e.what()));
      begin_stop(s, t_law, "the track cannot be joined");
      return false;
    }
    spdlog::info("acquiring track {} of '{}': join planned over {:.2f} s", track_id_, target_, motion_->plan.duration_s());
    return true;
  }

  void plan_fixed(const State& s, double t_law, const Eigen::Vector2d& to, const std::string& purpose) {
    Eigen::Vector2d qd = s.x.qd;
    for (int i = 0; i < 2; ++i) {  // a law may exceed the planner's velocity by a hair
      const double room = (1 - 1e-9) * limits_plan_[i].v;
      qd[i] = std::clamp(qd[i], -room, room);
    }
    motion_.emplace(Motion{motion::JoinPlan::to_fixed(t_law, s.x.q, qd, to, limits_plan_), false, purpose});
  }

  /// A controlled deceleration from the state to rest, within the planner's limits; then HOLDING
  /// where it ends. Returns the reference at this instant.
  control::Reference begin_stop(const State& s, double t_law, const std::string& why) {
    end_slew_command(lmt_ACK_FAILED, "interrupted: " + why);
    parking_ = false;
    Eigen::Vector2d to = s.x.q;
    for (int i = 0; i < 2; ++i) {
      const double v = std::clamp(s.x.qd[i], -limits_plan_[i].v, limits_plan_[i].v);
      to[i] += motion::stopping_distance(v, limits_plan_[i]);
    }
    plan_fixed(s, t_law, to, "stop");
    set_mode(lmt_MODE_SLEWING, fmt::format("{}: decelerating to rest in {:.2f} s", why, motion_->plan.duration_s()));
    const auto p = motion_->plan.at(t_law);
    return control::Reference{p.q, p.qd, p.qdd};
  }

  // ---- operator commands ------------------------------------------------------------------

  void require_state() const {
    if (!last_state_)
      throw ConfigError("no AxisState received yet from mount '" + opts_.mount_id + "' (is lmt-plant running?)");
  }

  /// A slew completes when the planned motion has ended; another motion command fails it. The
  /// azimuth is reached at its axis angle inside the cable-wrap range nearest the mount's.
  double do_slew(const std::string& id, const Json& args) {
    const auto a = service::parse_slew(args, env_.telescope.limits);
    require_movable("slew");
    return start_slew(id, a.az_deg, a.alt_deg, "slew");
  }

  /// Motion is refused while the emergency stop is latched or the mount is parked; the reason
  /// says what would work.
  void require_movable(const std::string& what) const {
    require_state();
    if (estop_) throw ConfigError(what + ": the emergency stop is latched; send 'reset' first");
    if (parked_) throw ConfigError(what + ": the mount is parked; send 'unpark' first");
  }

  double start_slew(const std::string& id, double az, double alt, const std::string& purpose) {
    const auto& s = *last_state_;
    const Eigen::Vector2d to(limits_.azimuth_axis_angle(az * kRad, s.x.q[0]), alt * kRad);
    const double t_law = static_cast<double>(s.seq) * step_s_;
    plan_fixed(s, t_law, to, purpose);
    target_ = purpose == "park" ? "park" : fmt::format("az {:.4f} alt {:.4f}", az, alt);
    track_ended_ = true;  // a slew leaves the track
    ref_lost_ = false;
    if (mode_ == lmt_MODE_FAULT) rearm(purpose);
    end_slew_command(lmt_ACK_FAILED, "superseded by " + purpose + " " + id);
    slew_command_ = id;
    parking_ = purpose == "park";
    set_mode(lmt_MODE_SLEWING, fmt::format("{} to {} (axis angles {:.4f} {:.4f} deg, {:.1f} s)", purpose, target_,
                                           to[0] / kRad, to[1] / kRad, motion_->plan.duration_s()));
    return motion_->plan.duration_s();
  }

  void end_slew_command(lmt_AckState state, const std::string& reason) {
    if (slew_command_.empty()) return;
    commands_.ack(slew_command_, state, reason);
    spdlog::info("slew {}: {}{}", slew_command_, state == lmt_ACK_COMPLETE ? "complete" : "failed: ", reason);
    slew_command_.clear();
  }

  /// A controlled deceleration: a planned stop from the current velocity to rest, within the
  /// slew limits (hold where it ends); at rest already, hold the current position.
  void do_stop(const Json& args) {
    service::parse_no_args(args, "stop");
    require_state();
    if (estop_) throw ConfigError("stop: the emergency stop is latched (the axes are braked); send 'reset' first");
    const auto& s = *last_state_;
    if (mode_ == lmt_MODE_FAULT) rearm("stop");
    track_ended_ = true;  // a stop leaves the track
    ref_lost_ = false;
    if (mode_ == lmt_MODE_FAULT || mode_ == lmt_MODE_IDLE || s.x.qd.cwiseAbs().maxCoeff() < 1e-9) {
      end_slew_command(lmt_ACK_FAILED, "interrupted: stop");
      parking_ = false;
      motion_.reset();
      hold_ = s.x.q;
      set_mode(lmt_MODE_HOLDING, "stop: holding the current position");
      return;
    }
    begin_stop(s, static_cast<double>(s.seq) * step_s_, "stop");
  }

  /// Immediate brake: the controller asks for nothing (the plant brakes the axes) and latches
  /// the stop until 'reset'.
  void do_estop(const Json& args) {
    service::parse_no_args(args, "estop");
    estop_ = true;  // sent to the plant with every command, and latched there
    parking_ = false;
    motion_.reset();
    track_ended_ = true;
    end_slew_command(lmt_ACK_FAILED, "interrupted: emergency stop");
    set_mode(lmt_MODE_FAULT, "emergency stop by the operator; axes braked until 'reset'");
  }

  /// Clears a latched emergency stop or plant fault; the mount then holds where it is.
  void do_reset(const Json& args) {
    service::parse_no_args(args, "reset");
    require_state();
    if (mode_ != lmt_MODE_FAULT)
      throw ConfigError(std::string("reset: nothing to reset (mode ") + mode_name(mode_) + ", no fault latched)");
    estop_ = false;
    rearm("reset");
    motion_.reset();
    hold_ = last_state_->x.q;
    set_mode(lmt_MODE_HOLDING, "reset: holding the current position");
  }

  /// A pointing offset added to the track's reference, az and alt in arcsec (absolute: 0 0
  /// clears it). Only while tracking; cleared by a new track.
  void do_offset(const Json& args) {
    const auto [daz, dalt] = service::parse_offset(args, env_.telescope.limits);
    if (mode_ != lmt_MODE_TRACKING)
      throw ConfigError(std::string("offset: only while tracking (mode ") + mode_name(mode_) + "); start a track first");
    if (!track_.samples().empty()) {
      const Eigen::Vector2d q = track_.samples().back().q + Eigen::Vector2d(daz, dalt) * kArcsec;
      if (const auto why = limits_.outside(q)) throw ConfigError("offset: would take the " + *why);
    }
    offset_ = {daz * kArcsec, dalt * kArcsec};
    spdlog::info("pointing offset now az {} arcsec, alt {} arcsec", format_number(daz), format_number(dalt));
    publish_status();
  }

  /// Slews to the park position of telescope.json and stays there, refusing motion until 'unpark'.
  double do_park(const std::string& id, const Json& args) {
    service::parse_no_args(args, "park");
    require_state();
    if (estop_) throw ConfigError("park: the emergency stop is latched; send 'reset' first");
    if (parked_) throw ConfigError("park: already parked");
    const auto& park = env_.telescope.limits.park_deg;
    return start_slew(id, park[0], park[1], "park");
  }

  void do_unpark(const Json& args) {
    service::parse_no_args(args, "unpark");
    if (!parked_) throw ConfigError(parking_ ? "unpark: still slewing to the park position; wait for it, or 'stop'"
                                             : "unpark: the mount is not parked");
    parked_ = false;
    spdlog::info("unparked: motion commands accepted again");
    publish_status();
  }

  void do_controller(const Json& args) {
    const std::string name = service::parse_controller(args);
    bank_.request_switch(name);
    spdlog::info("control law {} -> {} at the next control step", bank_.active(), name);
  }

  void do_gains(const Json& args) {
    const auto g = service::parse_gains(args);
    bank_.configure(g.controller, g.gains);  // validates all first; ConfigError -> rejected, nothing changed
    spdlog::info("gains of {} now {}", g.controller, bank_.gains(g.controller).dump());
  }

  /// An operator's command after a plant fault: the next commands ask the plant to clear it.
  void rearm(const std::string& by) {
    rearmed_ = true;
    spdlog::info("re-armed by '{}': asking the plant to clear its fault", by);
  }

  // ---- status -----------------------------------------------------------------------------

  void set_mode(lmt_ControllerMode m, const std::string& why) {
    if (m != lmt_MODE_SLEWING) end_slew_command(lmt_ACK_FAILED, "interrupted: " + why);  // no-op once complete
    if (m != mode_) spdlog::info("mode {} -> {}: {}", mode_name(mode_), mode_name(m), why);
    else spdlog::info("mode {}: {}", mode_name(m), why);
    mode_ = m;
    publish_status();
  }

  void publish_status() {
    lmt_ControllerStatus st{};
    st.mount_id = service::c_str(opts_.mount_id);
    st.t_ns = last_state_ ? last_state_->t_ns : 0;
    st.mode = mode_;
    active_name_ = std::string(bank_.active());
    st.controller = service::c_str(active_name_);
    st.target = service::c_str(target_);
    for (int i = 0; i < 2; ++i) {
      st.q[i] = last_state_ ? last_state_->x.q[i] : 0.0;
      st.qd[i] = last_state_ ? last_state_->x.qd[i] : 0.0;
      st.ref[i] = ref_now_[i];
      st.err_arcsec[i] = err_[i] / kArcsec;
    }
    const double tol = env_.telescope.limits.on_target_arcsec;
    st.on_target = (mode_ == lmt_MODE_TRACKING || mode_ == lmt_MODE_HOLDING) && last_state_ && ref_valid_ &&
                   std::abs(st.err_arcsec[0]) < tol && std::abs(st.err_arcsec[1]) < tol;
    st.fault = plant_fault_;
    fault_reason_ = last_state_ ? last_state_->fault_reason : "";
    st.fault_reason = service::c_str(fault_reason_);
    st.steps = steps_;
    st.switches = static_cast<std::uint64_t>(bank_.switches());
    st.parked = parked_;
    st.estop = estop_;
    st.offset_arcsec[0] = offset_[0] / kArcsec;
    st.offset_arcsec[1] = offset_[1] / kArcsec;
    status_writer_.write(st);
  }

  service::DaemonOptions opts_;
  service::ShutdownSignal& shutdown_;
  sim::Environment env_;
  std::optional<sim::Scenario> scenario_;
  model::MountModel model_;
  control::ControllerBank bank_;
  bool lockstep_;
  motion::SoftLimits limits_;
  std::array<motion::AxisLimits, 2> limits_plan_;  ///< the planner's v, a, j per axis (rad)
  bool limits_on_;  ///< false only for a scenario with "limits": false (the paper's disturbance run)
  service::Bus bus_;
  Clock clock_;
  service::EventPort events_;
  std::atomic<int> plant_alive_{0};  ///< AxisState writers alive (from the listener, a DDS thread)
  int plant_alive_seen_ = 0;
  service::RecoveryBudget stall_budget_{kStallRecoveries, kStallWindow_s};  ///< recoveries from a stall
  bool plant_lost_ = false;  ///< reported lost, not yet back
  std::atomic<std::uint32_t> state_deadline_misses_{0};  ///< from the listener (a DDS thread)
  dds::Listener state_listener_;  ///< before the reader it is attached to
  dds::Reader<lmt_AxisState> state_reader_;
  dds::Writer<lmt_AxisCommand> command_writer_;
  dds::Reader<lmt_TrackReference> ref_reader_;
  dds::Writer<lmt_ControllerStatus> status_writer_;
  service::CommandPort commands_;
  dds::GuardCondition guard_;
  dds::WaitSet waitset_, ref_waitset_;
  dds::ReadCondition state_ready_, ref_ready_, command_ready_;

  double step_s_ = 0.001;
  lmt_ControllerMode mode_ = lmt_MODE_IDLE;
  std::uint64_t track_id_ = 0;
  std::set<std::uint64_t> ignored_tracks_;
  TimeNs track_t0_ns_ = 0, run_start_ns_ = 0;
  std::optional<TimeNs> first_state_ns_;
  astro::ReferenceTrajectory track_ = astro::ReferenceTrajectory::empty(kTrackPeriod_s);
  /// What SLEWING follows: a plan onto a fixed position, or onto the track (acquiring it).
  struct Motion {
    motion::JoinPlan plan;
    bool onto_track;
    std::string purpose;  ///< slew, park, stop, restore, acquire
  };
  std::optional<Motion> motion_;  ///< empty while SLEWING: acquiring, the join not planned yet
  Eigen::Vector2d hold_ = Eigen::Vector2d::Zero();
  Eigen::Vector2d ref_now_ = Eigen::Vector2d::Zero(), err_ = Eigen::Vector2d::Zero();
  std::string target_, active_name_, fault_reason_;
  std::string slew_command_;  ///< the slew command in progress (answered COMPLETE when it ends)
  std::optional<State> last_state_;
  std::vector<State> pending_;
  std::uint64_t steps_ = 0, bad_states_ = 0, bad_references_ = 0;
  bool plant_fault_ = false;
  bool rearmed_ = false;     ///< an operator command after a fault: ask the plant to clear it
  bool ref_valid_ = false;   ///< the last answer followed a real reference (not a stand-in hold)
  bool track_ended_ = false;
  std::uint64_t old_samples_ = 0;
  bool estop_ = false;    ///< an operator's emergency stop, latched until 'reset'
  bool parked_ = false;   ///< at the park position; motion refused until 'unpark'
  bool parking_ = false;  ///< the slew in progress ends parked
  bool ref_lost_ = false;       ///< stopped for want of a reference: acquire again when it returns
  bool extrapolating_ = false;  ///< past the track's last sample (logged once)
  bool started_by_restart_ = false;  ///< the plant was already running when this controller started
  Eigen::Vector2d offset_ = Eigen::Vector2d::Zero();  ///< rad, added to the track's reference
};

}  // namespace

int main(int argc, char** argv) {
  service::ShutdownSignal shutdown;  // first: blocks the signals for every later thread
  return service::run_main("lmt-axis-controller", "The axis controller: three control laws, switchable at runtime.",
                           {}, argc, argv, [&](const CommandLine&, const service::DaemonOptions& o) {
                             AxisControllerDaemon d(o, shutdown);
                             return d.run();
                           });
}
