// The laws on a real mount (issue 12): torque saturation, the real closed loop of each law, the
// perturbation observer switched off, the implicit law's margin against an over-estimated
// inertia, unwrapped CSV errors. Closed loops through the batch simulator's public API.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <numbers>
#include <sstream>
#include <unistd.h>

#include "control/nbc_stsm.hpp"
#include "control/tida_pbc.hpp"
#include "control/design.hpp"
#include "model/rk4.hpp"
#include "sim/simulation.hpp"

using namespace lmt;
using namespace lmt::sim;
using namespace lmt::config;

namespace {

constexpr double kDeg = std::numbers::pi / 180.0;
constexpr double kArcsec = kDeg / 3600.0;

const Environment& env() {
  static const Environment e = Environment::load(default_deploy_dir() / "config", default_deploy_dir());
  return e;
}

Scenario regulus(double duration_s) {
  Scenario s = Scenario::load(default_deploy_dir() / "scenarios" / "regulus-2023-03-01.json");
  s.duration_s = duration_s;
  return s;
}

Environment with_u_max(const Eigen::Vector2d& u_max) {
  Environment e = env();
  e.telescope.limits.u_max = u_max;
  return e;
}

plant::Disturbance pulse(int axis, double t_on, double t_off, double torque) {
  plant::Disturbance d;
  d.axis[axis] = true;
  d.t_on_s = t_on;
  d.t_off_s = t_off;
  d.torque_nm = torque;
  return d;
}

}  // namespace

TEST(Saturation, PaperManoeuvreWithATightAzimuthLimitSettlesUnderEveryLaw) {
  // From rest at q = (0, 0) onto Regulus (100 deg / 55 deg away): the laws ask for 30-32 N m on
  // azimuth; with the limit at 8 or 10 N m the axis runs saturated for over a second. Before the
  // anti-windup, NBC-STSM read the shortfall as a disturbance and ran away (17941 deg at 10 N m).
  const Scenario s = regulus(40);
  const auto ref = make_reference(s, env());
  for (const double limit : {8.0, 10.0}) {
    const Environment e = with_u_max({limit, 15.0});
    for (const auto& law : control::controller_names()) {
      const RunResult r = run_closed_loop(s, e, ref, law, {});
      std::printf("u_max,1 = %4.1f N m  %-9s settling q1 %.3f s q2 %.3f s, final error %.2e / %.2e arcsec\n", limit,
                  law.c_str(), r.axes[0].settling_time_s.value_or(-1), r.axes[1].settling_time_s.value_or(-1),
                  r.final_error[0] / kArcsec, r.final_error[1] / kArcsec);
      for (std::size_t i = 0; i < 2; ++i) {
        ASSERT_TRUE(r.axes[i].settling_time_s) << law << " q" << i + 1 << " at " << limit << " N m";
        EXPECT_LT(*r.axes[i].settling_time_s, 10.0) << law;
        EXPECT_LT(std::abs(r.final_error[static_cast<int>(i)]) / kArcsec, 0.1) << law;
      }
      EXPECT_LE(r.axes[0].max_abs_torque_nm, limit) << law;
    }
    // The forward-Euler form has the same anti-windup on w.
    Environment ex = e;
    ex.controllers.gains["nbc-stsm"]["discretisation"] = "explicit";
    const RunResult r = run_closed_loop(s, ex, ref, "nbc-stsm", {});
    ASSERT_TRUE(r.axes[0].settling_time_s && r.axes[1].settling_time_s) << "explicit at " << limit << " N m";
    EXPECT_LT(std::abs(r.final_error[0]) / kArcsec, 1.0);
  }
}

