#pragma once
// Load-twist compensation for a mount with a structural mode (issue 24; derivation and stability
// argument in common/control/README.md, "Load-twist compensation").
//
// The encoder sits on the motor side of the two-mass mode and the optics on the tube side. At
// rest the spring k between them carries the tube's load: k (q_m - q_t) = g(q_t) - d (gravity
// less the tube's external load, wind). The pointing model's static-flexure term
// (config::static_flexure) puts g(q*)/k into the motor-side reference; the part -d/k is what this
// class estimates and adds, from the motor side's balance: the spring's torque is the drive's
// torque plus the motor-side friction (a LuGre observer driven by the encoder, below), less the
// motor side's own inertia torque (small, left out). The twist so estimated is clamped and
// low-passed (two equal first-order stages) so that the compensation stays out of the loop's fast
// dynamics: the loop it closes has a gain below (f_c/f_mode)^2 / (r (1 - r)) (README).
#include <functional>
#include <optional>

#include "control/controller.hpp"
#include "model/friction.hpp"

namespace lmt::control {

struct LoadTwistConfig {
  /// The mode's stiffness per axis (N m/rad); 0 on an axis without a mode: its offset is 0.
  Vec2 stiffness_nm_per_rad = Vec2::Zero();
  /// The low-pass's corner per axis (two equal first-order stages), Hz, > 0.
  Vec2 filter_hz = Vec2::Zero();
  /// |offset_i| <= max_rad (the estimate is clamped before the filter), rad, > 0.
  double max_rad = 0;
  /// The friction model's smooth part: its torque on the motor side at velocity qd (opposing the
  /// motion), N m; empty: none.
  std::function<Vec2(const Vec2& qd)> friction;
  /// Its stick-slip part, LuGre (Canudas de Wit et al. 1995) with the plant's parameters: an
  /// observer of the bristle deflection z driven by the measured motor-side position (below).
  model::LuGre lugre;
  /// The friction observer's velocity is the measured position differenced over this window (s):
  /// 50 ms brings one encoder count's and the interpolation noise's velocity to ~4e-6 rad/s, 6 %
  /// of the sidereal rate, so that |v| in the bristle equation is the motion's, not noise.
  double friction_window_s = 0.05;
};

class LoadTwist {
 public:
  /// After reset() (a track's start) the estimate is ramped in over this long (update()).
  static constexpr double kOnset_s = 2.0;

  /// ConfigError naming the field and its range on a bad value.
  explicit LoadTwist(LoadTwistConfig config);

  /// What to add to the motor-side reference's position and velocity now.
  const Vec2& offset() const { return y2_; }
  Vec2 rate() const { return w_.cwiseProduct(y1_ - y2_); }

  /// The twist a tube load leaves that the static-flexure term does not hold, before the
  /// filter: (u + tau_f - g(q_sky)) / k per axis, clamped to max_rad: u the law's torque (the
  /// bank's, saturated), tau_f the friction observer's (friction()), `r` the track's reference
  /// with the static-flexure term (q_sky + g(q_sky)/k = r.q). Not finite (never expected): 0.
  Vec2 target(const Vec2& u, const Reference& r, const model::MountModel& model) const;
  /// After the law's step at time t (torque u, measured motor-side state x): moves the friction
  /// observer and the filter towards target(...) over t - t_prev.
  void update(double t, const Vec2& u, const Reference& r, const AxisState& x, const model::MountModel& model);
  /// Back to zero (the law did not run on a track this step).
  void reset();

  const LoadTwistConfig& config() const { return config_; }
  /// The friction observer's torque now (opposing the motion).
  const Vec2& friction() const { return tau_f_; }

 private:
  void observe_friction(double t, const Reference& r, const AxisState& x);

  LoadTwistConfig config_;
  Vec2 w_;  ///< 2 pi f_c
  Vec2 y1_ = Vec2::Zero(), y2_ = Vec2::Zero();
  std::optional<double> t_prev_;
  double engaged_s_ = 0;  ///< time since reset(): the onset ramp
  // The friction observer: bristle z, the window's start, the torque.
  Vec2 z_ = Vec2::Zero(), q_obs_ = Vec2::Zero(), tau_f_ = Vec2::Zero();
  std::optional<double> t_obs_;
};

}  // namespace lmt::control
