#include "control/nbc_stsm.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include <Eigen/Cholesky>
#include <sstream>

namespace lmt::control {
namespace {

double sign(double v) { return (v > 0) - (v < 0); }

}  // namespace

StaCondition sta_condition(double lambda, double alpha, double delta) {
  StaCondition c;
  c.alpha_min_printed = 0.5 * lambda * lambda * (delta - lambda) / (lambda - 2.0 * delta);  // eq. 81 as printed
  if (!(lambda > 2.0 * delta)) {
    c.alpha_min = std::numeric_limits<double>::infinity();
    return c;
  }
  c.alpha_min = lambda * delta * delta / (8.0 * (lambda - 2.0 * delta));
  c.ok = alpha > c.alpha_min && alpha > 0.0;
  return c;
}

Mat2 sta_Q(double lambda, double alpha, double delta) {
  const double k1 = lambda, k2 = alpha;
  Mat2 Q;  // eq. 80, written symmetrically
  Q(0, 0) = k1 * k1 + 2.0 * k2 - delta * (k1 + 4.0 * k2 / k1);
  Q(0, 1) = Q(1, 0) = -(k1 - 0.5 * delta);
  Q(1, 1) = 1.0;
  return 0.5 * k1 * Q;
}

Mat2 sta_P(double lambda, double alpha) {
  Mat2 P;  // eq. 78
  P << 4.0 * alpha + lambda * lambda, -lambda, -lambda, 2.0;
  return 0.5 * P;
}

NbcStsm::NbcStsm(const model::MountModel& model) : model_(model) {}

void NbcStsm::configure(const Json& gains) {
  ObjectReader r(gains, "nbc-stsm gains");
  const auto k = r.numbers_or("k_per_s", 2, Range::positive(), {k_[0], k_[1]});
  const auto lambda = r.numbers_or("lambda", 2, Range::positive(), {lambda_[0], lambda_[1]});
  const auto alpha = r.numbers_or("alpha", 2, Range::positive(), {alpha_[0], alpha_[1]});
  const auto delta = r.numbers_or("delta", 2, Range::non_negative(), {delta_[0], delta_[1]});
  const std::string disc = r.one_of_or("discretisation", {"implicit", "explicit"}, implicit_ ? "implicit" : "explicit");
  const double period = r.number_or("period_s", Range{0.0, 0.1, true, false}, period_s_);
  const double observer = r.number_or("observer_s", Range{0.0, 10.0, true, false}, observer_s_);
  const bool observer_on = r.boolean_or("observer", observer_);
  r.finish();
  for (int i = 0; i < 2; ++i) {
    const StaCondition c = sta_condition(lambda[i], alpha[i], delta[i]);
    if (c.ok) continue;
    std::ostringstream m;
    m << "nbc-stsm gains: axis q" << (i + 1) << " violates the super-twisting stability condition (eq. 81, "
      << "derived from Q > 0 of eq. 80): need lambda > 2 delta = " << 2.0 * delta[i];
    if (lambda[i] > 2.0 * delta[i]) m << " (ok) and alpha > " << c.alpha_min << ", got alpha = " << alpha[i];
    else m << ", got lambda = " << lambda[i];
    throw ConfigError(m.str());
  }
  k_ = {k[0], k[1]};
  lambda_ = {lambda[0], lambda[1]};
  alpha_ = {alpha[0], alpha[1]};
  delta_ = {delta[0], delta[1]};
  implicit_ = disc == "implicit";
  period_s_ = period;
  observer_s_ = observer;
  observer_ = observer_on;
}

Json NbcStsm::gains() const {
  return Json{{"k_per_s", {k_[0], k_[1]}},
              {"lambda", {lambda_[0], lambda_[1]}},
              {"alpha", {alpha_[0], alpha_[1]}},
              {"delta", {delta_[0], delta_[1]}},
              {"discretisation", implicit_ ? "implicit" : "explicit"},
              {"period_s", period_s_},
              {"observer_s", observer_s_},
              {"observer", observer_}};
}

Vec2 NbcStsm::sliding_variable(const AxisState& x, const Reference& r) const {
  return (x.qd - r.qd) + k_.cwiseProduct(x.q - r.q);  // s = z2 = dz1/dt + k z1, eq. 67
}

Vec2 NbcStsm::torque(const AxisState& x, const Reference& r, const Vec2& v) const {
  // u = B^-1 (-f + qddot_d - k dz1/dt + v) = D (qddot_d - k dz1/dt + v) + C qdot + g
  const Vec2 a = r.qdd - k_.cwiseProduct(x.qd - r.qd) + v;
  return model_.inverse_dynamics(model_.terms(x.q, trig_), x.qd, a);
}

ImplicitSta implicit_sta_step(double s, double w, double lambda, double alpha, double h) {
  // s+ = s + h v,  v = -lambda |s+|^1/2 sigma + w+,  w+ = w - h alpha sigma,  sigma in Sgn(s+).
  // With z = s + h w:  s+ + h lambda |s+|^1/2 sigma + h^2 alpha sigma = z.
  ImplicitSta out;
  const double z = s + h * w, hh_alpha = h * h * alpha;
  double sigma;
  if (std::abs(z) <= hh_alpha) {  // s+ = 0 reached within the step; sigma inside [-1, 1]
    out.s_next = 0.0;
    sigma = z / hh_alpha;
  } else {  // |s+| + h lambda |s+|^1/2 = |z| - h^2 alpha, a quadratic in |s+|^1/2
    sigma = sign(z);
    const double hl = h * lambda;
    const double root = 0.5 * (-hl + std::sqrt(hl * hl + 4.0 * (std::abs(z) - hh_alpha)));
    out.s_next = sigma * root * root;
  }
  out.w_next = w - h * alpha * sigma;
  out.v = (out.s_next - s) / h;
  return out;
}

void NbcStsm::activate(double t, const AxisState& x, const Reference& r, const std::optional<Vec2>& last_u) {
  const Vec2 s = sliding_variable(x, r);
  if (last_u) {
    // Bumpless: choose w so that the first torque equals the last one applied. v_last is the
    // virtual input the last torque amounts to (inverting eq. 68's u for v).
    const Vec2 a_last = model_.D(x.q).ldlt().solve(*last_u - model_.coriolis(x.q, x.qd) - model_.gravity(x.q));
    for (int i = 0; i < 2; ++i) {
      const double v_last = a_last[i] - r.qdd[i] + k_[i] * (x.qd[i] - r.qd[i]);
      if (implicit_) {
        // Invert implicit_sta_step: s+ = s + h v_last fixes sigma, then w+ and w.
        const double h = period_s_, s_next = s[i] + h * v_last, sigma = sign(s_next);
        w_[i] = v_last + lambda_[i] * std::sqrt(std::abs(s_next)) * sigma + h * alpha_[i] * sigma;
      } else {
        w_[i] = v_last + lambda_[i] * std::sqrt(std::abs(s[i])) * sign(s[i]);
      }
    }
  } else {
    w_.setZero();  // the super-twisting integrator starts empty
  }
  s_prev_ = s;
  t_prev_ = t;
  have_prev_ = true;
  first_ = true;
  phi_.setZero();
  sat_dir_.setZero();
}

Vec2 NbcStsm::update(double t, const AxisState& x, const Reference& r) {
  const Vec2 s = sliding_variable(x, r);
  Vec2 v, w_next = w_;
  if (implicit_) {
    // The step the torque is held for: the last interval (the loop's period), period_s at first.
    const double dt = t - t_prev_;
    const double h = (!first_ && dt > 0.0) ? dt : period_s_;
    if (observer_ && !first_ && dt > 0.0) {
      // Beyond the paper: what the last step's prediction s+ = s + h v missed is the perturbation
      // phi of ds/dt (eq. 70); it is estimated, low-passed over observer_s, and cancelled. v_prev_
      // is the virtual input the torque actually applied amounts to (after saturation), so a
      // torque shortfall is not read as a disturbance.
      const double a = std::min(1.0, dt / observer_s_);
      for (int i = 0; i < 2; ++i) phi_[i] += a * ((s[i] - s_prev_[i]) / dt - v_prev_[i] - phi_[i]);
    }
    for (int i = 0; i < 2; ++i) {
      const ImplicitSta st = implicit_sta_step(s[i], w_[i], lambda_[i], alpha_[i], h);
      w_next[i] = st.w_next;
      v[i] = st.v - phi_[i];
    }
  } else {
    if (have_prev_) {
      const double dt = t - t_prev_;
      for (int i = 0; i < 2; ++i) {
        const double dw = -alpha_[i] * sign(s_prev_[i]) * dt;  // dw/dt = -alpha sign(s), eq. 68
        if (!(dw * sat_dir_[i] > 0)) w_next[i] += dw;           // anti-windup: not further into the limit
      }
    }
    for (int i = 0; i < 2; ++i) v[i] = -lambda_[i] * std::sqrt(std::abs(s[i])) * sign(s[i]) + w_next[i];  // eq. 68
  }
  const Vec2 u = torque(x, r, v);
  sat_dir_.setZero();
  if (u_max_) {
    const Vec2 u_sat = saturate(u, *u_max_);
    if (!(u_sat == u)) {
      // Saturated: what the mount receives is u_sat. The virtual input it amounts to (eq. 68's u
      // inverted) is what the perturbation estimate must compare with, and w does not integrate
      // further in the direction of the limit (conditional integration).
      const model::Terms k = model_.terms(x.q, trig_);
      const Vec2 a = k.D.ldlt().solve(u_sat - model_.coriolis(k, x.qd) - model_.gravity(k));
      const Vec2 v_applied = a - r.qdd + k_.cwiseProduct(x.qd - r.qd);
      for (int i = 0; i < 2; ++i) {
        const double excess = u[i] - u_sat[i];
        sat_dir_[i] = static_cast<double>((excess > 0) - (excess < 0));
        if (implicit_ && (w_next[i] - w_[i]) * sat_dir_[i] > 0) w_next[i] = w_[i];
      }
      v = v_applied;
    }
  }
  w_ = w_next;
  s_prev_ = s;
  t_prev_ = t;
  have_prev_ = true;
  first_ = false;
  v_prev_ = v;
  return u;  // the bank saturates it (and reports the saturation)
}

}  // namespace lmt::control