TEST(Saturation, AltitudePulsesUpToAndBeyondTheLimitRecoverUnderEveryLaw) {
  // 14.5 N m for 10 s, inside the 15 N m limit, and 18 N m for 1 s, beyond it: the mount cannot
  // hold the second, but every law must bring the axis back once the pulse ends.
  struct Case {
    double t_on, t_off, torque;
  };
  for (const Case c : {Case{10.0, 20.0, 14.5}, Case{10.0, 11.0, 18.0}}) {
    Scenario s = regulus(40);
    s.plant.disturbances = {pulse(1, c.t_on, c.t_off, c.torque)};
    s.metrics.disturbance_on_s = c.t_on;
    s.metrics.disturbance_off_s = c.t_off;
    s.metrics.recovery_band_arcsec = 1.0;
    const auto ref = make_reference(s, env());
    for (const auto& law : control::controller_names()) {
      const RunResult r = run_closed_loop(s, env(), ref, law, {});
      std::printf("%4.1f N m for %4.1f s  %-9s q2 max deviation %10.3f deg, recovered after %s s\n", c.torque,
                  c.t_off - c.t_on, law.c_str(), r.axes[1].max_deviation_deg,
                  r.axes[1].recovery_time_s ? std::to_string(*r.axes[1].recovery_time_s).c_str() : "never");
      ASSERT_TRUE(r.axes[1].recovery_time_s) << law << " " << c.torque << " N m";
      EXPECT_LT(*r.axes[1].recovery_time_s, 15.0) << law;
      EXPECT_LT(std::abs(r.final_error[1]) / kArcsec, 1.0) << law;
      EXPECT_LE(r.axes[1].max_abs_torque_nm, 15.0) << law;
    }
  }
}

namespace {

Scenario disturbance_scenario() {
  return Scenario::load(default_deploy_dir() / "scenarios" / "regulus-disturbance.json");
}

Environment with_nbc(const Json& patch) {
  Environment e = env();
  for (const auto& [k, v] : patch.items()) e.controllers.gains["nbc-stsm"][k] = v;
  return e;
}

}  // namespace

TEST(Observer, NbcStsmsRejectionOfThePapersDisturbanceComesFromThePerturbationObserver) {
  // The 20 ms perturbation estimate is an addition beyond the paper. Inside the implicit band
  // w+ = -s/h: the super-twisting integral does not integrate, so without the estimate a
  // constant torque is not rejected.
  const Scenario s = disturbance_scenario();
  const auto ref = make_reference(s, env());
  const RunResult on = run_closed_loop(s, env(), ref, "nbc-stsm", {});
  const RunResult off = run_closed_loop(s, with_nbc({{"observer", false}}), ref, "nbc-stsm", {});
  std::printf("max deviation q1 / q2 (deg): observer on %.4f / %.3f, off %.4f / %.3f\n", on.axes[0].max_deviation_deg,
              on.axes[1].max_deviation_deg, off.axes[0].max_deviation_deg, off.axes[1].max_deviation_deg);
  EXPECT_LT(on.axes[1].max_deviation_deg, 5.0);
  EXPECT_GT(off.axes[1].max_deviation_deg, 50.0);
  EXPECT_TRUE(on.axes[1].settled_under_disturbance_s);
  EXPECT_FALSE(off.axes[1].settled_under_disturbance_s);
  EXPECT_EQ(env().controllers.gains.at("nbc-stsm").value("observer", true), true);  // shipped: on
}

TEST(RealClosedLoop, WithoutTheAltitudeCouplingIdcAndTidaPbcHaveTheSameAzimuthOffset) {
  // 5 N m on azimuth and only 0.1 N m on altitude (the altitude axis stays near the track): both
  // laws deviate d / K1 = 5 / 17.15 rad ~ 16.7 deg on azimuth. IDC's 30.7 deg in the paper's run
  // came from its altitude axis ending at -861 deg (sin q2 < 0), not from the law's structure.
  Scenario s = disturbance_scenario();
  s.plant.disturbances = {pulse(0, 10.0, 20.0, 5.0), pulse(1, 10.0, 20.0, 0.1)};
  const auto ref = make_reference(s, env());
  const RunResult tida = run_closed_loop(s, env(), ref, "tida-pbc", {});
  const RunResult idc = run_closed_loop(s, env(), ref, "idc", {});
  std::printf("azimuth max deviation: tida-pbc %.3f deg, idc %.3f deg\n", tida.axes[0].max_deviation_deg,
              idc.axes[0].max_deviation_deg);
  const double expected = 5.0 / 17.14922 / kDeg;
  EXPECT_NEAR(tida.axes[0].max_deviation_deg, expected, 0.02 * expected);
  EXPECT_NEAR(idc.axes[0].max_deviation_deg, tida.axes[0].max_deviation_deg, 0.01 * expected);
}

