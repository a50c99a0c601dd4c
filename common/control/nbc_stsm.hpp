#pragma once
// NBC-STSM (paper §3.4): the non-linear block-controllable form of the error dynamics (eqs. 66-67)
// with the super-twisting algorithm on the sliding variable s = z2 (eqs. 68-69).
//   z1 = q - q_d,  z2 = dz1/dt + k z1      so that  dz1/dt = -k z1 + z2          (eq. 67, E1 = I)
//   dz2/dt = f(x) + B(q) u - qddot_d + k dz1/dt,  f = -D^-1 (C qdot + g),  B = D^-1 (eq. 66)
//   u = B^-1 (-f + qddot_d - k dz1/dt + v),  v = -lambda |s|^1/2 sign(s) + w,  dw/dt = -alpha sign(s)
// which leaves ds/dt = -lambda |s|^1/2 sign(s) + w + phi, dw/dt = -alpha sign(s): eq. 70 with
// k1 = lambda, k2 = alpha. phi collects disturbances and model error, bounded by eq. 76.
#include "control/controller.hpp"

namespace lmt::control {

/// The stability condition on (lambda, alpha) for a perturbation bound Delta (eq. 76-77).
/// Derived from Q of eq. 80 (Q > 0): lambda > 2 Delta and alpha > lambda Delta^2 / (8 (lambda - 2 Delta)).
/// The paper's printed eq. 81 bound, alpha > lambda^2 (Delta - lambda) / (2 (lambda - 2 Delta)), is
/// negative whenever lambda > 2 Delta and so never binds (erratum 6, docs/errata in README).
struct StaCondition {
  bool ok = false;
  double alpha_min = 0;          ///< the derived bound
  double alpha_min_printed = 0;  ///< eq. 81 as printed, for comparison
};
StaCondition sta_condition(double lambda, double alpha, double delta);

/// Q of eq. 80 as a symmetric matrix (the quadratic form the paper writes non-symmetrically).
Mat2 sta_Q(double lambda, double alpha, double delta);
/// P of eq. 78.
Mat2 sta_P(double lambda, double alpha);

/// One step of the super-twisting algorithm discretised by implicit Euler (the chattering-free
/// discretisation): s+ = s + h v, v = -lambda |s+|^1/2 sigma + w+, w+ = w - h alpha sigma,
/// sigma in Sgn(s+) (set-valued at 0), solved in closed form. Returns v to hold over the step,
/// the predicted s+ and w+. The explicit (forward Euler) form chatters in a limit cycle of
/// amplitude O(alpha h^2) in s; this one reaches s = 0 and stays there under a perfect model.
struct ImplicitSta {
  double v = 0, s_next = 0, w_next = 0;
};
ImplicitSta implicit_sta_step(double s, double w, double lambda, double alpha, double h);

class NbcStsm final : public Controller {
 public:
  explicit NbcStsm(const model::MountModel& model);
  std::string_view name() const override { return "nbc-stsm"; }
  /// {"k_per_s": [k1, k2] > 0, "lambda": [..] > 0, "alpha": [..] > 0, "delta": [..] >= 0,
  ///  "discretisation": "implicit" | "explicit", "period_s": (0, 0.1], "observer_s": (0, 10],
  ///  "observer": true | false};
  /// rejected unless eq. 81 (derived form) holds on each axis; the message gives the bound.
  /// implicit: implicit_sta_step over the interval since the last update (period_s at the first),
  /// with the perturbation of ds/dt estimated from what the last step's prediction missed
  /// (low-passed over observer_s) and cancelled, so that a constant perturbation leaves s -> 0;
  /// explicit: forward Euler of eq. 68, w integrated with the sign of the previous step's s.
  /// The perturbation estimate is not in the paper; "observer": false turns it off (the implicit
  /// step alone: inside its band w+ = -s/h, which does not integrate a constant perturbation).
  /// Saturation (set_torque_limit): the estimate compares with the virtual input the saturated
  /// torque amounts to, and w stops integrating towards the limit on a saturated axis.
  void configure(const Json& gains) override;
  Json gains() const override;
  void activate(double t, const AxisState& x, const Reference& r, const std::optional<Vec2>& last_u) override;
  Vec2 update(double t, const AxisState& x, const Reference& r) override;
  void set_torque_limit(const Vec2& u_max) override { u_max_ = u_max; }

  /// Sliding variable s = z2 of eq. 67.
  Vec2 sliding_variable(const AxisState& x, const Reference& r) const;
  const Vec2& w() const { return w_; }

 private:
  Vec2 torque(const AxisState& x, const Reference& r, const Vec2& v) const;

  model::MountModel model_;
  Vec2 k_ = Vec2::Constant(1.0);
  Vec2 lambda_ = Vec2::Constant(10.0);
  Vec2 alpha_ = Vec2::Constant(10.0);
  Vec2 delta_ = Vec2::Zero();
  bool implicit_ = true;
  double period_s_ = 0.001;
  double observer_s_ = 0.02;
  bool observer_ = true;                ///< the perturbation estimate (beyond the paper) on
  std::optional<Vec2> u_max_;           ///< the bank's torque limit, when set
  Vec2 sat_dir_ = Vec2::Zero();         ///< sign of the last step's excess over the limit, 0: none
  Vec2 phi_ = Vec2::Zero();     ///< implicit: the perturbation of ds/dt, estimated
  Vec2 v_prev_ = Vec2::Zero();  ///< the virtual input v commanded at the last update
  bool first_ = true;
  Vec2 w_ = Vec2::Zero();     ///< the super-twisting integral term v_s1
  Vec2 s_prev_ = Vec2::Zero();
  double t_prev_ = 0;
  bool have_prev_ = false;
  mutable model::SinCosTracker trig_;  ///< sin/cos of q2 (results exact, cost cached)
};

}  // namespace lmt::control
