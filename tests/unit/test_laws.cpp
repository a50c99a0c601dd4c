// The laws on a real mount (issue 12): torque saturation, the real closed loop of each law, the
// perturbation observer switched off, the implicit law's margin against an over-estimated
// inertia, unwrapped CSV errors. Closed loops through the batch simulator's public API.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <numbers>
#include <sstream>

#include "control/nbc_stsm.hpp"
#include "sim/simulation.hpp"

using namespace lmt;
using namespace lmt::sim;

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
