#pragma once
// The simulated mount (the hardware side): the 2-DOF model of common/model integrated by RK4 at a
// fixed step with the torque held over the step (zero-order hold), plus what a real mount adds:
// scheduled disturbance torques, viscous, Coulomb and Stribeck friction, a parameter mismatch
// between the plant and the controllers' model, wind gusts, torque ripple, a step of delay,
// encoder quantisation and noise. All off in the paper's scenario.
#include <array>
#include <random>
#include <string>
#include <vector>

#include "model/mount_model.hpp"

namespace lmt::plant {

using model::AxisState;
using model::Vec2;

/// A torque step on one or both axes, active for t_on <= t < t_off (sim seconds).
struct Disturbance {
  bool axis[2] = {false, false};
  double t_on_s = 0;
  double t_off_s = 0;
  double torque_nm = 0;
};

/// tau_f = -b qdot - (F_c + F_s exp(-(qdot / v_st)^2)) tanh(qdot / v_s): viscous, Coulomb and
/// the Stribeck excess F_s of static over Coulomb friction, which decays over v_st; the tanh keeps
/// the right-hand side smooth for RK4. Near rest its slope (F_c + F_s) / (v_s D) must stay inside
/// RK4's stability region at the step h: v_s > h (F_c + F_s) / (2.785 D). The default 1e-3 rad/s
/// is stable up to ~4 N m on the azimuth axis at 1 ms; smaller values are accepted down to 1e-4.
struct Friction {
  Vec2 viscous_nms_per_rad = Vec2::Zero();
  Vec2 coulomb_nm = Vec2::Zero();
  double coulomb_velocity_rad_s = 1e-3;
  Vec2 stribeck_nm = Vec2::Zero();           ///< static minus Coulomb friction
  double stribeck_velocity_rad_s = 1e-2;     ///< v_st
  bool enabled() const { return viscous_nms_per_rad.any() || coulomb_nm.any() || stribeck_nm.any(); }
};

/// Wind on the tube: the along-wind velocity U + u'(t), u' a stationary Gaussian gust with the
/// von Karman spectrum S_u(f) = 4 sigma^2 (L/U) / (1 + 70.8 (f L/U)^2)^(5/6), sigma = I U,
/// synthesised as a sum of `modes` cosines (log-spaced 0.002-20 Hz, random phases from `seed`) on a
/// 10 ms grid and interpolated linearly. The drag force F = 1/2 rho C_d A (U + u')|U + u'| acts at
/// lever_arm_m from each axis: tau_i = lever_i F (mean wind and gusts). U = 0: no wind.
struct Wind {
  double mean_speed_m_s = 0;
  double turbulence_intensity = 0.15;
  double length_scale_m = 30;
  double area_m2 = 0;
  double drag_coefficient = 1.2;
  double air_density_kg_m3 = 1.2;
  Vec2 lever_arm_m = Vec2::Zero();
  int modes = 200;
  std::uint64_t seed = 1;
  bool enabled() const { return mean_speed_m_s > 0 && area_m2 > 0 && lever_arm_m.any(); }
};

/// Torque ripple of the drives: the torque delivered is u_i (1 + a_i sin(N_i q_i)), N_i periods
/// per revolution of the axis (cogging and commutation of a direct drive).
struct Ripple {
  Vec2 fraction = Vec2::Zero();
  Vec2 periods_per_rev = Vec2::Zero();
  bool enabled() const { return fraction.any(); }
};

/// Measurement model: position quantised to the encoder's resolution, then Gaussian noise on
/// position and velocity. counts_per_rev = 0 means no quantisation.
struct Encoder {
  Vec2 counts_per_rev = Vec2::Zero();
  Vec2 position_noise_rad = Vec2::Zero();
  Vec2 velocity_noise_rad_s = Vec2::Zero();
  std::uint64_t seed = 1;
  bool ideal() const { return !counts_per_rev.any() && !position_noise_rad.any() && !velocity_noise_rad_s.any(); }
};

/// Multiplicative errors of the real mount against the model the controllers use.
struct ParamsScale {
  double m1 = 1, m2 = 1, lcm1 = 1, lcm2 = 1, I1 = 1, I2 = 1, l1 = 1, B2 = 1;
  model::TelescopeParams apply(const model::TelescopeParams& nominal) const;
};

struct PlantConfig {
  double step_s = 0.001;
  std::vector<Disturbance> disturbances;
  Friction friction;
  Encoder encoder;
  ParamsScale params_scale;
  Wind wind;
  Ripple ripple;
  /// The torque applied over a step is the one computed this many steps before (0: the same
  /// step; 1: what a missed deadline costs when the previous command is held).
  int delay_steps = 0;

  /// The scenario's "plant" object; every field optional.
  static PlantConfig from_json(const Json& j, const std::string& context);
};

class MountPlant {
 public:
  MountPlant(const model::TelescopeParams& nominal, const PlantConfig& config, const AxisState& x0);

  /// Integrates one step with torque u held constant (zero-order hold). Returns the new time.
  double step(const Vec2& u);
  /// One step with the brakes holding both axes: time advances, the axes do not move.
  double step_braked() {
    x_.qd.setZero();
    ++k_;
    return t();
  }
  /// Sum of the scheduled disturbance torques at sim time t.
  Vec2 disturbance(double t) const;
  /// Friction torque at velocity qd.
  Vec2 friction(const Vec2& qd) const;
  /// The wind torque at sim time t (zero without wind).
  Vec2 wind(double t);
  /// The torque the drives deliver for command u at position q (ripple).
  Vec2 delivered(const Vec2& u, const Vec2& q) const;

  const AxisState& true_state() const { return x_; }
  /// What the encoders report for the current state (equals true_state() when ideal).
  AxisState measure();
  double t() const { return static_cast<double>(k_) * h_; }
  long steps() const { return k_; }
  double step_s() const { return h_; }
  const model::MountModel& model() const { return model_; }

 private:
  model::MountModel model_;  ///< the real mount (nominal params with the mismatch applied)
  PlantConfig config_;
  double h_;
  AxisState x_;
  long k_ = 0;
  bool simple_ = true;  ///< no disturbance, no friction: the paper's plant
  std::mt19937_64 rng_;
  std::normal_distribution<double> normal_{0.0, 1.0};
  std::vector<Vec2> queue_;  ///< delay_steps torques not yet applied, oldest first
  // Wind: the modes (amplitude, 2 pi f, phase) and the force on the 10 ms grid, extended on demand.
  std::vector<std::array<double, 3>> wind_modes_;
  std::vector<double> wind_force_;
  std::vector<std::array<double, 2>> wind_rot_, wind_state_;  ///< per mode: one grid step's rotation, cos/sin now
  double wind_force_at(std::size_t k);
};

}  // namespace lmt::plant
