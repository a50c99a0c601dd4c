#include "mirror/supervisor.hpp"

#include <spdlog/spdlog.h>

#include <cmath>
#include <limits>

namespace lmt::mirror {

namespace {

constexpr double kAverage_s = 1.0;  // averaging time of the reported focal error
constexpr double kFlatRate = 0.1;   // rad/s: slower, the surface is reported flat (f > 490 m)
constexpr std::uint64_t kStatusEvery = 100;  // steps between two periodic MirrorStatus

}  // namespace

const char* to_string(MirrorMode m) {
  switch (m) {
    case MirrorMode::kStopped: return "STOPPED";
    case MirrorMode::kSpinningUp: return "SPINNING_UP";
    case MirrorMode::kSettling: return "SETTLING";
    case MirrorMode::kReady: return "READY";
    case MirrorMode::kSpinningDown: return "SPINNING_DOWN";
    case MirrorMode::kFault: return "FAULT";
  }
  return "?";
}

std::string MirrorTarget::describe() const {
  return stopped ? std::string("stopped (spin-down to rest)") : fmt::format("focal length {} m", focal_length_m);
}

Json SavedMirrorTarget::to_json() const {
  Json j{{"_doc", "lmt-mirror-controller: the operator's mirror target; a restart after a crash resumes it when the "
                  "plant's mirror watchdog latched (--state-file)"},
         {"target", target.stopped ? "stopped" : "focal-length"},
         {"ended", ended},
         {"t_ns", t_ns}};
  if (!target.stopped) j["focal_length_m"] = target.focal_length_m;
  return j;
}

SavedMirrorTarget SavedMirrorTarget::from_json(const Json& j, const std::string& context) {
  ObjectReader r(j, context);
  SavedMirrorTarget s;
  s.target.stopped = r.one_of("target", {"focal-length", "stopped"}) == "stopped";
  if (!s.target.stopped) s.target.focal_length_m = r.number("focal_length_m", Range::positive());
  s.ended = r.boolean_or("ended", false);
  s.t_ns = r.integer_or("t_ns", 0, std::numeric_limits<std::int64_t>::max(), 0);
  r.finish();
  return s;
}

MirrorSupervisor::MirrorSupervisor(const MirrorParams& params, const SpinGains& gains, double ready_hold_s)
    : params_(params), law_(params, gains), ready_hold_s_(ready_hold_s) {}

void MirrorSupervisor::restore(const SavedMirrorTarget& s) {
  if (s.ended) {
    spdlog::info("saved target {} had ended (a clean stop); nothing to resume", s.target.describe());
    return;
  }
  saved_ = s.target;
}

MirrorOutput MirrorSupervisor::step(const MirrorInput& in) {
  MirrorOutput out;
  const MirrorMeasurement& m = in.m;
  if (!std::isfinite(m.w_c_rad_s) || !std::isfinite(m.i_a)) {
    if (++bad_ < 10 || bad_ % 1000 == 0) spdlog::warn("MirrorState seq {}: not finite; not answered", in.seq);
    return out;
  }
  now_ = in.t_ns;
  const bool fault = in.fault;
  if (saved_) resume_saved(in, out.events);
  else if (fault && !fault_ && !rearmed_ && steps_ > 0) recover_from_stall(in, out.events);
  const double t = static_cast<double>(in.seq) * params_.step_s;
  out.voltage_v = law_.update(t, m);
  out.clear_fault = rearmed_;
  out.answered = true;
  ++steps_;
  omega_ = m.w_c_rad_s;
  // The focal error estimate, averaged over kAverage_s (exponentially): the fluid model is
  // driven by the measured, noisy container rate.
  const double dt = steps_ > 1 ? t - t_ : 0.0;
  const double a = dt > 0 ? dt / (kAverage_s + dt) : 1.0;
  const bool on_rate = law_.phase() == SpinController::Phase::kOnRate;
  if (on_rate && !was_on_rate_) focal_error_avg_um_ = focal_error_um();  // the average starts on rate
  was_on_rate_ = on_rate;
  focal_error_avg_um_ += a * (focal_error_um() - focal_error_avg_um_);
  t_ = t;
  if (!fault) rearmed_ = false;
  fault_ = fault;
  fault_reason_ = in.fault_reason;
  fault_code_ = fault ? in.fault_code : supervisor::FaultCode::none;
  if (!fault) stall_latched_ = false;
  out.publish_status = update_mode() || steps_ % kStatusEvery == 0;
  if (law_.active() && std::pair(law_.profile().t_start(), law_.profile().target()) != plan_key_) {
    plan_key_ = {law_.profile().t_start(), law_.profile().target()};  // a new plan: READY predicted for it
    ready_at_ = predict_ready();
  }
  follow_command();
  return out;
}

/// When READY is expected for the profile planned now: the law's own fluid model (dw_f/dt =
/// (w_c - w_f) / tau_f, the container on its reference) and the 1 s average of the focal error run
/// forward along the planned profile (10 ms steps, exact for each held step) until the averaged
/// error is inside the depth of focus, plus the ready hold. The settle after the profile is the
/// fluid's lag (tau_f times the reference's acceleration) decaying into the depth of focus, so
/// it is predicted, not assumed. nullopt: no profile planned yet, or not within 600 s after it.
std::optional<double> MirrorSupervisor::predict_ready() const {
  if (!law_.active() || target_focal() <= 0) return std::nullopt;
  const RateProfile& p = law_.profile();
  constexpr double dt = 0.01, kBeyond_s = 600.0;
  const double tau = law_.model().spin_up_time_constant_s, dof = depth_of_focus_um(), f1 = target_focal();
  const double kf = 1 - std::exp(-dt / tau), ka = 1 - std::exp(-dt / kAverage_s);
  auto err_um = [&](double w) { return std::abs(w) < kFlatRate ? 0.0 : (focal_length(w, params_.g_m_s2) - f1) * 1e6; };
  double t = law_.last_update_s(), w_f = law_.fluid_rate_estimate(), avg = focal_error_avg_um_;
  bool on_rate = t >= p.t_end();
  for (; t <= p.t_end() + kBeyond_s; t += dt) {
    w_f += (p.sample(t).w - w_f) * kf;
    const double e = err_um(w_f);
    if (t >= p.t_end() && !on_rate) {
      on_rate = true;
      avg = e;  // the average starts on rate (step())
    }
    avg += ka * (e - avg);
    if (on_rate && std::abs(avg) <= dof && std::abs(w_f) >= kFlatRate) {
      const double held = in_band_since_ ? t_ - *in_band_since_ : 0.0;
      return t + std::max(0.0, ready_hold_s_ - held);
    }
  }
  return std::nullopt;
}

double MirrorSupervisor::eta_s() const {
  if (!target_ || target_->stopped || mode_ == MirrorMode::kReady || mode_ == MirrorMode::kFault || !ready_at_)
    return -1;
  return std::max(0.0, *ready_at_ - t_);
}

/// The open mirror-focal-length: COMPLETE when READY, FAILED on a fault; a re-plan (a re-arm
/// after a stall, the first step after the command) announced as IN_PROGRESS with its ETA.
void MirrorSupervisor::follow_command() {
  if (!command_) return;
  if (mode_ == MirrorMode::kReady) return end_command(supervisor::AckState::complete, "");
  if (mode_ == MirrorMode::kFault)
    return end_command(supervisor::AckState::failed,
                       std::string("mirror fault ") + supervisor::fault_code_name(status().fault_code) + ": " +
                           fault_reason_);
  const double eta = eta_s();
  if (eta < 0) return;
  // Re-announced when READY moves by more than a second (a re-plan), not as the hold counts down.
  if (!announced_end_ || std::abs(t_ + eta - *announced_end_) > 1.0) {
    announced_end_ = t_ + eta;
    acks_.push_back({*command_, "", supervisor::AckState::in_progress, "", eta, ""});
  }
}

void MirrorSupervisor::end_command(supervisor::AckState state, const std::string& reason) {
  if (!command_) return;
  acks_.push_back({*std::exchange(command_, std::nullopt), "", state, reason, 0.0, ""});
  announced_end_.reset();
  spdlog::info("mirror command {}: {}{}{}", acks_.back().command_id, supervisor::ack_state_name(state),
               reason.empty() ? "" : ": ", reason);
}

double MirrorSupervisor::focal_now() const {
  const double w = law_.fluid_rate_estimate();
  return std::abs(w) < kFlatRate ? 0.0 : focal_length(w, params_.g_m_s2);
}
double MirrorSupervisor::target_focal() const {
  const double f = law_.target_focal_length();
  return std::isfinite(f) ? f : 0.0;
}
double MirrorSupervisor::focal_error_um() const {
  return target_focal() > 0 && focal_now() > 0 ? (focal_now() - target_focal()) * 1e6 : 0.0;
}
double MirrorSupervisor::depth_of_focus_um() const {
  return target_focal() > 0 ? params_.depth_of_focus_m(target_focal()) * 1e6 : 0.0;
}

bool MirrorSupervisor::update_mode() {
  using P = SpinController::Phase;
  MirrorMode m = mode_;
  if (fault_ && !rearmed_) {
    m = MirrorMode::kFault;
  } else {
    switch (law_.phase()) {
      case P::kInactive:
      case P::kStopped: m = MirrorMode::kStopped; break;
      case P::kStopping: m = MirrorMode::kSpinningDown; break;
      case P::kSlewing: m = MirrorMode::kSpinningUp; break;
      case P::kOnRate: {
        // READY once the focal error has stayed inside the depth of focus for ready_hold_s.
        const bool in = std::abs(focal_error_avg_um_) <= depth_of_focus_um();
        if (!in) in_band_since_.reset();
        else if (!in_band_since_) in_band_since_ = t_;
        m = in_band_since_ && t_ - *in_band_since_ >= ready_hold_s_ ? MirrorMode::kReady : MirrorMode::kSettling;
        break;
      }
    }
  }
  if (m != MirrorMode::kReady && m != MirrorMode::kSettling) in_band_since_.reset();
  if (m == mode_) return false;
  spdlog::info("mirror {} -> {} (rate {:.6f} rad/s, focal length {:.6f} m, target {:.6f} m)", to_string(mode_),
               to_string(m), omega_, focal_now(), target_focal());
  mode_ = m;
  return true;
}

double MirrorSupervisor::do_focal_length(const Json& args, const std::string& command_id) {
  ObjectReader r(args, "mirror-focal-length");
  const Json& v = r.raw("focal_length_m");
  r.finish();
  if (!v.is_number())
    throw ConfigError("focal_length_m: expected a number of metres, got " + std::string(v.type_name()));
  law_.set_target_focal_length(v.get<double>());  // rejects non-finite, <= 0, beyond the drive
  if (mode_ == MirrorMode::kFault) rearm();
  spdlog::info("mirror: focal length target {} m ({:.6f} rad/s)", v.get<double>(), law_.target_rate());
  operator_target({false, v.get<double>()});
  end_command(supervisor::AckState::superseded, "superseded by mirror-focal-length " + command_id);
  if (!command_id.empty()) command_ = command_id;
  announced_end_.reset();
  plan_key_ = {-1, -1};
  ready_at_.reset();
  if (law_.active()) {
    plan_key_ = {law_.profile().t_start(), law_.profile().target()};
    ready_at_ = predict_ready();
  }
  const double eta = eta_s();
  if (eta >= 0) announced_end_ = t_ + eta;
  return std::max(eta, 0.0);
}

void MirrorSupervisor::do_stop(const Json& args) {
  ObjectReader(args, "mirror-stop").finish();
  law_.stop();
  if (mode_ == MirrorMode::kFault) rearm();
  spdlog::info("mirror: controlled spin-down");
  end_command(supervisor::AckState::superseded, "superseded by mirror-stop");
  operator_target({true, 0.0});
}

void MirrorSupervisor::recover_from_stall(const MirrorInput& in, std::vector<MirrorEvent>& events) {
  if (in.fault_code != supervisor::FaultCode::watchdog) return;
  if (!stall_budget_.take(in.monotonic_ns)) {
    stall_latched_ = true;
    events.push_back({MirrorEvent::Severity::kError, "stall_fault",
                      fmt::format("the plant's mirror watchdog latched again ({} recoveries within {} s already): "
                                  "latched until an operator's command",
                                  stall_budget_.used(), stall_budget_.window_s())});
    return;
  }
  rearm();
  events.push_back({MirrorEvent::Severity::kWarning, "recovered",
                    fmt::format("the plant's mirror watchdog latched (this controller gave no valid command for 50 ms: "
                                "stalled); running again, re-armed ({} of {} within {} s), the target planned again "
                                "from the measured rate {:.4f} rad/s",
                                stall_budget_.used(), stall_budget_.count(), stall_budget_.window_s(), in.m.w_c_rad_s)});
}

void MirrorSupervisor::rearm() {
  // The drive was held at 0 V, so the law's reference, fluid model and integral are stale; the
  // next update seeds them from the measured state (the target kept): planned from the measured rate.
  law_.release();
  rearmed_ = true;
  stall_latched_ = false;
}

void MirrorSupervisor::operator_target(const MirrorTarget& t) {
  if (saved_) spdlog::info("saved target {} superseded by the operator", saved_->describe());
  saved_.reset();
  target_ = t;
  save(false);
}

void MirrorSupervisor::save(bool ended) {
  if (target_) to_save_ = SavedMirrorTarget{*target_, ended, now_};
}

std::optional<SavedMirrorTarget> MirrorSupervisor::take_save() {
  auto s = std::move(to_save_);
  to_save_.reset();
  return s;
}

void MirrorSupervisor::resume_saved(const MirrorInput& in, std::vector<MirrorEvent>& events) {
  const MirrorTarget t = *saved_;
  saved_.reset();
  if (!in.fault || in.fault_code != supervisor::FaultCode::watchdog) {
    spdlog::info("saved target {} not resumed: the plant's mirror shows {} (rate {:.6f} rad/s); the operator acts",
                 t.describe(), in.fault ? "the fault '" + in.fault_reason + "'" : std::string("no fault"),
                 in.m.w_c_rad_s);
    target_ = t;
    save(true);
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
  save(false);
  events.push_back({MirrorEvent::Severity::kInfo, "recovered",
                    fmt::format("restarted after a crash: the plant's mirror had latched '{}' (container at {:.4f} "
                                "rad/s); re-armed and set the saved target {} again ({:.6f} rad/s), planned from the "
                                "measured rate",
                                in.fault_reason, in.m.w_c_rad_s, t.describe(), law_.target_rate())});
}

void MirrorSupervisor::shutdown() {
  // Stopped on purpose: the saved target ends with it. Only a crash leaves it to resume.
  if (saved_ && !target_) target_ = saved_;
  save(true);
  end_command(supervisor::AckState::failed, "lmt-mirror-controller stopped before the mirror was READY");
}

MirrorStatusView MirrorSupervisor::status() const {
  MirrorStatusView s;
  s.mode = mode_;
  s.omega_rad_s = omega_;
  s.omega_ref_rad_s = law_.reference().w;
  s.omega_target_rad_s = law_.target_rate();
  s.focal_length_m = focal_now();
  s.focal_length_target_m = target_focal();
  s.focal_error_um = focal_error_avg_um_;
  s.depth_of_focus_um = depth_of_focus_um();
  s.ready = mode_ == MirrorMode::kReady;
  s.fault = fault_;
  s.fault_reason = fault_reason_;
  s.fault_code = stall_latched_ && fault_ ? supervisor::FaultCode::stall : fault_code_;
  s.eta_s = eta_s();
  s.command = command_.value_or("");
  return s;
}

}  // namespace lmt::mirror