namespace {

// Regulation at a fixed reference (0, q2*) from q2* + 0.1 deg at rest, law `law` on the RK4
// plant; returns the altitude error e(t) = q2 - q2* sampled every step for T s.
std::vector<double> altitude_step(control::Controller& law, double q2_star, double T) {
  const model::MountModel m(env().telescope.params);
  control::Reference r;
  r.q = {0.0, q2_star};
  model::AxisState x{{0.0, q2_star + 0.1 * kDeg}, {0.0, 0.0}};
  law.activate(0, x, r, std::nullopt);
  const double h = 1e-3;
  std::vector<double> e;
  for (long k = 0; k < std::lround(T / h); ++k) {
    e.push_back(x.q[1] - q2_star);
    const Eigen::Vector2d u = law.update(k * h, x, r);
    x = model::unpack(
        model::rk4_step([&](double, const model::Vec4& st) { return m.lagrangian_rhs(st, u); }, k * h, model::pack(x), h));
  }
  return e;
}

}  // namespace

TEST(RealClosedLoop, TidaPbcKeepsThePlantsGravityGradientInItsAltitudeStiffness) {
  // u = u*(q*) - K e - R e': gravity is fed forward at q*, so the plant's gradient dg2/dq2 =
  // -g m2 lcm2 sin q2 (> 0: the centre of mass is below the axis) adds to K. At q2* = 55.6 deg
  // the stiffness is K2 + 0.375 = 0.696 N m/rad, not D22 w^2 = 0.321: w_n = 4.62 rad/s,
  // zeta = 0.68, and a 0.1 deg step overshoots 5.4 % instead of being critically damped.
  const model::MountModel m(env().telescope.params);
  control::TidaPbc law(m);
  law.configure(env().controllers.gains.at("tida-pbc"));
  const double q2 = 55.6 * kDeg;
  const auto& p = env().telescope.params;
  const double K_eff = law.K()(1, 1) - p.g * p.m2 * p.lcm2 * std::sin(q2);
  const double D22 = m.D({0.0, q2})(1, 1);
  const double zeta = law.R()(1, 1) / (2.0 * std::sqrt(K_eff * D22));
  const double overshoot = std::exp(-std::numbers::pi * zeta / std::sqrt(1 - zeta * zeta));
  const auto e = altitude_step(law, q2, 5.0);
  const double measured = -*std::min_element(e.begin(), e.end()) / e.front();
  std::printf("tida-pbc altitude: K_eff %.4f N m/rad, w_n %.3f rad/s, zeta %.3f; overshoot predicted %.2f %%, "
              "measured %.2f %%\n",
              K_eff, std::sqrt(K_eff / D22), zeta, 100 * overshoot, 100 * measured);
  EXPECT_NEAR(K_eff, 0.696, 0.002);
  EXPECT_NEAR(measured, overshoot, 0.005);
  EXPECT_GT(measured, 0.04);  // not critically damped
}

TEST(RealClosedLoop, NbcStsmOnItsSurfaceIsAFirstOrderLoopAtMinusK) {
  // On s = e' + k e = 0 the error decays as exp(-k t): one real pole at -k (3 /s shipped), not
  // the double pole at -pi of the other laws.
  const model::MountModel m(env().telescope.params);
  control::NbcStsm law(m);
  law.configure(env().controllers.gains.at("nbc-stsm"));
  const double k = law.gains().at("k_per_s")[1];
  const double q2 = 55.6 * kDeg;
  control::Reference r;
  r.q = {0.0, q2};
  const double e0 = 0.1 * kDeg;
  model::AxisState x{{0.0, q2 + e0}, {0.0, -k * e0}};  // on the surface
  law.activate(0, x, r, std::nullopt);
  const double h = 1e-3;
  for (long n = 0; n < 1000; ++n) {
    const Eigen::Vector2d u = law.update(n * h, x, r);
    x = model::unpack(
        model::rk4_step([&](double, const model::Vec4& st) { return m.lagrangian_rhs(st, u); }, n * h, model::pack(x), h));
  }
  const double ratio = (x.q[1] - q2) / e0;
  std::printf("nbc-stsm altitude after 1 s on the surface: e/e0 = %.5f, exp(-k) = %.5f\n", ratio, std::exp(-k));
  EXPECT_NEAR(ratio, std::exp(-k), 2e-3);
}

