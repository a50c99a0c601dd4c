#include "supervisor/axis_supervisor.hpp"

#include <spdlog/spdlog.h>

#include <cmath>
#include <numbers>

#include "astro/sky.hpp"
#include "service/operator_args.hpp"
#include "util/log.hpp"

namespace lmt::supervisor {
namespace {

/// Where a new plan's acceleration starts, per axis: the acceleration of the reference the mount
/// follows (the last answer's, when it drove the axes) while it decelerates the axis (against
/// the velocity `qd`), else 0. A plan superseding one in flight thus never restarts a
/// deceleration from zero, which lengthened a stop by up to v a / 2j (0.59 deg) past the end of
/// the plan under way and braked on the soft limits (motion::AxisProfile from a moving start).
/// An acceleration away from rest still steps to 0, as before: that step shortens the stop,
/// and continuing it (jerk-limited) lengthened an abort's stop by 0.4 s and left the mount
/// moving 1.1-1.4" in the second after it came to rest (the INDI abort test; 0.3" with the step).
Eigen::Vector2d followed_acceleration(bool answered_enable, const control::Reference& answered,
                                      const Eigen::Vector2d& qd) {
  Eigen::Vector2d a = Eigen::Vector2d::Zero();
  if (!answered_enable) return a;
  for (int i = 0; i < 2; ++i)
    if (answered.qdd[i] * qd[i] < 0) a[i] = answered.qdd[i];
  return a;
}

/// A plan's start (velocity v0, acceleration a0 of one axis, or of its error from a target) held
/// inside what the planner can continue: |a0| <= a and |v0| + a0²/2j <= v, the velocity reached
/// once the acceleration is ramped to zero at j (motion::AxisProfile's starts at zero
/// acceleration). A state of a plan has both; the measured velocity exceeds it by the law's
/// tracking error at most (a hair: 1.4"/s measured at the end of a cruise).
void hold_plan_start(double& v0, double& a0, const motion::AxisLimits& L) {
  a0 = std::clamp(a0, -(1 - 1e-9) * L.a, (1 - 1e-9) * L.a);
  const double room = (1 - 1e-9) * std::max(0.0, L.v - a0 * a0 / (2 * L.j));
  v0 = std::clamp(v0, -room, room);
}

constexpr double kRad = std::numbers::pi / 180.0;
constexpr double kArcsec = kRad / 3600.0;
/// A track's samples older than this at first sight are history (a restart receives the
/// stream's durable samples): a track is adopted only near now.
constexpr double kLatePastSample_s = 1.0;
/// Status is published on every change and every this many steps (10 Hz at 1 kHz).
constexpr std::uint64_t kStatusEvery = 100;

/// Logs the first 10 occurrences of a kind, then every 1000th.
bool rate_limited(std::uint64_t n) { return n < 10 || n % 1000 == 0; }

}  // namespace

const char* mode_name(Mode m) {
  switch (m) {
    case Mode::idle: return "IDLE";
    case Mode::slewing: return "SLEWING";
    case Mode::tracking: return "TRACKING";
    case Mode::holding: return "HOLDING";
    case Mode::fault: return "FAULT";
  }
  return "?";
}

TrackProgress track_progress(const Status& s) {
  return {s.t_ns,   static_cast<int>(s.mode), s.track_id, s.eta_s,       s.motion_command,
          s.on_target, s.estop,              s.fault_code, s.fault_reason};
}

Mode AxisSupervisor::mode_of(State s) {
  switch (s) {
    case State::idle: return Mode::idle;
    case State::slewing:
    case State::parking:
    case State::stopping:
    case State::acquiring: return Mode::slewing;
    case State::tracking: return Mode::tracking;
    case State::parked:
    case State::holding:
    case State::reference_lost: return Mode::holding;
    case State::fault:
    case State::estop: return Mode::fault;
  }
  return Mode::fault;
}

AxisSupervisor::AxisSupervisor(const SupervisorConfig& config, const model::MountModel& model, CommandDesk& desk,
                               Outputs& out)
    : config_(config),
      bank_(model, config.controllers, config.telescope.limits.u_max),
      model_(model),
      limits_(config.telescope.limits),
      limits_plan_(motion::axis_limits(config.telescope.limits)),
      desk_(desk),
      out_(out),
      stall_budget_(config.stall_recoveries, config.stall_window_s),
      plausible_(config.telescope.limits, Track::kPeriod_s, config.limits) {
  if (config_.direct_track) state_ = State::tracking;  // the scenario's track, from t = 0, without an operator
  if (config_.load_twist) load_twist_.emplace(*config_.load_twist);
  desk_.own_long("slew", [this](const std::string& id, const Json& a) { return do_slew(id, a); });
  desk_.own("stop", [this](const Json& a) { do_stop(a); });
  desk_.own("estop", [this](const Json& a) { do_estop(a); });
  desk_.own("reset", [this](const Json& a) { do_reset(a); });
  desk_.own("offset", [this](const Json& a) { do_offset(a); });
  desk_.own_long("park", [this](const std::string& id, const Json& a) { return do_park(id, a); });
  desk_.own("unpark", [this](const Json& a) { do_unpark(a); });
  desk_.own("controller", [this](const Json& a) { do_controller(a); });
  desk_.own("gains", [this](const Json& a) { do_gains(a); });
  desk_.own_long("guide", [this](const std::string& id, const Json& a) { return do_guide(id, a, "guide"); });
  desk_.own_long("jog", [this](const std::string& id, const Json& a) { return do_guide(id, a, "jog"); });
}

// ---- references -----------------------------------------------------------------------------

void AxisSupervisor::reference(const TrackSample& r) {
  try {
    take_reference(r);
  } catch (const IllegalTransition&) {
    // refuse_transition braked and said so; the sample is dropped
  }
}

void AxisSupervisor::take_reference(const TrackSample& r) {
  if (ignored_tracks_.count(r.track_id)) return;
  if (const auto why = plausible_.check({r.track_id, r.seq, r.t_ns, r.q, r.qd, r.qdd}, last_ ? last_->t_ns : 0)) {
    refuse_reference(r, *why);
    return;
  }
  if (r.track_id == track_.id()) refused_in_a_row_ = 0;
  if (r.track_id != track_.id()) {
    if (r.track_id < track_.id()) {
      if (rate_limited(++old_samples_))
        spdlog::warn("TrackReference of track {} ignored: an older track than the current {}", r.track_id, track_.id());
      return;
    }
    const TimeNs now = last_ ? last_->t_ns : 0;
    // History: a track is adopted at its first sample near now, and only if it is still streamed.
    if (!config_.direct_track && r.t_ns < now - seconds_to_ns(kLatePastSample_s)) {
      if (r.last) ignored_tracks_.insert(r.track_id);  // it ended before now
      return;
    }
    if (state_ == State::estop || state_ == State::parked) {
      spdlog::warn("track {} of '{}' not followed: {}", r.track_id, r.target,
                   state_ == State::estop ? "the emergency stop is latched (reset first)"
                                          : "the mount is parked (unpark first)");
      ignored_tracks_.insert(r.track_id);
      return;
    }
    const bool resumed = !config_.direct_track && steps_ > 0 && track_.id() == 0 && started_by_restart_;
    track_.start(r);
    offset_.setZero();  // an offset belongs to the track it was set on, and so does its guiding
    end_corrections(AckState::superseded, "superseded by track " + std::to_string(r.track_id));
    sky_offset_.setZero();
    target_ = r.target;
    logged_extrapolation_ = false;
    if (state_ == State::fault) rearm("track");
    const std::string what = fmt::format("track {} of '{}'", track_.id(), target_);
    if (config_.direct_track) {
      // The paper's experiment: the law is driven straight onto the star from the mount's
      // initial state, as in the batch simulator.
      enter(State::tracking, "new " + what);
    } else {
      begin_acquire((resumed ? "resuming " : "new ") + what);
      if (resumed)
        event(Severity::info, "track_resumed",
              "restarted: resuming " + what + " found streaming; joining it from the mount's state");
    }
  }
  std::string why;
  if (!track_.add(r, why)) spdlog::warn("TrackReference seq {} of track {} ignored: {}", r.seq, r.track_id, why);
}

/// An implausible sample: one Event; in its slot the track goes on from its last valid sample;
/// kMaxRefusedInARow of the current track in a row and the track cannot be followed.
void AxisSupervisor::refuse_reference(const TrackSample& r, const std::string& why) {
  event(Severity::warning, "reference_refused",
        fmt::format("TrackReference seq {} of track {} refused: {}; the track goes on from its valid samples", r.seq,
                    r.track_id, why));
  if (r.track_id != track_.id() || track_.ended()) return;
  track_.fill(r.seq);
  if (++refused_in_a_row_ < kMaxRefusedInARow) return;
  refused_in_a_row_ = 0;
  ignored_tracks_.insert(track_.id());
  track_.end();
  event(Severity::error, "track_unfollowable",
        fmt::format("track {} of '{}': {} samples in a row refused (the last: {}); it cannot be followed, stopping",
                    track_.id(), target_, kMaxRefusedInARow, why));
  if (last_ && (state_ == State::tracking || state_ == State::acquiring)) {
    motion_.reset();
    begin_stop(*last_, State::holding, "the track cannot be followed");
  }
}

double AxisSupervisor::track_time(const Measured& s) const {
  return config_.direct_track ? t_law(s) - static_cast<double>(track_.t0_ns() - run_start_ns_) * 1e-9
                              : static_cast<double>(s.t_ns - track_.t0_ns()) * 1e-9;
}

std::optional<astro::ReferencePoint> AxisSupervisor::track_point(const Measured& s) {
  bool extrapolated = false;
  auto p = track_.at(track_time(s), &extrapolated);
  if (extrapolated && !logged_extrapolation_)
    spdlog::warn("track {}: no reference past {:.1f} s; extrapolating the last sample", track_.id(), track_.last_t_s());
  logged_extrapolation_ = extrapolated;
  return p;
}

void AxisSupervisor::own_stall(double gap_s, std::int64_t now_ns) {
  plant_alive_.own_stall(now_ns);
  event(Severity::warning, "controller_stalled",
        fmt::format("this controller did not run for {:.2f} s (held by the host: overload, swap, SIGSTOP); what it "
                    "missed meanwhile is its own stall, not a lost plant",
                    gap_s));
}

void AxisSupervisor::state_jump(const std::string& why) {
  event(Severity::error, "state_jump", why + "; not tracked: axes braked, waiting for an operator's command");
  if (state_ != State::fault && state_ != State::estop) latch_fault(FaultCode::state_jump, why);  // else braked already
}

void AxisSupervisor::plant_liveliness(int alive, std::int64_t now_ns) {
  switch (plant_alive_.update(alive, now_ns)) {
    case PlantLiveliness::Change::lost:
      event(Severity::error, "plant_lost",
            "no AxisState writer alive (500 ms liveliness lease): lmt-plant lost; its brakes hold the mount");
      return;
    case PlantLiveliness::Change::back:
      event(Severity::info, "plant_back", "an AxisState writer is alive again");
      return;
    case PlantLiveliness::Change::none:
      return;
  }
}

// ---- the control step -------------------------------------------------------------------------

AxisSupervisor::Step AxisSupervisor::step(const Measured& s, bool hold_without_reference) {
  try {
    return control_step(s, hold_without_reference);
  } catch (const IllegalTransition&) {
    return braked_answer(s);  // refuse_transition braked and said so
  }
}

/// The answer after a refused transition: the brakes on (FAULT, or ESTOP kept).
AxisSupervisor::Step AxisSupervisor::braked_answer(const Measured& s) {
  Drive d;
  d.t_ns = s.t_ns;
  d.seq = s.seq;
  d.estop = state_ == State::estop;
  answered_enable_ = false;
  ref_valid_ = false;
  r_ = control::Reference{s.x.q, Eigen::Vector2d::Zero(), Eigen::Vector2d::Zero()};
  ++steps_;
  return {Outcome::answered, d};
}

AxisSupervisor::Step AxisSupervisor::control_step(const Measured& s, bool hold_without_reference) {
  if (!(s.x.q.allFinite() && s.x.qd.allFinite())) {
    if (rate_limited(++bad_states_))
      spdlog::warn("AxisState seq {}: q/qd not finite; not answered ({} so far)", s.seq, bad_states_);
    return {Outcome::invalid, {}};
  }
  if (last_ && s.seq + 1 < last_->seq) plant_restarted(s);
  if (!first_state_ns_) first_state(s);
  last_ = s;
  // The brakes hold the axes at this state (see the header: bumpless brake release).
  const bool held = !config_.direct_track && (s.braked || s.fault || !answered_enable_);
  if (!held && release_pending_) {
    release_pending_ = false;
    if (enabled()) resume_after_brakes(s);
  }
  std::optional<control::Reference> r = follow(s);
  if (!r && !hold_without_reference) return {Outcome::no_reference, {}};
  ref_valid_ = r.has_value() && enabled();
  // Realtime, the reference not here yet: hold where the mount is (not on target).
  if (!r) r = control::Reference{s.x.q, Eigen::Vector2d::Zero(), Eigen::Vector2d::Zero()};
  bool enable = enabled();
  if (enable && held) {  // the releasing command holds the measured state, the law seeded on it
    r = control::Reference{s.x.q, Eigen::Vector2d::Zero(), Eigen::Vector2d::Zero()};
    ref_valid_ = false;
    bank_.brake();
    release_pending_ = true;
  }
  // The load-twist compensation, on a track only (control/load_twist.hpp): the law follows the
  // track plus the tube load's twist; everywhere else it restarts from zero.
  control::Reference r_law = *r;
  const bool twist = load_twist_ && enable && !held && ref_valid_ && state_ == State::tracking;
  if (twist) {
    r_law.q += load_twist_->offset();
    r_law.qd += load_twist_->rate();
  } else if (load_twist_) {
    load_twist_->reset();
  }
  Eigen::Vector2d u = enable ? bank_.update(t_law(s), s.x, r_law) : Eigen::Vector2d::Zero();
  if (twist) load_twist_->update(t_law(s), u, *r, s.x, model_);
  // The soft limits, last, after whichever law: brake rather than go on.
  if (enable && config_.limits) {
    if (const auto why = limits_.violation(s.x)) {
      enable = false;
      u.setZero();
      event(Severity::error, "soft_limit", "soft limit: " + *why + "; axes braked. 'reset', then slew back inside");
      latch_fault(FaultCode::soft_limit, "soft limit: " + *why);
    }
  }
  Drive d;
  d.t_ns = s.t_ns;
  d.seq = s.seq;
  d.tau = u;
  d.enable = enable;
  d.clear_fault = enable && rearm_pending_;
  d.estop = state_ == State::estop;
  answered_enable_ = enable;
  ++steps_;
  r_ = *r;
  err_ = r_law.q - s.x.q;
  // The plant's fault text is for people, quoted (bounded) and never matched: what the fault is,
  // is its FaultCode.
  if (s.fault && !plant_fault_seen_) spdlog::warn("plant reports a fault: {}", bounded(s.fault_reason));
  plant_fault_seen_ = s.fault;
  if (!s.fault) rearm_pending_ = false;  // the plant has cleared it (or never had one)
  if (rearm_pending_ && s.fault) {
    if (!rearm_since_ns_) rearm_since_ns_ = s.t_ns;
    if (s.t_ns - *rearm_since_ns_ > seconds_to_ns(kPlantReleaseTimeout_s)) {
      // It holds for an operator's re-arm that it received itself (or it did not receive one).
      rearm_pending_ = false;
      event(Severity::error, "plant_not_released",
            fmt::format("the plant kept its {} latched {:.0f} s after this controller re-armed: {}; send 'reset' "
                        "again (the plant must receive it itself)",
                        fault_code_name(s.fault_code), kPlantReleaseTimeout_s, bounded(s.fault_reason)));
      if (s.fault_code == FaultCode::estop) latch_estop("the plant's emergency stop not released: " + bounded(s.fault_reason));
      else latch_fault(s.fault_code, "plant fault not released: " + bounded(s.fault_reason));
    }
  } else {
    rearm_since_ns_.reset();
  }
  if (s.fault && !rearm_pending_) {
    if (s.fault_code == FaultCode::estop) {
      if (state_ != State::estop) latch_estop("the plant's emergency stop latched: " + bounded(s.fault_reason));
    } else if (state_ != State::fault && state_ != State::estop && !recover_from_stall(s)) {
      latch_fault(s.fault_code, "plant fault: " + bounded(s.fault_reason) +
                                    "; waiting for an operator command (reset, track, slew, stop)");
    }
  }
  // A latch seen in this step brakes this step's answer too, not only the next one's.
  if (!enabled()) {
    d.tau.setZero();
    d.enable = false;
    d.clear_fault = false;
    answered_enable_ = false;
  }
  d.estop = state_ == State::estop;
  if (steps_ % kStatusEvery == 0) publish_status();
  return {Outcome::answered, d};
}

std::optional<control::Reference> AxisSupervisor::follow(const Measured& s) {
  switch (state_) {
    case State::tracking: {
      const auto p = track_point(s);
      if (!p) {
        if (!track_.has_samples()) return std::nullopt;  // not here yet
        if (!config_.direct_track && track_time(s) < track_.first_t_s()) {
          // Its samples start ahead of now (a gap in the stream): tracking without a reference
          // is never shown.
          event(Severity::warning, "reference_lost",
                fmt::format("track {} of '{}': its samples resume {:.1f} s ahead of now; stopped (acquired again "
                            "when its reference covers now)",
                            track_.id(), target_, track_.first_t_s() - track_time(s)));
          return begin_stop(s, State::reference_lost, "no reference now");
        }
        if (track_time(s) <= track_.last_t_s()) return std::nullopt;  // not here yet
        if (track_.ended()) {
          event(Severity::info, "track_complete",
                fmt::format("track {} of '{}' complete; stopping", track_.id(), target_));
          return begin_stop(s, State::holding, "track of '" + target_ + "' ended");
        }
        event(Severity::warning, "reference_lost",
              fmt::format("track {} of '{}': no reference for {} s past the last sample; stopped (the track is "
                          "acquired again when its reference returns)",
                          track_.id(), target_, Track::kReferenceTimeout_s));
        return begin_stop(s, State::reference_lost, "reference lost");
      }
      advance_corrections(t_law(s));
      guard_corrections(p->q, config_.step_s);
      Eigen::Vector2d guide_rate = Eigen::Vector2d::Zero();
      const Eigen::Vector2d q = p->q + track_offset(p->q, &guide_rate, frame_ ? &*frame_ : nullptr);
      if (config_.limits && !limits_.contains(q)) {
        if (q[1] < limits_.lo()[1])
          event(Severity::warning, "target_set",
                fmt::format("'{}' set below the altitude limit {:.4f} deg at {}; track {} ended, stopping", target_,
                            config_.telescope.limits.min_altitude_deg, format_utc_iso8601(s.t_ns, 1), track_.id()));
        else
          event(Severity::warning, "soft_limit",
                fmt::format("track {} of '{}' leaves the soft limits: {}; stopping", track_.id(), target_,
                            *limits_.outside(q)));
        track_.end();
        return begin_stop(s, State::holding, "the track left the soft limits");
      }
      return control::Reference{q, p->qd + guide_rate, p->qdd};
    }
    case State::acquiring:
      // The join is planned at the first state the track's reference covers.
      if (!motion_ && !start_acquire(s)) return state_ == State::acquiring ? std::nullopt : follow(s);
      return follow_motion(s);
    case State::slewing:
    case State::parking:
    case State::stopping:
      return follow_motion(s);
    case State::reference_lost:
      if (!track_.ended() && track_point(s)) {
        event(Severity::info, "reference_back",
              fmt::format("track {} of '{}': its reference is back; acquiring it again", track_.id(), target_));
        begin_acquire("reference back");
        return follow(s);
      }
      if (motion_) return follow_motion(s);
      return control::Reference{hold_, Eigen::Vector2d::Zero(), Eigen::Vector2d::Zero()};
    case State::holding:
    case State::parked:
      return control::Reference{hold_, Eigen::Vector2d::Zero(), Eigen::Vector2d::Zero()};
    case State::idle:
    case State::fault:
    case State::estop:
      return control::Reference{s.x.q, Eigen::Vector2d::Zero(), Eigen::Vector2d::Zero()};
  }
  return std::nullopt;
}

/// The planned motion of slewing, parking, stopping, acquiring (once planned) and the stop of
/// reference_lost; at its end, the state it leads to.
std::optional<control::Reference> AxisSupervisor::follow_motion(const Measured& s) {
  const double t = t_law(s);
  std::optional<astro::ReferencePoint> target;
  if (motion_->onto_track) {
    target = track_point(s);
    if (!target) {  // the track's reference is gone (or ended) before the join completed
      motion_.reset();
      if (track_.ended()) return begin_stop(s, State::holding, "the track's reference ended during its acquisition");
      event(Severity::warning, "reference_lost",
            fmt::format("track {} of '{}': no reference for {} s past the last sample while acquiring it; stopped",
                        track_.id(), target_, Track::kReferenceTimeout_s));
      return begin_stop(s, State::reference_lost, "the track's reference ended during its acquisition");
    }
    target->q += track_offset(target->q);
  }
  const auto p = target ? motion_->plan.at(t, *target) : motion_->plan.at(t);
  if (t >= motion_->plan.end_s()) {
    if (motion_->onto_track) {
      motion_.reset();
      enter(State::tracking, fmt::format("on track {} of '{}'", track_.id(), target_));
    } else {
      hold_ = motion_->plan.at(motion_->plan.end_s()).q;
      const std::string purpose = motion_->purpose;
      motion_.reset();
      if (state_ == State::reference_lost) {
        spdlog::info("stopped; waiting for the reference of track {}", track_.id());
      } else {
        end_slew_command(AckState::complete, "");
        enter(state_ == State::parking ? State::parked : State::holding,
              state_ == State::parking ? "parked" : purpose + " complete");
      }
    }
  }
  return control::Reference{p.q, p.qd, p.qdd};
}

/// The first state this supervisor sees. After a restart of the controller it tells what the
/// plant holds: a latched emergency stop stays latched here; a watchdog fault (the previous
/// controller stopped answering) is cleared, since this start is its remedy, and a track still
/// streaming is resumed.
void AxisSupervisor::first_state(const Measured& s) {
  first_state_ns_ = s.t_ns;
  run_start_ns_ = s.t_ns - seconds_to_ns(t_law(s));
  if (config_.direct_track) return;
  started_by_restart_ = s.commands_received > 0;  // another controller commanded this plant before
  if (!s.fault) return;
  if (s.fault_code == FaultCode::estop) {
    require_transition(State::estop, "first state: the plant's emergency stop latched");
    state_ = State::estop;
    fault_code_ = FaultCode::estop;
    event(Severity::warning, "estop_latched", "started with the plant's emergency stop latched; it stays until 'reset'");
  } else if (s.fault_code == FaultCode::watchdog && !s.operator_needed) {
    require_transition(State::holding, "first state: the plant's watchdog cleared");
    rearm_pending_ = true;
    hold_ = s.x.q;
    state_ = State::holding;
    event(Severity::info, "recovered",
          "started with the plant braked by its watchdog (the previous controller stopped answering): cleared; "
          "holding the current position, resuming any track streaming");
  }
}

/// The plant's watchdog braked the axes while this supervisor was in charge: it gave no valid
/// command for 50 ms (stalled: a loaded host, a swap storm), and answers again now. That is
/// safe to resume from the braked state, at most stall_recoveries times in stall_window_s;
/// beyond that, or for any other fault, the fault stays latched for the operator. Returns
/// whether it re-armed.
bool AxisSupervisor::recover_from_stall(const Measured& s) {
  // A latch the plant holds for an operator (escalated) costs no recovery: only an operator's reset helps.
  if (config_.direct_track || state_ == State::idle || s.fault_code != FaultCode::watchdog || s.operator_needed)
    return false;
  if (!stall_budget_.take(s.t_ns)) {
    event(Severity::error, "stall_fault",
          fmt::format("the plant's watchdog braked the axes again ({} recoveries within {} s already): latched until "
                      "an operator's command",
                      stall_budget_.used(), stall_budget_.window_s()));
    latch_fault(FaultCode::stall, "stalled: the plant's watchdog braked the axes " +
                                      std::to_string(stall_budget_.used() + 1) + " times within " +
                                      format_number(stall_budget_.window_s()) + " s");
    return true;  // latched here, as STALL
  }
  rearm_pending_ = true;
  event(Severity::warning, "recovered",
        fmt::format("the plant's watchdog braked the axes (this controller gave no valid command for 50 ms: stalled); "
                    "running again, re-armed ({} of {} within {} s): holding the measured state until the plant "
                    "releases its brakes, then resuming the {} from the measured state",
                    stall_budget_.used(), stall_budget_.count(), stall_budget_.window_s(), mode_name(mode())));
  return true;
}

/// The plant's step count went back: lmt-plant restarted (its state may differ from before).
void AxisSupervisor::plant_restarted(const Measured& s) {
  event(Severity::warning, "plant_restarted",
        fmt::format("lmt-plant restarted (step {} after {}); re-planning the {} from its state", s.seq, last_->seq,
                    mode_name(mode())));
  last_ = s;
  run_start_ns_ = s.t_ns - seconds_to_ns(t_law(s));
  if (!config_.direct_track) replan(s, "lmt-plant restarted");
}

void AxisSupervisor::replan(const Measured& s, const std::string& why) {
  switch (state_) {
    case State::tracking:
    case State::acquiring:
      begin_acquire(why);
      return;
    case State::slewing:
    case State::parking:
    case State::stopping:
    case State::holding:
    case State::parked: {
      const bool moving = motion_.has_value();
      const Eigen::Vector2d to = moving ? motion_->plan.at(motion_->plan.end_s()).q : hold_;
      const std::string purpose = moving ? motion_->purpose : "restore";
      plan_fixed(s, to, purpose);
      const State next = state_ == State::parked ? State::parking : state_ == State::holding ? State::stopping : state_;
      enter(next, fmt::format("{}: {} to {:.4f} {:.4f} deg re-planned ({:.1f} s)", why, purpose, to[0] / kRad,
                              to[1] / kRad, motion_->plan.duration_s()));
      announce_replanned();
      return;
    }
    case State::reference_lost:
      if (motion_) plan_fixed(s, motion_->plan.at(motion_->plan.end_s()).q, "stop");
      else plan_fixed(s, hold_, "restore");
      return;
    case State::idle:
    case State::fault:
    case State::estop:
      return;
  }
}

/// The first step the brakes no longer hold the axes after this supervisor, enabled, held the
/// measured state through them: what was being followed resumes from the measured state.
void AxisSupervisor::resume_after_brakes(const Measured& s) {
  const std::string why = "brakes released";
  switch (state_) {
    case State::tracking:
    case State::acquiring:
      begin_acquire(why);  // joined again from the measured state
      return;
    case State::slewing:
    case State::parking:
      if (motion_) {
        const Eigen::Vector2d to = motion_->plan.at(motion_->plan.end_s()).q;
        plan_fixed(s, to, motion_->purpose);
        spdlog::info("{}: {} to {:.4f} {:.4f} deg planned again from the measured state ({:.1f} s)", why,
                     motion_->purpose, to[0] / kRad, to[1] / kRad, motion_->plan.duration_s());
        announce_replanned();
      }
      return;
    case State::stopping:
    case State::reference_lost:
      if (state_ == State::stopping || motion_) {  // the brakes stopped the mount: the stop has ended
        motion_.reset();
        hold_ = s.x.q;
        if (state_ == State::stopping) enter(State::holding, why + ": at rest, holding the current position");
        return;
      }
      [[fallthrough]];
    case State::holding:
    case State::parked: {
      const Eigen::Vector2d e = (hold_ - s.x.q) / kArcsec;
      if (e.cwiseAbs().maxCoeff() <= config_.telescope.limits.on_target_arcsec) return;
      plan_fixed(s, hold_, "restore");  // back to the held position by a planned motion
      if (state_ != State::reference_lost)
        enter(state_ == State::parked ? State::parking : State::stopping,
              fmt::format("{}: restoring the held position ({:.1f} s)", why, motion_->plan.duration_s()));
      return;
    }
    case State::idle:
    case State::fault:
    case State::estop:
      return;
  }
}

// ---- planned motion ---------------------------------------------------------------------------

/// Acquiring the current track: planned at the first state its reference covers.
void AxisSupervisor::begin_acquire(const std::string& why) {
  motion_.reset();
  end_slew_command(AckState::superseded, "superseded: " + why);
  enter(State::acquiring, why + ": acquiring the track");
}

bool AxisSupervisor::start_acquire(const Measured& s) {
  const double tt = track_time(s);
  const auto target = track_point(s);
  if (!target || !track_.known_ahead(tt)) return false;
  astro::ReferencePoint t = *target;
  t.q += track_offset(t.q);
  try {
    const motion::TargetBounds b = track_.bounds(config_.telescope.limits, tt);
    Eigen::Vector2d qd = s.x.qd, qdd = followed_acceleration(answered_enable_, r_, s.x.qd);
    for (int i = 0; i < 2; ++i) {  // inside the room the target leaves (JoinPlan's reduced limits)
      const motion::AxisLimits& L = limits_plan_[static_cast<std::size_t>(i)];
      double ev = qd[i] - t.qd[i], ea = qdd[i] - t.qdd[i];
      hold_plan_start(ev, ea, {L.v - b.v[i], L.a - b.a[i], L.j - b.j[i]});
      qd[i] = t.qd[i] + ev;
      qdd[i] = t.qdd[i] + ea;
    }
    motion_.emplace(Motion{motion::JoinPlan(t_law(s), s.x.q, qd, t, limits_plan_, b, qdd), true, "acquire"});
  } catch (const ConfigError& e) {
    event(Severity::error, "acquire_failed",
          fmt::format("track {} of '{}' cannot be joined: {}", track_.id(), target_, e.what()));
    begin_stop(s, State::holding, "the track cannot be joined");
    return false;
  }
  spdlog::info("acquiring track {} of '{}': join planned over {:.2f} s", track_.id(), target_,
               motion_->plan.duration_s());
  publish_status();  // its ETA, for the track's command (TrackAcks) and everyone
  return true;
}

void AxisSupervisor::plan_fixed(const Measured& s, const Eigen::Vector2d& to, const std::string& purpose) {
  Eigen::Vector2d qd = s.x.qd, qdd = followed_acceleration(answered_enable_, r_, s.x.qd);
  for (int i = 0; i < 2; ++i) hold_plan_start(qd[i], qdd[i], limits_plan_[static_cast<std::size_t>(i)]);
  // hold_plan_start leaves both of AxisProfile's starts within v: the plan cannot be refused.
  motion_.emplace(Motion{motion::JoinPlan::to_fixed(t_law(s), s.x.q, qd, to, limits_plan_, qdd), false, purpose});
}

/// A controlled deceleration from the state to rest within the planner's limits, then `then`
/// (holding, or reference_lost) where it ends. Returns the reference at this instant. The stop
/// continues the acceleration of the reference being followed: a park decelerating towards its
/// end stops there, not beyond (from zero acceleration it passed it by up to v a / 2j, 0.59 deg).
control::Reference AxisSupervisor::begin_stop(const Measured& s, State then, const std::string& why) {
  end_slew_command(AckState::failed, "interrupted: " + why);
  Eigen::Vector2d to = s.x.q;
  const Eigen::Vector2d qdd = followed_acceleration(answered_enable_, r_, s.x.qd);
  for (int i = 0; i < 2; ++i) {  // from the start plan_fixed takes
    double v = s.x.qd[i], a = qdd[i];
    hold_plan_start(v, a, limits_plan_[static_cast<std::size_t>(i)]);
    to[i] += motion::stopping_distance(v, a, limits_plan_[static_cast<std::size_t>(i)]);
  }
  plan_fixed(s, to, "stop");
  hold_ = to;
  if (then != State::reference_lost) target_.clear();  // held where it stops (reference_lost resumes its track)
  enter(then == State::reference_lost ? State::reference_lost : State::stopping,
        fmt::format("{}: decelerating to rest in {:.2f} s", why, motion_->plan.duration_s()));
  const auto p = motion_->plan.at(t_law(s));
  return control::Reference{p.q, p.qd, p.qdd};
}

// ---- operator commands ------------------------------------------------------------------------

const Measured& AxisSupervisor::require_state() const {
  if (!last_) throw ConfigError("no AxisState received yet (is lmt-plant running?)");
  return *last_;
}

void AxisSupervisor::set_pointing_model(std::shared_ptr<const astro::PointingModel> m, std::int64_t id) {
  config_.pointing_model = std::move(m);
  pointing_model_id_ = id;
}

/// Motion is refused while the emergency stop is latched or the mount is parked; the reason
/// says what would work.
void AxisSupervisor::require_movable(const std::string& what) const {
  require_state();
  if (state_ == State::estop) throw ConfigError(what + ": the emergency stop is latched; send 'reset' first");
  if (state_ == State::parked) throw ConfigError(what + ": the mount is parked; send 'unpark' first");
}

/// A slew completes when the planned motion has ended; another motion command fails it. The
/// azimuth is reached at its axis angle inside the cable-wrap range nearest the mount's.
double AxisSupervisor::do_slew(const std::string& id, const Json& args) {
  const auto a = service::parse_slew(args, config_.telescope.limits);
  require_movable("slew");
  if (const auto& m = config_.pointing_model; m && !m->empty()) {
    // On the sky: the axis angles are the pointing model's; they must lie inside the soft limits.
    const astro::AzEl q = m->sky_to_axis({a.az_deg * kRad, a.alt_deg * kRad});
    const auto& lim = config_.telescope.limits;
    if (q.el_rad < lim.min_altitude_deg * kRad || q.el_rad > lim.max_altitude_deg * kRad)
      throw ConfigError(fmt::format("slew: alt {} deg on the sky is the axis angle {:.6f} deg after the pointing model "
                                    "'{}', outside the soft limits [{}, {}] deg",
                                    a.alt_deg, q.el_rad / kRad, m->name(), lim.min_altitude_deg,
                                    lim.max_altitude_deg));
    return start_slew(id, q.az_rad / kRad, q.el_rad / kRad, State::slewing,
                      fmt::format("az {:.4f} alt {:.4f}", a.az_deg, a.alt_deg));
  }
  return start_slew(id, a.az_deg, a.alt_deg, State::slewing);
}

/// Slews to the park position of telescope.json and stays there, refusing motion until 'unpark'.
double AxisSupervisor::do_park(const std::string& id, const Json& args) {
  service::parse_no_args(args, "park");
  require_state();
  if (state_ == State::estop) throw ConfigError("park: the emergency stop is latched; send 'reset' first");
  if (state_ == State::parked) throw ConfigError("park: already parked");
  const auto& park = config_.telescope.limits.park_deg;
  return start_slew(id, park[0], park[1], State::parking);
}

double AxisSupervisor::start_slew(const std::string& id, double az, double alt, State to_state,
                                  const std::string& sky) {
  const Measured& s = *last_;
  const std::string purpose = to_state == State::parking ? "park" : "slew";
  const Eigen::Vector2d to(limits_.azimuth_axis_angle(az * kRad, s.x.q[0]), alt * kRad);
  plan_fixed(s, to, purpose);
  target_ = to_state == State::parking ? "park" : !sky.empty() ? sky : fmt::format("az {:.4f} alt {:.4f}", az, alt);
  track_.end();  // a slew leaves the track
  if (state_ == State::fault) rearm(purpose);
  end_slew_command(AckState::superseded, "superseded by " + purpose + " " + id);
  slew_command_ = id;
  enter(to_state, fmt::format("{} to {} (axis angles {:.4f} {:.4f} deg, {:.1f} s)", purpose, target_, to[0] / kRad,
                              to[1] / kRad, motion_->plan.duration_s()));
  return motion_->plan.duration_s();
}

void AxisSupervisor::end_slew_command(AckState state, const std::string& reason) {
  if (slew_command_.empty()) return;
  const std::string id = std::exchange(slew_command_, std::string());
  desk_.ack(id, state, reason);
  spdlog::info("slew {}: {}{}{}", id, ack_state_name(state), reason.empty() ? "" : ": ", reason);
}

/// The slew or park under way was planned again (brakes released, a plant restart): its command
/// is told the new expected duration (IN_PROGRESS), and so is everyone (the status).
void AxisSupervisor::announce_replanned() {
  if (!motion_) return;
  if (!slew_command_.empty()) desk_.ack(slew_command_, AckState::in_progress, "", motion_->plan.duration_s());
  publish_status();
}

/// A controlled deceleration: a planned stop from the current velocity to rest, within the slew
/// limits (hold where it ends); at rest already, hold the current position.
void AxisSupervisor::do_stop(const Json& args) {
  service::parse_no_args(args, "stop");
  const Measured& s = require_state();
  if (state_ == State::estop)
    throw ConfigError("stop: the emergency stop is latched (the axes are braked); send 'reset' first");
  if (state_ == State::parked) {  // at rest already, and stays parked
    spdlog::info("stop: parked, at rest");
    return;
  }
  track_.end();  // a stop leaves the track
  target_.clear();  // and its target: the mount holds where it stops
  const bool braked = state_ == State::fault || state_ == State::idle;
  if (state_ == State::fault) rearm("stop");
  if (braked || s.x.qd.cwiseAbs().maxCoeff() < 1e-9) {
    end_slew_command(AckState::failed, "interrupted: stop");
    motion_.reset();
    hold_ = s.x.q;
    enter(State::holding, "stop: holding the current position");
    return;
  }
  begin_stop(s, State::holding, "stop");
}

/// Immediate brake: the supervisor asks for nothing (the plant brakes the axes and latches the
/// stop, so that it outlives this controller) until 'reset'.
void AxisSupervisor::do_estop(const Json& args) {
  service::parse_no_args(args, "estop");
  motion_.reset();
  track_.end();
  end_slew_command(AckState::failed, "interrupted: emergency stop");
  fault_code_ = FaultCode::estop;
  target_.clear();  // braked: no target any more
  enter(State::estop, "emergency stop by the operator; axes braked until 'reset'");
}

/// Clears a latched emergency stop or plant fault; the mount then holds where it is.
void AxisSupervisor::do_reset(const Json& args) {
  service::parse_no_args(args, "reset");
  const Measured& s = require_state();
  if (state_ != State::fault && state_ != State::estop)
    throw ConfigError(std::string("reset: nothing to reset (mode ") + mode_name(mode()) + ", no fault latched)");
  rearm("reset");
  motion_.reset();
  hold_ = s.x.q;
  fault_code_ = FaultCode::none;
  target_.clear();  // holding where the brakes left it, not any target
  enter(State::holding, "reset: holding the current position");
}

/// A pointing offset added to the track's reference, az and alt in arcsec (absolute: 0 0 clears
/// it). Only while tracking; cleared by a new track.
void AxisSupervisor::do_offset(const Json& args) {
  const auto [daz, dalt] = service::parse_offset(args, config_.telescope.limits);
  if (state_ != State::tracking)
    throw ConfigError(std::string("offset: only while tracking (mode ") + mode_name(mode()) + "); start a track first");
  if (track_.has_samples()) {
    const Eigen::Vector2d q = track_.last_q() + Eigen::Vector2d(daz, dalt) * kArcsec;
    if (const auto why = limits_.outside(q)) throw ConfigError("offset: would take the " + *why);
  }
  offset_ = {daz * kArcsec, dalt * kArcsec};
  spdlog::info("pointing offset now az {} arcsec, alt {} arcsec", format_number(daz), format_number(dalt));
  publish_status();
}

/// `guide` / `jog`: a correction on the sky at a rate for a time, on top of the track, turned into
/// az/alt at every step at the mount's place (track_offset). COMPLETE when its time is over (a jog
/// also when its sky offset reaches max_offset_arcsec), SUPERSEDED by the next one on the same sky
/// axis or a new track, FAILED when tracking ends. A guide that would take the guiding beyond
/// max_offset_arcsec is refused.
double AxisSupervisor::do_guide(const std::string& id, const Json& args, const std::string& name) {
  const service::GuideArgs g = service::parse_guide(args, name);
  if (state_ != State::tracking)
    throw ConfigError(name + ": only while tracking (mode " + mode_name(mode()) + "); start a track first");
  const bool ew = g.direction == service::SkyDirection::east || g.direction == service::SkyDirection::west;
  const double sign = g.direction == service::SkyDirection::north || g.direction == service::SkyDirection::east ? 1 : -1;
  const astro::SkyOffsetFrame f = astro::sky_offset_frame(r_.q[0], r_.q[1], config_.latitude_deg * kRad);
  // RA at `rate` times the sidereal rate moves the sky by cos(dec) of it.
  const double rate = sign * g.rate * service::kSiderealArcsecPerS * kArcsec * (ew ? std::cos(f.dec_rad) : 1.0);
  // Its rate on the axes here (1 / cos alt in azimuth): at most a tenth of the slew limit per axis,
  // a velocity step the law takes without nearing the drive's envelope (jog at 64x sidereal is
  // 0.27 deg/s on the sky; towards the zenith its azimuth rate grows past that bound).
  const Eigen::Vector2d axis_rate = f.jacobian.col(ew ? 0 : 1) * rate;
  for (int i = 0; i < 2; ++i) {
    const double bound = kMaxCorrectionFraction * config_.telescope.limits.v_max_deg_s[i] * kRad;
    if (std::abs(axis_rate[i]) > bound)
      throw ConfigError(fmt::format("{}: {} x sidereal {} is {:.3f} deg/s of {} here, beyond the {:.3f} deg/s a "
                                    "correction may take (a tenth of v_max_deg_s); use a slower rate",
                                    name, format_number(g.rate), args.value("direction", ""),
                                    std::abs(axis_rate[i]) / kRad, i == 0 ? "azimuth" : "altitude", bound / kRad));
  }
  const double now = t_law(require_state());
  advance_corrections(now);
  const int axis = ew ? 0 : 1;
  const double max = config_.telescope.limits.max_offset_arcsec * kArcsec;
  if (name == "guide" && std::abs(sky_offset_[axis] + rate * g.duration_s) > max)
    throw ConfigError(fmt::format("guide: the guiding {} would reach {:.1f} arcsec, beyond max_offset_arcsec {}; a new "
                                  "track starts without it",
                                  ew ? "east-west" : "north-south", (sky_offset_[axis] + rate * g.duration_s) / kArcsec,
                                  format_number(config_.telescope.limits.max_offset_arcsec)));
  if (auto& c = corrections_[axis]) {
    desk_.ack(c->id, g.duration_s > 0 ? AckState::superseded : AckState::complete,
              (g.duration_s > 0 ? "superseded by " : "ended by ") + name + " " + id);
    c.reset();
  }
  corrections_[axis] = SkyCorrection{id, name, g.duration_s > 0 ? rate : 0.0, now + g.duration_s};
  spdlog::info("{} {}: {} at {} x sidereal for {} s", name, id, args.value("direction", ""), format_number(g.rate),
               format_number(g.duration_s));
  return g.duration_s;
}

void AxisSupervisor::advance_corrections(double t_s) {
  const double from = corrections_t_s_;
  corrections_t_s_ = t_s;
  const double max = config_.telescope.limits.max_offset_arcsec * kArcsec;
  for (int i = 0; i < 2; ++i) {
    auto& c = corrections_[static_cast<std::size_t>(i)];
    if (!c) continue;
    const double to = std::min(t_s, c->end_s);
    if (to > from) sky_offset_[i] += c->rate_rad_s * (to - from);
    if (std::abs(sky_offset_[i]) >= max) {  // a jog stops at the bound (a guide was refused before it)
      sky_offset_[i] = std::copysign(max, sky_offset_[i]);
      desk_.ack(c->id, AckState::complete, "stopped at max_offset_arcsec");
      c.reset();
    } else if (t_s >= c->end_s) {
      desk_.ack(c->id, AckState::complete, "");
      c.reset();
    }
  }
}

void AxisSupervisor::end_corrections(AckState state, const std::string& reason) {
  for (auto& c : corrections_)
    if (c) {
      desk_.ack(c->id, state, reason);
      c.reset();
    }
}

void AxisSupervisor::guard_corrections(const Eigen::Vector2d& q, double h_s) {
  if (sky_offset_.isZero() && !corrections_[0] && !corrections_[1]) {
    frame_.reset();
    return;
  }
  std::optional<Eigen::Matrix2d> J;
  try {
    J = astro::sky_offset_frame(q[0], q[1], config_.latitude_deg * kRad).jacobian;
  } catch (const ConfigError&) {
  }
  std::string why;
  if (!J) {
    why = "the mount is at the zenith or the pole, where RA/Dec has no az/alt direction";
  } else if (frame_) {
    const Eigen::Vector2d swing = (*J - *frame_) * sky_offset_ / h_s;
    for (int i = 0; i < 2 && why.empty(); ++i)
      if (std::abs(swing[i]) > kMaxCorrectionFraction * config_.telescope.limits.v_max_deg_s[i] * kRad)
        why = fmt::format("here the guiding's {} would change at {:.3f} deg/s by itself (the field turns fast near "
                          "the zenith), beyond a tenth of v_max_deg_s",
                          i == 0 ? "azimuth" : "altitude", std::abs(swing[i]) / kRad);
  }
  if (why.empty()) {
    frame_ = J;
    return;
  }
  const Eigen::Matrix2d last = frame_ ? *frame_ : Eigen::Matrix2d::Zero();
  offset_ += last * sky_offset_;  // where the axes are now, kept
  event(Severity::warning, "guide_folded",
        fmt::format("{}: the guiding ({:.1f}, {:.1f} arcsec east, north) is kept as a fixed az/alt offset of "
                    "({:.1f}, {:.1f}) arcsec from now on; guide and jog end",
                    why, sky_offset_[0] / kArcsec, sky_offset_[1] / kArcsec, (last * sky_offset_)[0] / kArcsec,
                    (last * sky_offset_)[1] / kArcsec));
  sky_offset_.setZero();
  frame_.reset();
  end_corrections(AckState::failed, why);
}

Eigen::Vector2d AxisSupervisor::track_offset(const Eigen::Vector2d& q, Eigen::Vector2d* rate,
                                             const Eigen::Matrix2d* frame) const {
  const bool moving = corrections_[0] || corrections_[1];
  if (sky_offset_.isZero() && !moving) return offset_;
  try {
    const Eigen::Matrix2d J = frame ? *frame : astro::sky_offset_frame(q[0], q[1], config_.latitude_deg * kRad).jacobian;
    if (rate) {
      Eigen::Vector2d v = Eigen::Vector2d::Zero();
      for (int i = 0; i < 2; ++i)
        if (const auto& c = corrections_[static_cast<std::size_t>(i)]; c && corrections_t_s_ < c->end_s) v[i] = c->rate_rad_s;
      *rate = J * v;
    }
    return offset_ + J * sky_offset_;
  } catch (const ConfigError&) {
    return offset_;  // at the zenith or the pole (the keyhole refuses tracks there)
  }
}

void AxisSupervisor::do_unpark(const Json& args) {
  service::parse_no_args(args, "unpark");
  if (state_ != State::parked)
    throw ConfigError(state_ == State::parking ? "unpark: still slewing to the park position; wait for it, or 'stop'"
                                               : "unpark: the mount is not parked");
  enter(State::holding, "unparked: motion commands accepted again");
}

void AxisSupervisor::do_controller(const Json& args) {
  const std::string name = service::parse_controller(args);
  if (!enabled() && !answered_enable_) {
    // Idle, a fault or an estop, and the last answer the plant got braked the axes: no law's
    // torque reaches them, so the law changes now (ControllerBank::brake) and the status shows
    // it, not at the next enabled step. (Not between a change to FAULT or ESTOP and the braked
    // answer that follows it: the plant still applies the last law's torque until then.)
    const std::string before(bank_.active());
    bank_.brake();
    bank_.request_switch(name);
    spdlog::info("control law {} -> {} (axes braked: the new law starts at the brake release)", before, name);
    if (last_) publish_status();  // before the first AxisState there is no status to show
    return;
  }
  bank_.request_switch(name);
  spdlog::info("control law {} -> {} at the next control step", bank_.active(), name);
}

void AxisSupervisor::do_gains(const Json& args) {
  const auto g = service::parse_gains(args);
  bank_.configure(g.controller, g.gains);  // validates all first; ConfigError -> rejected, nothing changed
  spdlog::info("gains of {} now {}", g.controller, bank_.gains(g.controller).dump());
}

// ---- state and outputs ------------------------------------------------------------------------

void AxisSupervisor::enter(State s, const std::string& why) {
  require_transition(s, why);
  // A slew command ends with the motion it started: COMPLETE is answered before this, so any
  // other change of state fails it.
  if (s != State::slewing && s != State::parking) end_slew_command(AckState::failed, "interrupted: " + why);
  if (s != State::tracking) end_corrections(AckState::failed, "interrupted: " + why);
  if (s != state_) spdlog::info("state {} -> {} ({}): {}", state_name(state_), state_name(s), mode_name(mode_of(s)), why);
  else spdlog::info("state {}: {}", state_name(s), why);
  if (s != State::fault && s != State::estop) fault_code_ = FaultCode::none;
  state_ = s;
  publish_status();
}

void AxisSupervisor::require_transition(State to, const std::string& why) {
  if (!transition_allowed(state_, to)) refuse_transition(to, why);
}

/// A change of state the table does not have: the supervisor's own logic is wrong, so the axes
/// brake (FAULT until an operator's command; an ESTOP stays latched), loudly, and the function
/// that asked is not continued (transitions.hpp says why this is the safe answer).
void AxisSupervisor::refuse_transition(State to, const std::string& why) {
  const IllegalTransition e(state_, to, why);
  const bool estop = state_ == State::estop;
  spdlog::critical("{}; axes braked, {}", e.what(),
                   estop ? "the emergency stop stays latched until 'reset'" : "FAULT until an operator's command");
  event(Severity::error, "illegal_transition",
        std::string(e.what()) + (estop ? "; axes braked, the emergency stop stays latched until 'reset'"
                                       : "; axes braked in FAULT until an operator's command (reset, stop, slew)"));
  rearm_pending_ = false;  // nothing asks the plant to release its brakes
  if (estop) {
    motion_.reset();
    track_.end();
    target_.clear();
    publish_status();
  } else {
    latch_fault(FaultCode::none, e.what());  // allowed from every state (static_assert in transitions.hpp)
  }
  throw e;
}

void AxisSupervisor::latch_fault(FaultCode code, const std::string& why) {
  motion_.reset();
  track_.end();
  fault_code_ = code;
  target_.clear();
  enter(State::fault, why);
}

/// The plant's emergency stop (an operator's, heard by the plant before this controller, or the
/// plant's own): shown as what it is, ESTOP until 'reset', never as a plant FAULT that a track or
/// a slew would re-arm.
void AxisSupervisor::latch_estop(const std::string& why) {
  motion_.reset();
  track_.end();
  fault_code_ = FaultCode::estop;
  target_.clear();
  enter(State::estop, why + "; axes braked until 'reset'");
}

/// An operator's command after a plant fault: the next commands ask the plant to clear it.
void AxisSupervisor::rearm(const std::string& by) {
  rearm_pending_ = true;
  spdlog::info("re-armed by '{}': asking the plant to clear its fault", by);
  // The return of the latched alarms (supervisor/alarms.hpp): whose command cleared what.
  const std::string what = state_ == State::estop ? std::string("the emergency stop")
                                                  : std::string("the fault (") + fault_code_name(fault_code_) + ")";
  const std::string& who = desk_.current_operator();
  event(Severity::info, "rearmed",
        what + " cleared by " + (who.empty() && by == "track" ? std::string("a new track")
                                                               : CommandDesk::operator_label(who) + "'s '" + by + "'"));
}

void AxisSupervisor::event(Severity severity, const std::string& code, const std::string& text) {
  out_.event(last_ ? last_->t_ns : 0, severity, code, text);
}

const Status& AxisSupervisor::status() {
  Status& st = status_;
  st.t_ns = last_ ? last_->t_ns : 0;
  st.state = state_;
  st.mode = mode();
  st.controller = std::string(bank_.active());
  st.target = target_;
  st.q = last_ ? last_->x.q : Eigen::Vector2d::Zero();
  st.qd = last_ ? last_->x.qd : Eigen::Vector2d::Zero();
  st.ref = r_.q;
  st.err_arcsec = err_ / kArcsec;
  const double tol = config_.telescope.limits.on_target_arcsec;
  // On target only with a target: a hold after a stop, an estop's reset or a fault has none.
  st.on_target = (st.mode == Mode::tracking || st.mode == Mode::holding) && last_ && ref_valid_ && !target_.empty() &&
                 std::abs(st.err_arcsec[0]) < tol && std::abs(st.err_arcsec[1]) < tol;
  st.fault = last_ && last_->fault;
  st.fault_reason = last_ ? last_->fault_reason : "";
  st.fault_code = st.mode == Mode::fault ? fault_code_ : last_ ? last_->fault_code : FaultCode::none;
  st.steps = steps_;
  st.switches = static_cast<std::uint64_t>(bank_.switches());
  st.parked = state_ == State::parked;
  st.estop = state_ == State::estop;
  st.offset_arcsec = offset_ / kArcsec;
  st.eta_s = motion_ && last_ ? std::max(0.0, motion_->plan.end_s() - t_law(*last_)) : -1.0;
  st.motion_command = slew_command_;
  const bool on_track = state_ == State::acquiring || state_ == State::tracking || state_ == State::reference_lost;
  st.track_id = on_track ? track_.id() : 0;
  st.pointing_model_id = pointing_model_id_;
  st.guide_arcsec = sky_offset_ / kArcsec;
  st.pointing_model = config_.pointing_model && !config_.pointing_model->empty() ? config_.pointing_model->name() : "none";
  return st;
}

void AxisSupervisor::publish_status() { out_.status(status()); }

}  // namespace lmt::supervisor
