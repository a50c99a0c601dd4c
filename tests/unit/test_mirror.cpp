// The liquid mirror's drive (common/mirror/drive.hpp) and spin law (common/mirror/spin_control.hpp):
// eq. 82 and its linearisation, the drive's momentum balance (the fluid coupling is internal),
// the S-curve reference, the feedback-linearised loop against its designed error ODE, the limits
// during spin-up and spin-down, the steady fluid-rate error with ripple and noise on (printed, for
// the report), and the validation of mirror.json, the gains and the focal-length command.
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cmath>
#include <complex>
#include <cstdio>
#include <functional>
#include <limits>
#include <memory>
#include <numbers>
#include <random>
#include <string>
#include <vector>

#include "mirror/drive.hpp"
#include "mirror/spin_control.hpp"

using namespace lmt;
using namespace lmt::mirror;

namespace {

const double kInf = std::numeric_limits<double>::infinity();
const double kNaN = std::numeric_limits<double>::quiet_NaN();

Json deployed_json() { return load_json_file(default_deploy_dir() / "config" / "mirror.json"); }
MirrorConfig deployed() { return MirrorConfig::load(default_deploy_dir() / "config" / "mirror.json"); }

/// The deployed drive with every disturbance and sensor imperfection off: the "perfect model".
MirrorParams ideal(MirrorParams p) {
  p.ripple_amplitude_nm = 0;
  p.noise_torque_nm = 0;
  p.speed_noise_rad_s = 0;
  p.speed_quantum_rad_s = 0;
  p.current_noise_a = 0;
  return p;
}

/// The steady state at rate w (fluid co-rotating, current holding the friction).
DriveState steady(const MirrorParams& p, double w) {
  DriveState x;
  x.w_c = x.w_f = w;
  x.i = (p.b_nms_per_rad * w + p.Tc_nm * std::tanh(w / p.w_s_rad_s)) / p.Kt_nm_per_a;
  return x;
}

/// The plant and the law wired as the daemons wire them: measure, update, step (zero-order hold).
struct Loop {
  MirrorDrive drive;
  SpinController ctl;
  double V = 0;
  DriveState at_update;  ///< the true state the last update saw (the reference is at its time)
  Loop(const MirrorParams& plant, const MirrorParams& model, const SpinGains& gains, const DriveState& x0 = {})
      : drive(plant, x0), ctl(model, gains) {}
  void step() {
    at_update = drive.state();
    V = ctl.update(drive.t(), drive.measure());
    drive.step(V);
  }
};

std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "";
}