TEST(GainMargin, NbcStsmChattersWhenTheAltitudeInertiaIsOverEstimatedTwofold) {
  // The implicit step is dead-beat on s (s+ = 0 when the model is right). If the plant's altitude
  // link has a fraction c of the modelled inertia, the same v gives 1/c times the acceleration:
  // the loop gain on s is 1/c, and at c = 0.5 it reaches the dead-beat loop's margin of 2. Below,
  // a period-2 chatter grows. The other laws, with 1/c on a PD loop, are not near a margin.
  Scenario s = regulus(30);
  s.metrics.steady_from_s = 10.0;
  const auto ref = make_reference(s, env());
  std::map<std::string, double> rms;
  auto key = [](const std::string& law, double c) { return law + "@" + std::to_string(c); };
  for (const double c : {1.0, 0.5, 0.45, 0.4}) {
    s.plant.params_scale.I2 = c;
    for (const auto& law : control::controller_names()) {
      const RunResult r = run_closed_loop(s, env(), ref, law, {});
      rms[key(law, c)] = r.axes[1].rms_error_deg * 3600;
      std::printf("altitude inertia x %.2f  %-9s q2 RMS %.3e arcsec\n", c, law.c_str(), rms[key(law, c)]);
    }
  }
  EXPECT_LT(rms[key("nbc-stsm", 0.5)], 1.0);
  EXPECT_GT(rms[key("nbc-stsm", 0.45)], 1.0);
  EXPECT_GT(rms[key("nbc-stsm", 0.4)], 3.0);
  for (const char* law : {"tida-pbc", "idc"}) EXPECT_LT(rms[key(law, 0.4)], 0.1) << law;
}

TEST(Csv, ErrorsAreUnwrapped) {
  // An 18 N m altitude pulse beyond the 15 N m limit turns the light altitude axis over many
  // times; the CSV's err_q2_deg must be ref - q2, not wrapped to +-180 deg.
  Scenario s = regulus(12);
  s.plant.disturbances = {pulse(1, 5.0, 6.0, 18.0)};
  const auto ref = make_reference(s, env());
  const auto path = std::filesystem::temp_directory_path() / ("test_laws_csv_" + std::to_string(::getpid()) + ".csv");
  RunOptions o;
  o.csv_path = path;
  o.csv_every = 10;
  run_closed_loop(s, env(), ref, "idc", o);
  std::ifstream in(path);
  std::string line;
  std::getline(in, line);
  double max_err = 0;
  int rows = 0;
  while (std::getline(in, line)) {
    std::vector<std::string> f;
    std::stringstream ss(line);
    for (std::string x; std::getline(ss, x, ',');) f.push_back(x);
    ASSERT_EQ(f.size(), 10u);
    const double ref_alt = std::stod(f[3]), q2 = std::stod(f[5]), err2 = std::stod(f[7]);
    EXPECT_NEAR(err2, ref_alt - q2, 1e-6 * (1 + std::abs(err2)));
    max_err = std::max(max_err, std::abs(err2));
    ++rows;
  }
  std::filesystem::remove(path);
  EXPECT_EQ(rows, 1200);
  EXPECT_GT(max_err, 360.0);
}

