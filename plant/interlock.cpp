#include "plant/interlock.hpp"

#include <spdlog/spdlog.h>

#include <cmath>
#include <numbers>

namespace lmt::plant {

using supervisor::FaultCode;

namespace {
constexpr double kDeg = 180 / std::numbers::pi;
const char* axis_name(int i) { return i == 0 ? "azimuth" : "altitude"; }
}  // namespace

Envelope Envelope::from_limits(const model::MountLimits& limits, double step_s) {
  Envelope e;
  e.u_max = limits.u_max;
  e.v_trip = limits.v_max_deg_s / kDeg * (1 + kOverspeedMargin);
  e.a_trip = limits.a_max_deg_s2 / kDeg * kAccelFactor;
  e.step_s = step_s;
  return e;
}

void Interlock::set_envelope(const Envelope& e) {
  envelope_ = e;
  const auto n = static_cast<std::size_t>(std::max(1.0, std::round(Envelope::kAccelWindow_s / e.step_s)));
  qd_ring_.assign(n + 1, Eigen::Vector2d::Zero());
  qd_count_ = 0;
}

InterlockEvent Interlock::trip(FaultCode code, std::string reason) {
  brake();
  fault_ = {code, std::move(reason)};
  return InterlockEvent{code == FaultCode::overspeed ? "overspeed" : "overaccel",
                        fault_.reason + "; latched until a re-armed controller clears it"};
}

std::optional<InterlockEvent> Interlock::check_envelope(const Eigen::Vector2d& qd) {
  if (!envelope_ || braked_) return std::nullopt;
  const Envelope& e = *envelope_;
  for (int i = 0; i < 2; ++i)
    if (!(std::abs(qd[i]) <= e.v_trip[i]))
      return trip(FaultCode::overspeed,
                  fmt::format("overspeed: {} axis at {:.3f} deg/s, above the drive's trip {:.3f} deg/s (v_max + {:.0f} "
                              "%); axes braked",
                              axis_name(i), qd[i] * kDeg, e.v_trip[i] * kDeg, Envelope::kOverspeedMargin * 100));
  const std::size_t n = qd_ring_.size();
  qd_ring_[qd_count_ % n] = qd;
  ++qd_count_;
  // Over the last window, or what there is of it since the brake was released (at least the
  // shortest window: a step's velocity change alone says little).
  const std::size_t steps = std::min(qd_count_, n) - 1;
  if (static_cast<double>(steps) * e.step_s < Envelope::kAccelMinWindow_s - 1e-12) return std::nullopt;
  const Eigen::Vector2d& old = qd_ring_[(qd_count_ - 1 - steps) % n];
  const double window_s = static_cast<double>(steps) * e.step_s;
  for (int i = 0; i < 2; ++i) {
    const double a = (qd[i] - old[i]) / window_s;
    if (std::abs(a) > e.a_trip[i])
      return trip(FaultCode::overaccel,
                  fmt::format("acceleration: {} axis at {:.3f} deg/s^2 over {:.0f} ms, beyond the drive's envelope "
                              "{:.3f} deg/s^2 ({} x a_max); axes braked",
                              axis_name(i), a * kDeg, window_s * 1e3, e.a_trip[i] * kDeg, Envelope::kAccelFactor));
  }
  return std::nullopt;
}

std::optional<InterlockEvent> Interlock::apply(const DriveCommand& c) {
  if (c.estop && fault_.code != FaultCode::estop) {  // latched here, so that it outlives the controller
    brake();
    fault_ = {FaultCode::estop, "emergency stop (latched in the plant until 'reset')"};
    return InterlockEvent{"estop", "emergency stop: axes braked; latched until the operator's 'reset'"};
  }
  if (!c.enable) {  // the controller asks for nothing: brakes on
    brake();
    return std::nullopt;
  }
  if (fault_.latched()) {
    if (!c.clear_fault || c.estop) return std::nullopt;  // a latched fault needs a re-armed controller
    spdlog::info("fault '{}' cleared by a re-armed controller", fault_.reason);
    fault_ = {};
  }
  if (braked_) spdlog::info("brake released");
  braked_ = false;
  u_ = envelope_ ? c.tau.cwiseMax(-envelope_->u_max).cwiseMin(envelope_->u_max) : c.tau;
  return std::nullopt;
}

std::optional<InterlockEvent> Interlock::check_end_stops(const Eigen::Vector2d& q, const Eigen::Vector2d& qd) {
  if (!stops_ || braked_) return std::nullopt;
  const auto& [lo, hi] = *stops_;
  for (int i = 0; i < 2; ++i) {
    const bool low = q[i] <= lo[i] && qd[i] < 0, high = q[i] >= hi[i] && qd[i] > 0;
    if (!low && !high) continue;
    brake();
    fault_ = {FaultCode::end_stop,
              fmt::format("end-stop: {} axis at {:.4f} deg reached its hard end-stop {:.4f} deg; axes braked",
                          axis_name(i), q[i] * kDeg, (low ? lo[i] : hi[i]) * kDeg)};
    return InterlockEvent{"end_stop", fault_.reason + "; a re-armed controller clears it, and the axis may then only "
                                                      "drive back inwards"};
  }
  return std::nullopt;
}

InterlockEvent Interlock::watchdog(const std::string& why) {
  brake();
  fault_ = {FaultCode::watchdog, "watchdog: " + why + "; axes braked"};
  return InterlockEvent{"watchdog", fault_.reason};
}

std::optional<InterlockEvent> Interlock::controller_stopped() {
  const bool was_braked = braked_;
  brake();
  if (was_braked && fault_.latched()) return std::nullopt;
  return InterlockEvent{"controller_stopped",
                        "the axis controller stopped in order (its command instance disposed): axes braked, no fault",
                        false};
}

}  // namespace lmt::plant