std::string params_error(const Json& j) {
  return error_of([&] { (void)MirrorParams::from_json(j, "mirror.json.params"); });
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// Eq. 82, L = g / (2 w^2), and what follows from it.

TEST(Eq82, RoundTripAndRest) {
  const double g = 9.81;
  for (double w : {0.05, 0.5, 1.0, 2.2147, 2.35, 7.0}) {
    const double f = focal_length(w, g);
    EXPECT_NEAR(rate_for_focal_length(f, g), w, 4e-16 * w) << w;
    EXPECT_NEAR(focal_length(rate_for_focal_length(f, g), g), f, 1e-15 * f) << w;
    // The sag of the paraboloid is r^2 / (4 f): the surface of a mirror of focal length f.
    EXPECT_NEAR(surface_sag(0.25, w, g), 0.25 * 0.25 / (4.0 * f), 1e-15);
  }
  EXPECT_EQ(focal_length(0.0, g), kInf);  // flat at rest
  EXPECT_EQ(rate_for_focal_length(kInf, g), 0.0);
  // The prototype's default: f = 1.0 m (f/2 at D = 0.5 m) at 2.2147 rad/s = 21.15 rpm.
  EXPECT_NEAR(rate_for_focal_length(1.0, g), 2.2147234590350102, 1e-15);
}

TEST(Eq82, FocalErrorLinearisationMatchesExactDifference) {
  const double g = 9.81, w = 2.2147234590350102, f = focal_length(w, g);
  for (double rel : {1e-3, 1e-5, 1e-6, 1e-7, -1e-6, -1e-3}) {
    const double dw = rel * w;
    const double exact = focal_error_exact(w + dw, w, g), lin = focal_error_linear(f, w, dw);
    // f(w + dw) - f(w) = f ((1 + e)^-2 - 1) = -2 f e (1 - 3/2 e + ...): second-order agreement.
    EXPECT_NEAR(lin, exact, 1.6 * std::abs(rel) * std::abs(exact) + 1e-15) << rel;
  }
  // 1 ppm of rate is 2 um of focus at f = 1 m.
  EXPECT_NEAR(focal_error_linear(1.0, w, 1e-6 * w), -2e-6, 1e-18);
}

TEST(Eq82, DepthOfFocusOfThePrimeFocus) {
  const MirrorParams p = deployed().params;
  // +-2 lambda N^2, N = f / D = 2: +-4.4 um at 550 nm.
  EXPECT_DOUBLE_EQ(p.focal_ratio(1.0), 2.0);
  EXPECT_NEAR(p.depth_of_focus_m(1.0), 4.4e-6, 1e-18);
  EXPECT_NEAR(p.depth_of_focus_m(2.0), 4.0 * 4.4e-6, 1e-17);
  std::printf("depth of focus at f = %.3f m (f/%.1f, %.0f nm): +-%.2f um\n", p.focal_length_m,
              p.focal_ratio(p.focal_length_m), p.wavelength_m * 1e9, p.depth_of_focus_m(p.focal_length_m) * 1e6);
}

// ---------------------------------------------------------------------------------------------
// mirror.json and the derived quantities.

TEST(MirrorParams, DeployedConfigLoadsAndRoundTrips) {
  const MirrorConfig c = deployed();
  const MirrorParams& p = c.params;
  // 1.8 mm of mercury over a 0.5 m disc: 4.78 kg, J_f = 1/2 m r^2 = 0.149 kg m^2.
  EXPECT_NEAR(p.fluid_mass_kg(), 13534.0 * std::numbers::pi * 0.0625 * 0.0018, 1e-12);
  EXPECT_NEAR(p.fluid_inertia_kg_m2(), 0.5 * p.fluid_mass_kg() * 0.0625, 1e-12);
  EXPECT_LE(p.default_rate_rad_s(), p.w_max_rad_s);
  EXPECT_LT(p.min_focal_length_m(), p.focal_length_m);
  const MirrorParams q = MirrorParams::from_json(p.to_json());
  EXPECT_EQ(q.to_json(), p.to_json());
  const SpinGains g = SpinGains::from_json(c.control.to_json(), "control", SpinGains{}, p);
  EXPECT_EQ(g.to_json(), c.control.to_json());
  std::printf(
      "mirror: D %.2f m, Hg %.1f mm = %.2f kg, J_f %.4f, J_c %.3f kg m^2; f %.2f m at %.4f rad/s; "
      "rate_max %.2f rad/s (f >= %.3f m)\n",
      p.diameter_m, p.layer_thickness_m * 1e3, p.fluid_mass_kg(), p.fluid_inertia_kg_m2(), p.container_inertia_kg_m2,
      p.focal_length_m, p.default_rate_rad_s(), p.w_max_rad_s, p.min_focal_length_m());
}

TEST(MirrorParams, EveryBadFieldIsNamed) {
  const Json good = deployed_json().at("params");
  ASSERT_EQ(params_error(good), "");
  int checked = 0;
  for (const auto& [key, value] : good.items()) {
    if (value.is_object()) {
      for (const auto& [leaf, v] : value.items()) {
        if (leaf[0] == '_') continue;
        const std::string name = "mirror.json.params." + key + "." + leaf;
        const bool integral = v.is_number_integer();
        std::vector<Json> bads{Json("text")};
        if (integral) {
          bads.push_back(Json(-1));
          if (leaf != "seed") bads.push_back(Json(100000));
          bads.push_back(Json(1.5));  // not an integer
        } else {
          bads.push_back(Json(-1.0));
          bads.push_back(Json(1e9));
        }
        for (const Json& bad : bads) {
          Json j = good;
          j[key][leaf] = bad;
          const std::string e = params_error(j);
          EXPECT_NE(e.find(name), std::string::npos) << name << " = " << bad.dump() << " gave: " << e;
          // An out-of-range number states the allowed range; a wrong type says what was expected.
          const bool range = bad.is_number() && (integral == bad.is_number_integer());
          EXPECT_NE(e.find(range ? "allowed" : "expected"), std::string::npos) << e;
          ++checked;
        }
        // A required group's field may not be missing.
        if (key != "disturbance" && key != "sensor") {
          Json j = good;
          j[key].erase(leaf);
          const std::string e = params_error(j);
          EXPECT_NE(e.find(name + ": required field is missing"), std::string::npos) << e;
        }
      }
    } else {
      Json j = good;
      j[key] = -1.0;
      EXPECT_NE(params_error(j).find("mirror.json.params." + key), std::string::npos) << key;
    }
  }
  EXPECT_GE(checked, 3 * 26);  // 26 fields, three bad values each (four for the harmonic)
  // A typo'd key is rejected by name.
  Json j = good;
  j["motor"]["resistanse_ohm"] = 2.5;
  EXPECT_NE(params_error(j).find("unknown field(s): resistanse_ohm"), std::string::npos);
}

TEST(MirrorParams, CrossChecksNameTheirField) {
  const Json good = deployed_json().at("params");
  {  // a focal length whose rate is above rate_max
    Json j = good;
    j["mirror"]["focal_length_m"] = 0.5;
    const std::string e = params_error(j);
    EXPECT_NE(e.find("mirror.focal_length_m"), std::string::npos) << e;
    EXPECT_NE(e.find("rate_max_rad_s"), std::string::npos) << e;
  }
  {  // a supply too low to accelerate at rate_max
    Json j = good;
    j["motor"]["voltage_max_v"] = 0.5;
    EXPECT_NE(params_error(j).find("motor.voltage_max_v"), std::string::npos);
  }
  {  // an armature time constant RK4 cannot resolve at the step
    Json j = good;
    j["motor"]["inductance_h"] = 1e-3;  // R h / L = 2.5
    const std::string e = params_error(j);
    EXPECT_NE(e.find("motor.inductance_h"), std::string::npos) << e;
    EXPECT_NE(e.find("allowed [0.0025, 10] H"), std::string::npos) << e;
  }
  {  // a Coulomb tanh too steep for the step
    Json j = good;
    j["friction"]["coulomb_nm"] = 1.0;
    const std::string e = params_error(j);
    EXPECT_NE(e.find("friction.coulomb_velocity_rad_s"), std::string::npos) << e;
    EXPECT_NE(e.find("allowed [0.01, 1] rad/s"), std::string::npos) << e;
  }
  {  // the disturbance and sensor groups are optional: absent is off
    Json j = good;
    j.erase("disturbance");
    j.erase("sensor");
    const MirrorParams p = MirrorParams::from_json(j);
    EXPECT_EQ(p.ripple_amplitude_nm, 0.0);
    EXPECT_EQ(p.noise_torque_nm, 0.0);
    EXPECT_EQ(p.speed_noise_rad_s, 0.0);
    EXPECT_EQ(p.current_noise_a, 0.0);
  }
  {  // the file's top level: params and control, nothing else
    Json j = deployed_json();
    j["contol"] = Json::object();
    EXPECT_NE(error_of([&] { (void)MirrorConfig::from_json(j, "mirror.json"); }).find("unknown field(s): contol"),
              std::string::npos);
  }
}

// ---------------------------------------------------------------------------------------------
// The drive.

TEST(MirrorDrive, FluidCouplingIsInternalPointwise) {
  // J_c w_c' + J_f w_f' = Kt i - F(w_c) + ripple + T_n at any state: T_fl cancels.
  MirrorParams p = deployed().params;
  const MirrorDrive d(p);
  const double J_c = p.container_inertia_kg_m2, J_f = p.fluid_inertia_kg_m2();
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(-3.0, 3.0);
  for (int k = 0; k < 1000; ++k) {
    const Vec4 x(u(rng) * 100, u(rng), u(rng) * 0.2, u(rng));
    const double V = 4 * u(rng), Tn = 1e-3 * u(rng);
    const Vec4 dx = d.derivative(x, V, Tn);
    const double external = d.motor_torque(x[2]) - d.friction_torque(x[1]) + d.ripple_torque(x[0]) + Tn;
    EXPECT_NEAR(J_c * dx[1] + J_f * dx[3], external, 1e-15 * (1 + std::abs(J_f * dx[3]))) << k;
    EXPECT_NEAR(J_f * dx[3], d.coupling_torque(x[1], x[3]), 1e-16);
  }
}

TEST(MirrorDrive, AngularMomentumBalanceWithVZeroAndNoFriction) {
  // With V held, no friction, ripple or noise, the drive is linear and Kt i = (Kt / R)(V - Ke w_c
  // - L i'). So P = J_c w_c + J_f w_f + (Kt / R)(L i + Ke theta_c) - (Kt / R) V t is an exact
  // linear invariant, which RK4 keeps to rounding: J_c w_c + J_f w_f changes only by the motor's
  // torque (the short-circuited armature brakes); the container-fluid exchange is internal. With
  // the motor's torque accounted, the fluid, spun up from the container, conserves it.
  MirrorParams p = ideal(deployed().params);
  p.b_nms_per_rad = 0;
  p.Tc_nm = 0;
  const double J_c = p.container_inertia_kg_m2, J_f = p.fluid_inertia_kg_m2();
  for (double V : {0.0, 1.5}) {
    DriveState x0;
    x0.w_c = 2.0;  // container spinning, fluid at rest: the fluid spins up from the container
    MirrorDrive d(p, x0);
    long n = 0;  // steps taken; t = n h exactly (MirrorDrive::t() sums h and rounds)
    auto P = [&](const MirrorDrive& m) {
      const DriveState& s = m.state();
      return J_c * s.w_c + J_f * s.w_f + p.Kt_nm_per_a / p.R_ohm * (p.L_h * s.i + p.Ke_v_s_per_rad * s.theta_c) -
             p.Kt_nm_per_a / p.R_ohm * V * (static_cast<double>(n) * p.step_s);
    };
    auto scale = [&](const MirrorDrive& m) {  // the largest term: what rounding is relative to
      const DriveState& s = m.state();
      const double k = p.Kt_nm_per_a / p.R_ohm;
      return std::max({std::abs(J_c * s.w_c), std::abs(J_f * s.w_f), std::abs(k * p.L_h * s.i),
                       std::abs(k * p.Ke_v_s_per_rad * s.theta_c), std::abs(k * V * m.t())});
    };
    const double P0 = P(d);
    double max_dev = 0, max_scale = scale(d);
    for (int k = 0; k < 20000; ++k) {
      d.step(V);
      ++n;
      max_dev = std::max(max_dev, std::abs(P(d) - P0));
      max_scale = std::max(max_scale, scale(d));
    }
    EXPECT_LT(max_dev, 1e-13 * max_scale) << "V = " << V;
    std::printf("momentum invariant, V = %.1f V: max drift %.2g (largest term %.2g) over %ld steps\n", V, max_dev,
                max_scale, n);
    EXPECT_GT(d.state().w_f, 0.2) << "the fluid did not spin up";  // the exchange really happened
  }
  // Energy: with V = 0 the drive only dissipates (R i^2 and the fluid's shear).
  MirrorDrive d(p, DriveState{0, 2.0, 0, 0});
  auto E = [&] {
    const DriveState& s = d.state();
    return 0.5 * (J_c * s.w_c * s.w_c + J_f * s.w_f * s.w_f + p.L_h * s.i * s.i);
  };
  double last = E();
  for (int k = 0; k < 20000; ++k) {
    d.step(0.0);
    EXPECT_LE(E(), last * (1 + 1e-15));
    last = E();
  }
}

TEST(MirrorDrive, VoltageClampAndMeasurement) {
  const MirrorParams p = deployed().params;
  MirrorDrive d(p, steady(p, 2.0));
  EXPECT_EQ(d.step(100.0), p.V_max_v);
  EXPECT_EQ(d.applied_voltage(), p.V_max_v);
  EXPECT_EQ(d.step(-100.0), -p.V_max_v);
  EXPECT_EQ(d.step(kNaN), 0.0);  // a broken command: the amplifier's safe state
  EXPECT_EQ(d.step(0.3), 0.3);

  // Sensor statistics at a constant state, and the quantum of the speed reading.
  const double w = d.state().w_c, i = d.state().i;
  double sw = 0, sw2 = 0, si = 0, si2 = 0;
  const int n = 20000;
  for (int k = 0; k < n; ++k) {
    const MirrorMeasurement m = d.measure();
    const double steps = m.w_c_rad_s / p.speed_quantum_rad_s;
    ASSERT_NEAR(steps, std::round(steps), 1e-6);
    sw += m.w_c_rad_s - w;
    sw2 += (m.w_c_rad_s - w) * (m.w_c_rad_s - w);
    si += m.i_a - i;
    si2 += (m.i_a - i) * (m.i_a - i);
  }
  const double sd_w = std::sqrt(sw2 / n), sd_i = std::sqrt(si2 / n);
  const double sd_w_expected =
      std::sqrt(p.speed_noise_rad_s * p.speed_noise_rad_s + p.speed_quantum_rad_s * p.speed_quantum_rad_s / 12.0);
  EXPECT_NEAR(sd_w, sd_w_expected, 0.03 * sd_w_expected);
  EXPECT_NEAR(sd_i, p.current_noise_a, 0.03 * p.current_noise_a);
  EXPECT_LT(std::abs(sw / n), 4 * sd_w / std::sqrt(n));
  EXPECT_LT(std::abs(si / n), 4 * sd_i / std::sqrt(n));

  // Seeded: the same seeds give the same run.
  MirrorDrive a(p, steady(p, 2.0)), b(p, steady(p, 2.0));
  for (int k = 0; k < 1000; ++k) {
    a.step(0.5);
    b.step(0.5);
    ASSERT_EQ(a.measure().w_c_rad_s, b.measure().w_c_rad_s);
  }
  EXPECT_EQ(a.state().pack(), b.state().pack());
}

TEST(MirrorDrive, RippleHasItsHarmonicPerTurn) {
  const MirrorParams p = deployed().params;
  const MirrorDrive d(p);
  const double period = 2 * std::numbers::pi / p.ripple_harmonics_per_rev;
  EXPECT_NEAR(d.ripple_torque(period / 4), p.ripple_amplitude_nm, 1e-15);
  EXPECT_NEAR(d.ripple_torque(1.3 + period), d.ripple_torque(1.3), 1e-15);
  EXPECT_NEAR(d.ripple_torque(1.3 + period / 2), -d.ripple_torque(1.3), 1e-15);
}

// ---------------------------------------------------------------------------------------------
// The reference.

TEST(RateProfile, SpinUpIsAnSCurveWithoutOvershoot) {
  const double A = 0.018, J = 0.005, w1 = 2.2147234590350102;
  RateProfile r;
  r.plan(3.0, 0.0, 0.0, w1, A, J);
  // Time-optimal: ramp A / J, cruise, ramp A / J: total w1 / A + A / J.
  EXPECT_NEAR(r.t_end() - 3.0, w1 / A + A / J, 1e-9);
  double max_w = 0, last_w = 0, last_a = 0;
  for (double t = 3.0; t < r.t_end() + 5; t += 1e-3) {
    const RateSample s = r.sample(t);
    ASSERT_LE(std::abs(s.w_dot), A * (1 + 1e-12)) << t;
    ASSERT_LE(std::abs(s.w_ddot), J) << t;
    ASSERT_GE(s.w, last_w - 1e-15) << "not monotone at " << t;
    ASSERT_NEAR(s.w_dot, last_a, J * 1e-3 * (1 + 1e-9)) << "w_ref' jumps at " << t;  // continuous
    max_w = std::max(max_w, s.w);
    last_w = s.w;
    last_a = s.w_dot;
  }
  EXPECT_LE(max_w, w1 * (1 + 1e-7)) << "overshoot beyond 1e-7 relative";
  EXPECT_LE(max_w, w1 * (1 + 1e-14)) << "overshoot beyond rounding";
  const RateSample end = r.sample(r.t_end());
  EXPECT_EQ(end.w, w1);
  EXPECT_EQ(end.w_dot, 0.0);
  EXPECT_EQ(end.w_ddot, 0.0);
  // Just before the end the profile has arrived to rounding (it settles, no tail).
  EXPECT_NEAR(r.sample(r.t_end() - 1e-9).w, w1, 1e-14);
}

TEST(RateProfile, ShortMovesRetargetsAndDescents) {
  const double A = 0.018, J = 0.005;
  RateProfile r;
  // Too short to reach A: triangular acceleration, peak sqrt(J d).
  r.plan(0.0, 1.0, 0.0, 1.01, A, J);
  EXPECT_NEAR(r.t_end(), 2 * std::sqrt(0.01 / J), 1e-9);
  EXPECT_NEAR(r.sample(r.t_end() / 2).w_dot, std::sqrt(J * 0.01), 1e-12);
  EXPECT_NEAR(r.sample(r.t_end() / 2).w, 1.005, 1e-12);
  // Descent to rest is the mirror image of the ascent.
  r.plan(0.0, 2.0, 0.0, 0.0, A, J);
  RateProfile up;
  up.plan(0.0, 0.0, 0.0, 2.0, A, J);
  EXPECT_NEAR(r.t_end(), up.t_end(), 1e-12);
  for (double t = 0; t < r.t_end(); t += 0.37) EXPECT_NEAR(r.sample(t).w, 2.0 - up.sample(t).w, 1e-12);
  // Retarget while accelerating: w and w' continuous, limits held, lands on the new target.
  up.plan(0.0, 0.0, 0.0, 2.0, A, J);
  const RateSample mid = up.sample(50.0);
  RateProfile re;
  re.plan(50.0, mid.w, mid.w_dot, 1.0, A, J);
  EXPECT_NEAR(re.sample(50.0).w, mid.w, 1e-15);
  EXPECT_NEAR(re.sample(50.0).w_dot, mid.w_dot, 1e-15);
  for (double t = 50.0; t < re.t_end() + 1; t += 1e-2) {
    const RateSample s = re.sample(t);
    ASSERT_LE(std::abs(s.w_dot), A * (1 + 1e-12));
    ASSERT_LE(std::abs(s.w_ddot), J);
    ASSERT_LE(s.w, 1.0 * (1 + 1e-12)) << "came down through its target";
  }
  EXPECT_EQ(re.sample(re.t_end()).w, 1.0);
  // Retarget below the current rate while still accelerating upward: the reference must first
  // bring w' to 0 at the jerk limit (a rise of w'^2 / 2J, the least possible), then comes down.
  re.plan(50.0, mid.w, mid.w_dot, mid.w - 0.1, A, J);
  EXPECT_EQ(re.sample(re.t_end()).w, mid.w - 0.1);
  double peak = 0;
  for (double t = 50.0; t < re.t_end(); t += 1e-3) peak = std::max(peak, re.sample(t).w);
  EXPECT_NEAR(peak, mid.w + mid.w_dot * mid.w_dot / (2 * J), 1e-6);  // the unavoidable stopping rise
}

// ---------------------------------------------------------------------------------------------
// The closed loop.

TEST(SpinControl, PerfectModelFollowsTheDesignedErrorDynamics) {
  // Plant and law share the deployed model with ripple, noise and sensor errors off. On rate, the
  // container is kicked by dw; the error must follow z''' + k1 z'' + k0 z' + ki z = 0, z = int e,
  // from z(0) = 0, e(0) = dw, e'(0) = y'(0), solved in closed form through the modes of the
  // companion matrix.
  const MirrorConfig c = deployed();
  const MirrorParams p = ideal(c.params);
  const double w_t = p.default_rate_rad_s(), dw = 1e-3;
  Loop loop(p, p, c.control, steady(p, w_t));
  loop.ctl.set_target_focal_length(p.focal_length_m);
  loop.ctl.activate(0.0, loop.drive.measure());
  ASSERT_EQ(loop.ctl.phase(), SpinController::Phase::kOnRate);
  DriveState kicked = loop.drive.state();
  kicked.w_c += dw;
  loop.drive.set_state(kicked);
  const Vec4 dx0 = loop.drive.derivative(kicked.pack(), 0.0, 0.0);

  const SpinGains& g = c.control;
  Eigen::Matrix3d A;
  A << 0, 1, 0, 0, 0, 1, -g.ki(), -g.k0(), -g.k1();
  const Eigen::EigenSolver<Eigen::Matrix3d> es(A);
  const Eigen::Matrix3cd Vm = es.eigenvectors();
  const Eigen::Vector3cd lambda = es.eigenvalues();
  const Eigen::Vector3cd c0 = Vm.inverse() * Eigen::Vector3cd(0.0, dw, dx0[1]);
  auto e_analytic = [&](double t) {
    std::complex<double> e = 0;
    for (int k = 0; k < 3; ++k) e += Vm(1, k) * c0[k] * std::exp(lambda[k] * t);
    return e.real();
  };
  // The designed poles: -p and w (-zeta +- j sqrt(1 - zeta^2)).
  for (int k = 0; k < 3; ++k) EXPECT_LT(lambda[k].real(), 0.0);

  double max_dev = 0, max_e = 0;
  for (int k = 0; k < 2000; ++k) {  // 2 s: about 6 time constants of the slowest pole
    const double t = loop.drive.t();
    const double e = loop.drive.state().w_c - w_t;
    max_dev = std::max(max_dev, std::abs(e - e_analytic(t)));
    max_e = std::max(max_e, std::abs(e));
    loop.step();
  }
  std::printf("designed error dynamics: poles %.2f, %.2f%+.2fj /s; max |e - e_ode| = %.3g of the %.0e rad/s kick\n",
              lambda[0].real(), lambda[1].real(), std::abs(lambda[1].imag()), max_dev / dw, dw);
  EXPECT_LT(max_dev, 0.01 * dw) << "the loop does not follow its designed error ODE";
  EXPECT_LT(std::abs(loop.drive.state().w_c - w_t), 1e-3 * dw) << "did not return to the reference";
}

TEST(SpinControl, PerfectModelSpinUpTracksWithoutOvershoot) {
  const MirrorConfig c = deployed();
  const MirrorParams p = ideal(c.params);
  const double w_t = p.default_rate_rad_s();
  Loop loop(p, p, c.control);
  loop.ctl.set_target_focal_length(p.focal_length_m);
  double max_track = 0, max_wc = 0, max_wf = 0;
  for (int k = 0; k < 230000; ++k) {  // the reference arrives at 126.6 s, the fluid ~90 s later
    loop.step();
    max_track = std::max(max_track, std::abs(loop.at_update.w_c - loop.ctl.reference().w));
    max_wc = std::max(max_wc, loop.drive.state().w_c);
    max_wf = std::max(max_wf, loop.drive.state().w_f);
  }
  std::printf("perfect model spin-up: max |w_c - w_ref| %.3g rad/s; overshoot w_c %.3g, w_f %.3g (relative)\n",
              max_track, max_wc / w_t - 1, max_wf / w_t - 1);
  EXPECT_LT(max_track, 1e-6 * w_t);
  EXPECT_LE(max_wc, w_t * (1 + 1e-7));
  EXPECT_LE(max_wf, w_t * (1 + 1e-7));
  EXPECT_NEAR(loop.drive.state().w_f, w_t, 1e-8 * w_t) << "did not settle";
}

namespace {

struct RunFigures {
  double t_ref_arrival = -1;  // reference on target
  double t_in_dof = -1;       // fluid's focal error within the depth of focus from then on
  double t_1ppm = -1;         // fluid rate within 1 ppm for the first time
  double max_V = 0, max_ref_acc = 0, max_fluid_acc = 0;
};

}  // namespace

TEST(SpinControl, SpinUpSteadyAndSpinDownWithRippleAndNoise) {
  // The deployed configuration: ripple, noise torque, speed and current noise, speed quantum all
  // on; the plant's friction 1.5 times the law's model (the integral must take it).
  const MirrorConfig c = deployed();
  const MirrorParams& model = c.params;
  MirrorParams plant = model;
  plant.b_nms_per_rad *= 1.5;
  plant.Tc_nm *= 1.5;
  const double w_t = model.default_rate_rad_s(), f_t = model.focal_length_m, g = model.g_m_s2;
  const double dof = model.depth_of_focus_m(f_t), alpha = model.alpha_max_rad_s2;
  Loop loop(plant, model, c.control);
  loop.ctl.set_target_focal_length(f_t);

  RunFigures fig;
  auto check_limits = [&](double t) {
    ASSERT_LE(std::abs(loop.V), model.V_max_v) << t;
    ASSERT_LE(std::abs(loop.drive.applied_voltage()), model.V_max_v) << t;
    ASSERT_LE(std::abs(loop.ctl.reference().w_dot), alpha) << t;
    ASSERT_LE(std::abs(loop.drive.fluid_acceleration()), alpha) << t;
    fig.max_V = std::max(fig.max_V, std::abs(loop.V));
    fig.max_ref_acc = std::max(fig.max_ref_acc, std::abs(loop.ctl.reference().w_dot));
    fig.max_fluid_acc = std::max(fig.max_fluid_acc, std::abs(loop.drive.fluid_acceleration()));
  };

  // Spin-up from rest, then settle: 240 s.
  const long n_up = 240000;
  for (long k = 0; k < n_up; ++k) {
    loop.step();
    const double t = loop.drive.t(), w_f = loop.drive.state().w_f;
    check_limits(t);
    if (fig.t_ref_arrival < 0 && loop.ctl.phase() == SpinController::Phase::kOnRate) fig.t_ref_arrival = t;
    const double df = w_f > 0 ? focal_error_exact(w_f, w_t, g) : kInf;
    if (std::abs(df) > dof)
      fig.t_in_dof = -1;
    else if (fig.t_in_dof < 0)
      fig.t_in_dof = t;
    if (fig.t_1ppm < 0 && std::abs(w_f - w_t) <= 1e-6 * w_t) fig.t_1ppm = t;
  }
  ASSERT_GT(fig.t_ref_arrival, 0);
  ASSERT_GT(fig.t_in_dof, 0);

  // Steady: 60 s of the fluid's rate and focus.
  double s_rel = 0, s_rel2 = 0, s_df2 = 0, max_df = 0, s_c2 = 0;
  const long n_ss = 60000;
  for (long k = 0; k < n_ss; ++k) {
    loop.step();
    check_limits(loop.drive.t());
    const DriveState& x = loop.drive.state();
    const double rel = (x.w_f - w_t) / w_t, df = focal_error_exact(x.w_f, w_t, g);
    s_rel += rel;
    s_rel2 += rel * rel;
    s_df2 += df * df;
    s_c2 += (x.w_c - w_t) * (x.w_c - w_t) / (w_t * w_t);
    max_df = std::max(max_df, std::abs(df));
  }
  const double rms_ppm = 1e6 * std::sqrt(s_rel2 / n_ss), mean_ppm = 1e6 * s_rel / n_ss;
  const double rms_df_um = 1e6 * std::sqrt(s_df2 / n_ss), max_df_um = 1e6 * max_df;
  std::printf(
      "spin-up 0 -> %.4f rad/s (f = %.2f m): reference on target at %.2f s, fluid within 1 ppm at %.2f s, "
      "focus within +-%.2f um for good at %.2f s\n",
      w_t, f_t, fig.t_ref_arrival, fig.t_1ppm, dof * 1e6, fig.t_in_dof);
  std::printf(
      "steady 60 s, ripple + noise on: fluid rate error RMS %.3f ppm (mean %+.3f ppm); container %.1f ppm RMS; "
      "focal error RMS %.3f um, max %.3f um (depth of focus +-%.2f um)\n",
      rms_ppm, mean_ppm, 1e6 * std::sqrt(s_c2 / n_ss), rms_df_um, max_df_um, dof * 1e6);
  EXPECT_LE(rms_ppm, 1.0);
  EXPECT_LE(max_df, dof);

  // Spin-down to rest at the same limits.
  loop.ctl.stop();
  EXPECT_EQ(loop.ctl.phase(), SpinController::Phase::kStopping);
  double t_stopped = -1;
  for (long k = 0; k < 200000; ++k) {
    loop.step();
    check_limits(loop.drive.t());
    if (t_stopped < 0 && loop.ctl.phase() == SpinController::Phase::kStopped) t_stopped = loop.drive.t();
  }
  ASSERT_GT(t_stopped, 0);
  std::printf(
      "spin-down: reference at rest %.2f s after stop(); fluid then %.2g rad/s; max |V| %.3f V of %.1f; "
      "max |w_ref'| %.4f, max |w_f'| %.5f rad/s^2 (limit %.3f)\n",
      t_stopped - 300.0, loop.drive.state().w_f, fig.max_V, model.V_max_v, fig.max_ref_acc, fig.max_fluid_acc, alpha);
  EXPECT_LT(std::abs(loop.drive.state().w_c), 1e-3);
  EXPECT_LT(std::abs(loop.drive.state().w_f), 1e-3);
  EXPECT_EQ(loop.ctl.target_focal_length(), kInf);
}

TEST(SpinControl, SaturationWithAntiWindup) {
  // A supply just able to hold the drive's limits (0.8 V): a 0.2 rad/s kick on the container
  // saturates the law; |V| <= V_max holds, the integral does not wind up (the recovery does not
  // overshoot by more than the unsaturated loop's own response would), and the loop returns.
  const MirrorConfig c = deployed();
  MirrorParams p = ideal(c.params);
  p.V_max_v = 0.8;
  const double w_t = p.default_rate_rad_s();
  Loop loop(p, p, c.control, steady(p, w_t));
  loop.ctl.set_target_focal_length(p.focal_length_m);
  loop.ctl.activate(0.0, loop.drive.measure());
  DriveState x = loop.drive.state();
  x.w_c -= 0.2;
  loop.drive.set_state(x);
  int saturated = 0;
  double overshoot = 0;
  for (int k = 0; k < 20000; ++k) {
    loop.step();
    ASSERT_LE(std::abs(loop.V), p.V_max_v);
    saturated += loop.ctl.saturated();
    overshoot = std::max(overshoot, loop.drive.state().w_c - w_t);
  }
  EXPECT_GT(saturated, 10) << "the test did not saturate";
  EXPECT_LT(overshoot, 0.02 * 0.2) << "integral windup";  // 0.0018 rad/s; without anti-windup 0.13
  EXPECT_NEAR(loop.drive.state().w_c, w_t, 1e-9);
  std::printf("saturation: %d steps at |V| = %.1f V after a 0.2 rad/s kick; overshoot %.3g rad/s\n", saturated,
              p.V_max_v, overshoot);
}

// ---------------------------------------------------------------------------------------------
// Commands and gains.

TEST(SpinControl, FocalLengthCommandRejectsAndChangesNothing) {
  const MirrorConfig c = deployed();
  const MirrorParams p = ideal(c.params);
  Loop loop(p, p, c.control);
  loop.ctl.set_target_focal_length(1.0);
  for (int k = 0; k < 30000; ++k) loop.step();  // mid-spin-up
  const double target = loop.ctl.target_rate();
  const auto phase = loop.ctl.phase();
  const Json gains = loop.ctl.gains();
  const double f_min = loop.ctl.min_focal_length();
  EXPECT_NEAR(f_min, p.g_m_s2 / (2 * p.w_max_rad_s * p.w_max_rad_s), 1e-15);
  for (double f : {kNaN, 0.0, -1.0, kInf, -kInf, 0.5, f_min * (1 - 1e-6)}) {
    const std::string e = error_of([&] { loop.ctl.set_target_focal_length(f); });
    EXPECT_NE(e.find("focal_length_m"), std::string::npos) << f << ": " << e;
    EXPECT_NE(e.find("allowed ["), std::string::npos) << e;
    EXPECT_EQ(loop.ctl.target_rate(), target);
    EXPECT_EQ(loop.ctl.phase(), phase);
  }
  EXPECT_NE(error_of([&] { loop.ctl.set_target_focal_length(0.5); }).find("rate_max_rad_s"), std::string::npos);
  // The reference goes on as planned: one more step lands where an untouched twin lands.
  Loop twin(p, p, c.control);
  twin.ctl.set_target_focal_length(1.0);
  for (int k = 0; k < 30001; ++k) twin.step();
  loop.step();
  EXPECT_EQ(loop.ctl.reference().w, twin.ctl.reference().w);
  EXPECT_EQ(loop.drive.state().pack(), twin.drive.state().pack());
  // The shortest focal length is accepted.
  EXPECT_EQ(error_of([&] { loop.ctl.set_target_focal_length(f_min); }), "");
  EXPECT_LE(loop.ctl.target_rate(), p.w_max_rad_s);
  EXPECT_EQ(loop.ctl.gains(), gains);
}

TEST(SpinControl, GainsAreValidatedNamedAndAllOrNothing) {
  const MirrorConfig c = deployed();
  SpinController ctl(c.params, c.control);
  const Json before = ctl.gains();
  for (const auto& [key, v] : before.items()) {
    for (const Json& bad : {Json(-1.0), Json(1e6), Json("x")}) {
      Json j = before;
      j[key] = bad;
      j["damping"] = key == "damping" ? bad : Json(1.0);  // a valid change next to the bad one
      const std::string e = error_of([&] { ctl.configure(j); });
      EXPECT_NE(e.find("mirror gains." + key), std::string::npos) << key << " " << bad.dump() << ": " << e;
      EXPECT_EQ(ctl.gains(), before) << "a rejected configure changed " << key;
    }
  }
  // The reference's acceleration may not exceed the drive's no-sloshing limit.
  const std::string e = error_of([&] { ctl.configure(Json{{"acceleration_rad_s2", 0.021}}); });
  EXPECT_NE(e.find("acceleration_rad_s2"), std::string::npos);
  EXPECT_NE(e.find("0.02]"), std::string::npos) << e;
  EXPECT_NE(error_of([&] {
              ctl.configure(Json{{"bandwith_rad_s", 5}});
            }).find("unknown field(s): bandwith_rad_s"),
            std::string::npos);
  // A valid partial change applies and keeps the rest.
  ctl.configure(Json{{"bandwidth_rad_s", 15.0}});
  EXPECT_EQ(ctl.spin_gains().bandwidth_rad_s, 15.0);
  EXPECT_EQ(ctl.spin_gains().damping, c.control.damping);
  // The gains place (s + p)(s^2 + 2 zeta w s + w^2).
  const SpinGains& g = ctl.spin_gains();
  const double w = g.bandwidth_rad_s, z = g.damping, pi = g.integral_pole_rad_s;
  EXPECT_DOUBLE_EQ(g.k1(), 2 * z * w + pi);
  EXPECT_DOUBLE_EQ(g.k0(), w * w + 2 * z * w * pi);
  EXPECT_DOUBLE_EQ(g.ki(), w * w * pi);
}

TEST(SpinControl, ActivationIsBumplessAndStopBeforeActivation) {
  const MirrorConfig c = deployed();
  const MirrorParams p = ideal(c.params);
  const double w = 2.0;
  // Activated on a spinning mirror with no command: it holds the measured rate.
  Loop loop(p, p, c.control, steady(p, w));
  for (int k = 0; k < 5000; ++k) loop.step();
  EXPECT_EQ(loop.ctl.phase(), SpinController::Phase::kOnRate);
  EXPECT_NEAR(loop.drive.state().w_c, w, 1e-9);
  EXPECT_NEAR(loop.drive.state().w_f, w, 1e-9);
  // stop() before the first update: spins down from the measured rate once active.
  Loop down(p, p, c.control, steady(p, w));
  down.ctl.stop();
  EXPECT_EQ(down.ctl.phase(), SpinController::Phase::kInactive);
  down.step();
  EXPECT_EQ(down.ctl.phase(), SpinController::Phase::kStopping);
  EXPECT_EQ(SpinController::phase_name(down.ctl.phase()), "stopping");
  for (int k = 0; k < 200000; ++k) down.step();
  EXPECT_EQ(down.ctl.phase(), SpinController::Phase::kStopped);
  EXPECT_LT(std::abs(down.drive.state().w_f), 1e-6);
  // Retuning mid-ramp replans from where the reference is, w_ref and w_ref' continuous.
  Loop re(p, p, c.control);
  re.ctl.set_target_focal_length(1.0);
  for (int k = 0; k < 50000; ++k) re.step();
  const RateSample before = re.ctl.reference();
  re.ctl.configure(Json{{"acceleration_rad_s2", 0.01}});
  re.step();
  EXPECT_NEAR(re.ctl.reference().w, before.w + before.w_dot * 1e-3, 1e-8);
  EXPECT_NEAR(re.ctl.reference().w_dot, before.w_dot, c.control.jerk_rad_s3 * 1e-3 * 1.01);
  // A broken reading drives nothing and leaves the law as it was.
  const double z = re.ctl.integral();
  EXPECT_EQ(re.ctl.update(re.drive.t(), MirrorMeasurement{kNaN, 0.0}), 0.0);
  EXPECT_EQ(re.ctl.integral(), z);
}

TEST(SpinControl, RearmAfterCoastingReplansFromTheMeasuredRate) {
  // On rate at f = 1 m, then the plant's watchdog holds 0 V for 2 s (the fluid coasts, the
  // shorted armature brakes) while the law keeps running on its reference, as the controller
  // does while the plant reports the fault. Re-arming with the same target:
  const MirrorConfig c = deployed();
  const MirrorParams p = ideal(c.params);
  const double w_t = p.default_rate_rad_s();
  auto coasted = [&] {
    auto loop = std::make_unique<Loop>(p, p, c.control, steady(p, w_t));
    loop->ctl.set_target_focal_length(1.0);
    for (int k = 0; k < 2000; ++k) {
      (void)loop->ctl.update(loop->drive.t(), loop->drive.measure());
      loop->drive.step(0.0);
    }
    return loop;
  };
  // Re-targeted without release(): planned from the stale reference (still at w_t), so the first
  // step sees the whole lost rate as an error and the drive saturates.
  auto stale = coasted();
  const double lost = w_t - stale->drive.state().w_c;
  ASSERT_GT(lost, 0.1) << "the coast should lose rate";
  stale->ctl.set_target_focal_length(1.0);
  stale->step();
  EXPECT_TRUE(stale->ctl.saturated()) << "V " << stale->V;
  // release() first: the next update seeds from the measured state, so the reference starts at
  // the measured rate and the voltage rises from the 0 V the drive held, never saturating.
  auto re = coasted();
  const double w_meas = re->drive.measure().w_c_rad_s;
  re->ctl.release();
  EXPECT_FALSE(re->ctl.active());
  re->ctl.set_target_focal_length(1.0);
  EXPECT_EQ(re->ctl.phase(), SpinController::Phase::kInactive);
  re->step();
  EXPECT_EQ(re->ctl.phase(), SpinController::Phase::kSlewing);
  EXPECT_DOUBLE_EQ(re->ctl.reference().w, w_meas);
  const double V1 = re->V;
  EXPECT_LT(std::abs(V1), 0.5) << "voltage jump at re-arm";
  double V_max = std::abs(V1), dV_max = 0, V_prev = V1;
  bool saturated = false;
  int k = 0;
  for (; k < 120000 && re->ctl.phase() != SpinController::Phase::kOnRate; ++k) {
    re->step();
    V_max = std::max(V_max, std::abs(re->V));
    dV_max = std::max(dV_max, std::abs(re->V - V_prev));
    V_prev = re->V;
    saturated = saturated || re->ctl.saturated();
  }
  ASSERT_EQ(re->ctl.phase(), SpinController::Phase::kOnRate);
  for (int j = 0; j < 60000; ++j) re->step();  // 60 s: 12 fluid time constants
  std::printf("re-arm after a 2 s coast: %.4f rad/s lost; first V %.3f V, max |V| %.3f V, max step %.3f V; "
              "back on rate after %.1f s, 60 s later |w_f - w_t| = %.2g rad/s\n",
              lost, V1, V_max, dV_max, k * p.step_s, std::abs(re->drive.state().w_f - w_t));
  EXPECT_FALSE(saturated);
  EXPECT_LT(V_max, 0.25 * p.V_max_v);
  EXPECT_LT(std::abs(re->drive.state().w_f - w_t), 1e-5);
}

TEST(SpinControl, MessagesReadForAPerson) {
  // The texts an operator sees, printed for the record.
  const MirrorConfig c = deployed();
  SpinController ctl(c.params, c.control);
  for (double f : {0.5, kNaN, -1.0})
    std::printf("set_target_focal_length(%g): %s\n", f, error_of([&] { ctl.set_target_focal_length(f); }).c_str());
  Json j = deployed_json().at("params");
  j["motor"]["inductance_h"] = 1e-3;
  std::printf("%s\n", params_error(j).c_str());
  std::printf("%s\n", error_of([&] { ctl.configure(Json{{"acceleration_rad_s2", 0.05}}); }).c_str());
}