TEST(BandwidthDesign, TidaPbcsRealLoopGetsTheDesignedDoublePoleAndTooLowABandwidthIsRefused) {
  // bandwidth_gains subtracts the gravity gradient from tIDA-PBC's K: the altitude step response
  // at the design altitude is then critically damped at w (no overshoot, 1 % at 6.638 / w).
  const model::MountModel m(env().telescope.params);
  const double q2 = 60.0 * kDeg, f = 3.0, w = 2 * std::numbers::pi * f;
  const Json g = control::bandwidth_gains(m, Eigen::Vector2d(f, f), q2);
  control::TidaPbc tida(m);
  tida.configure(g.at("tida-pbc"));
  const auto e = altitude_step(tida, q2, 2.0);
  const double undershoot = -*std::min_element(e.begin(), e.end()) / e.front();
  std::size_t k = e.size();
  while (k > 0 && std::abs(e[k - 1]) < 0.01 * e.front()) --k;
  std::printf("tida-pbc at %.0f Hz: overshoot %.2e, 1 %% at %.4f s (critically damped: %.4f s)\n", f, undershoot,
              k * 1e-3, 6.638 / w);
  EXPECT_LT(undershoot, 1e-3);
  EXPECT_NEAR(k * 1e-3, 6.638 / w, 0.01);
  EXPECT_DOUBLE_EQ(g["idc"]["omega_rad_s"][1].get<double>(), w);
  EXPECT_NEAR(g["nbc-stsm"]["k_per_s"][1].get<double>(), std::log(100.0) / 6.638 * w, 1e-12);
  try {
    (void)control::bandwidth_gains(m, Eigen::Vector2d(1.0, 0.5), q2);
    ADD_FAILURE() << "0.5 Hz accepted";
  } catch (const ConfigError& err) {
    EXPECT_NE(std::string(err.what()).find("q2"), std::string::npos) << err.what();
  }
}

TEST(BandwidthDesign, TheShippedDisturbanceScenarioKeepsEveryAxisOnItsSideOfTheZenith) {
  // regulus-disturbance-bandwidth.json: 5 Hz, starting on the track. No axis turns over, the
  // torque stays inside the limits, and the measured ranking is the one common/control/README.md
  // states: NBC-STSM (with its observer) deviates least; tIDA-PBC and IDC deviate alike on
  // altitude (8.9 deg, = d / (D22 w^2 - dg/dq)); on azimuth IDC less, through D^-1's coupling of the
  // simultaneous altitude torque.
  const Scenario s = Scenario::load(default_deploy_dir() / "scenarios" / "regulus-disturbance-bandwidth.json");
  ASSERT_TRUE(s.bandwidth_hz);
  const auto ref = make_reference(s, env());
  std::map<std::string, RunResult> r;
  for (const auto& law : control::controller_names()) {
    double q2_max = -1e9, q2_min = 1e9;
    class Range final : public StepObserver {
     public:
      double& lo;
      double& hi;
      Range(double& l, double& h) : lo(l), hi(h) {}
      void step(long, double, const model::AxisState&, const control::Reference&, const Eigen::Vector2d&,
                const ClosedLoop& loop) override {
        lo = std::min(lo, loop.plant().true_state().q[1]);
        hi = std::max(hi, loop.plant().true_state().q[1]);
      }
      void end(long, double, const model::AxisState&, const ClosedLoop&) override {}
    } range(q2_min, q2_max);
    RunOptions o;
    o.observer = &range;
    r[law] = run_closed_loop(s, env(), ref, law, o);
    std::printf("%-9s q2 in [%.2f, %.2f] deg, max deviation %.4f / %.3f deg, max torque %.2f / %.2f N m\n", law.c_str(),
                q2_min / kDeg, q2_max / kDeg, r[law].axes[0].max_deviation_deg, r[law].axes[1].max_deviation_deg,
                r[law].axes[0].max_abs_torque_nm, r[law].axes[1].max_abs_torque_nm);
    EXPECT_GT(q2_min, 0.0) << law;
    EXPECT_LT(q2_max, 90.0 * kDeg) << law;
    EXPECT_LT(r[law].axes[0].max_abs_torque_nm, env().telescope.limits.u_max[0]) << law;
    EXPECT_LT(r[law].axes[1].max_abs_torque_nm, env().telescope.limits.u_max[1]) << law;
    EXPECT_TRUE(r[law].axes[1].recovery_time_s) << law;
  }
  EXPECT_LT(r["nbc-stsm"].axes[1].max_deviation_deg, r["idc"].axes[1].max_deviation_deg / 3);
  EXPECT_NEAR(r["tida-pbc"].axes[1].max_deviation_deg, r["idc"].axes[1].max_deviation_deg, 0.05);
  EXPECT_LT(r["idc"].axes[0].max_deviation_deg, r["tida-pbc"].axes[0].max_deviation_deg / 2);
}
