// Closed-loop slews: the nominal plant (RK4, 1 ms, no disturbances) under each law of the
// controller bank follows a jerk-limited JoinPlan; measured is the time from the slew's start
// until the pointing error to the final target stays below 1 arcsec for good.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <numbers>
#include <string>

#include "control/bank.hpp"
#include "model/params.hpp"
#include "motion/profile.hpp"
#include "plant/plant.hpp"

namespace {

using lmt::default_deploy_dir;
using lmt::motion::JoinPlan;

constexpr double kRad = std::numbers::pi / 180.0;
constexpr double kArcsec = kRad / 3600.0;

struct SlewRun {
  double planned_s = 0;  ///< the plan's duration
  double settle_s = 0;   ///< from the slew's start until |error| < 1 arcsec on both axes for good
  double max_lag_arcsec = 0;  ///< largest |q - q_ref| during the run
  Eigen::Vector2d max_u = Eigen::Vector2d::Zero();
};

const lmt::model::TelescopeConfig& telescope() {
  static const auto c = lmt::model::TelescopeConfig::load(default_deploy_dir() / "config" / "telescope.json");
  return c;
}

// Holds the mount at rest on q0 for 1 s (the law's start-up), then slews to q1 with the limits of
// telescope.json, and runs 5 s past the plan's end.
SlewRun run_slew(const std::string& law, const Eigen::Vector2d& q0, const Eigen::Vector2d& q1) {
  const auto& tel = telescope();
  auto cfg = lmt::control::ControllersConfig::load(default_deploy_dir() / "config" / "controllers.json");
  cfg.initial = law;
  const lmt::model::MountModel model(tel.params);
  lmt::control::ControllerBank bank(model, cfg, tel.limits.u_max);
  lmt::plant::MountPlant plant(tel.params, lmt::plant::PlantConfig{}, lmt::model::AxisState{q0, Eigen::Vector2d::Zero()});
  const double t_slew = 1.0;
  const JoinPlan plan =
      JoinPlan::to_fixed(t_slew, q0, Eigen::Vector2d::Zero(), q1, lmt::motion::axis_limits(tel.limits));
  SlewRun run;
  run.planned_s = plan.duration_s();
  double last_out = t_slew;  // the last instant with the error at or above 1 arcsec
  while (plant.t() < plan.end_s() + 5.0) {
    const double t = plant.t();
    const auto x = plant.measure();
    const auto r = plan.at(t);
    const Eigen::Vector2d u = bank.update(t, x, {r.q, r.qd, r.qdd});
    run.max_u = run.max_u.cwiseMax(u.cwiseAbs());
    if (t >= t_slew) run.max_lag_arcsec = std::max(run.max_lag_arcsec, (x.q - r.q).cwiseAbs().maxCoeff() / kArcsec);
    plant.step(u);
    if (t >= t_slew && (plant.true_state().q - q1).cwiseAbs().maxCoeff() >= kArcsec) last_out = plant.t();
  }
  EXPECT_LT(last_out, plan.end_s() + 4.0) << law << ": still off target near the run's end";
  run.settle_s = last_out - t_slew;
  return run;
}

class SlewClosedLoop : public ::testing::TestWithParam<std::string> {};

TEST_P(SlewClosedLoop, ThreePointFiveDegreesSettleWithinFourSeconds) {
  const std::string law = GetParam();
  struct Move {
    const char* name;
    Eigen::Vector2d q0, q1;
  };
  for (const Move& m : {Move{"azimuth 10 -> 13.5 deg at altitude 45", {10 * kRad, 45 * kRad}, {13.5 * kRad, 45 * kRad}},
                        Move{"altitude 45 -> 48.5 deg at azimuth 10", {10 * kRad, 45 * kRad}, {10 * kRad, 48.5 * kRad}}}) {
    const SlewRun r = run_slew(law, m.q0, m.q1);
    std::printf("%-8s %s: planned %.4f s, settled (< 1 arcsec for good) after %.4f s, max lag %.3g arcsec, "
                "max |u| (%.3g, %.3g) N m\n",
                law.c_str(), m.name, r.planned_s, r.settle_s, r.max_lag_arcsec, r.max_u[0], r.max_u[1]);
    RecordProperty(std::string(m.name[0] == 'a' && m.name[1] == 'z' ? "azimuth" : "altitude") + "_settle_s",
                   std::to_string(r.settle_s));
    EXPECT_LT(r.settle_s, 4.0) << law << " " << m.name;  // the Rubin mount's requirement for 3.5 deg
  }
}

TEST_P(SlewClosedLoop, HundredEightyDegreesTakeTheClosedFormAndSettleRightAfter) {
  const std::string law = GetParam();
  const auto& lim = telescope().limits;
  const double v = lim.v_max_deg_s[0], a = lim.a_max_deg_s2[0], j = lim.j_max_deg_s3[0];
  const SlewRun r = run_slew(law, {-90 * kRad, 45 * kRad}, {90 * kRad, 45 * kRad});
  const double closed_form = 180.0 / v + v / a + a / j;
  std::printf("%-8s azimuth -90 -> 90 deg: planned %.9f s (h/v + v/a + a/j = %.9f s), settled after %.4f s "
              "(%.4f s after the plan's end), max lag %.3g arcsec\n",
              law.c_str(), r.planned_s, closed_form, r.settle_s, r.settle_s - r.planned_s, r.max_lag_arcsec);
  RecordProperty("planned_180_s", std::to_string(r.planned_s));
  RecordProperty("settle_180_s", std::to_string(r.settle_s));
  EXPECT_NEAR(r.planned_s, closed_form, 1e-9);
  EXPECT_LT(r.settle_s, r.planned_s + 0.5) << law;
}

INSTANTIATE_TEST_SUITE_P(EachLaw, SlewClosedLoop, ::testing::Values("tida-pbc", "idc", "nbc-stsm"),
                         [](const auto& info) {
                           std::string n = info.param;
                           for (char& c : n)
                             if (c == '-') c = '_';
                           return n;
                         });

}  // namespace
