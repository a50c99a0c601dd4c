// The soft limits (motion/limits.hpp) and the stopping distance of a planned stop (motion/profile.hpp).
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <random>

#include "motion/limits.hpp"
#include "motion/profile.hpp"

using namespace lmt;

namespace {
constexpr double kRad = std::numbers::pi / 180.0;

model::AxisState state(double q1_deg, double q2_deg, double v1_deg_s = 0, double v2_deg_s = 0) {
  model::AxisState x;
  x.q = {q1_deg * kRad, q2_deg * kRad};
  x.qd = {v1_deg_s * kRad, v2_deg_s * kRad};
  return x;
}
}  // namespace

TEST(SoftLimits, InsideAtRestOrMovingWithRoomToStopIsSafe) {
  const motion::SoftLimits l(model::MountLimits{});  // az [-270, 270], alt [0, 90], a_max 2 deg/s^2
  EXPECT_FALSE(l.violation(state(0, 45)));
  EXPECT_FALSE(l.violation(state(-270, 0)));
  EXPECT_FALSE(l.violation(state(270, 90)));
  // 5 deg/s needs 25 / 4 = 6.25 deg to stop at 2 deg/s^2.
  EXPECT_FALSE(l.violation(state(0, 83.7, 0, 5)));
  EXPECT_FALSE(l.violation(state(263.7, 45, 5, 0)));
  EXPECT_FALSE(l.violation(state(-263.7, 45, -5, 0)));
}

TEST(SoftLimits, MovingOutwardsWithoutRoomToStopTripsAndSaysWhy) {
  const motion::SoftLimits l(model::MountLimits{});
  const auto v = l.violation(state(0, 84, 0, 5));
  ASSERT_TRUE(v);
  EXPECT_NE(v->find("altitude axis at 84.0000 deg"), std::string::npos) << *v;
  EXPECT_NE(v->find("would stop at 90.2500 deg"), std::string::npos) << *v;
  const auto w = l.violation(state(-265, 45, -5, 0));
  ASSERT_TRUE(w);
  EXPECT_NE(w->find("azimuth axis"), std::string::npos) << *w;
  EXPECT_NE(w->find("-270.0000"), std::string::npos) << *w;
  // Moving inwards at the same speed is safe.
  EXPECT_FALSE(l.violation(state(0, 84, 0, -5)));
}

TEST(SoftLimits, BeyondALimitOnlyMotionOutwardsTrips) {
  const motion::SoftLimits l(model::MountLimits{});
  EXPECT_FALSE(l.violation(state(0, 90.04, 0, 0.1)));  // inside the 0.05 deg overtravel, stops at 90.0425: no
  EXPECT_TRUE(l.violation(state(0, 90.04, 0, 1)));     // stops at 90.29: yes
  EXPECT_TRUE(l.violation(state(0, 90.2, 0, 0.1)));   // beyond, outwards
  EXPECT_FALSE(l.violation(state(0, 90.2, 0, 0)));    // beyond, at rest: may hold
  EXPECT_FALSE(l.violation(state(0, 90.2, 0, -1)));   // beyond, driving back inside
  EXPECT_FALSE(l.violation(state(0, -3, 0, 1)));
  EXPECT_TRUE(l.violation(state(0, -3, 0, -0.01)));
}

TEST(SoftLimits, TheStoppingPointPropertyHoldsOverRandomStates) {
  // A state is safe exactly when, moving outwards, its stop at a_max lies inside (+ overtravel).
  const motion::SoftLimits l(model::MountLimits{});
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> q1(-270, 270), q2(0, 90), v(-5, 5);
  const double tol = motion::SoftLimits::kOvertravel_deg;
  for (int n = 0; n < 20000; ++n) {
    const auto x = state(q1(rng), q2(rng), v(rng), v(rng));
    bool expect_trip = false;
    for (int i = 0; i < 2; ++i) {
      const double stop = l.stopping_point(i, x.q[i], x.qd[i]) / kRad;
      const double lo = l.lo()[i] / kRad - tol, hi = l.hi()[i] / kRad + tol;
      expect_trip = expect_trip || (stop > hi && x.qd[i] > motion::SoftLimits::kCreep_rad_s) ||
                    (stop < lo && x.qd[i] < -motion::SoftLimits::kCreep_rad_s);
    }
    ASSERT_EQ(l.violation(x).has_value(), expect_trip) << x.q.transpose() / kRad << " " << x.qd.transpose() / kRad;
  }
}

TEST(SoftLimits, EveryAzimuthHasTheNearestTurnInsideTheWrap) {
  const motion::SoftLimits l(model::MountLimits{});
  EXPECT_NEAR(l.azimuth_axis_angle(300 * kRad, 0) / kRad, -60, 1e-9);
  EXPECT_NEAR(l.azimuth_axis_angle(100 * kRad, 0) / kRad, 100, 1e-9);
  EXPECT_NEAR(l.azimuth_axis_angle(200 * kRad, -100 * kRad) / kRad, -160, 1e-9);
  EXPECT_NEAR(l.azimuth_axis_angle(200 * kRad, 150 * kRad) / kRad, 200, 1e-9);
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> az(0, 360), q(-270, 270);
  for (int n = 0; n < 10000; ++n) {
    const double a = az(rng) * kRad, q1 = q(rng) * kRad;
    const double c = l.azimuth_axis_angle(a, q1);
    ASSERT_TRUE(c >= l.lo()[0] && c <= l.hi()[0]);
    ASSERT_NEAR(std::remainder(c - a, 2 * std::numbers::pi), 0, 1e-9);
    for (double k : {-2.0, -1.0, 1.0, 2.0}) {  // no other turn inside is nearer
      const double o = c + k * 2 * std::numbers::pi;
      if (o >= l.lo()[0] && o <= l.hi()[0]) {
        ASSERT_GE(std::abs(o - q1), std::abs(c - q1) - 1e-12);
      }
    }
  }
}

TEST(SoftLimits, OutsideNamesTheAxisAndItsRange) {
  const motion::SoftLimits l(model::MountLimits{});
  EXPECT_FALSE(l.outside({0, 0}));
  const auto o = l.outside({0, -0.01});
  ASSERT_TRUE(o);
  EXPECT_NE(o->find("altitude axis"), std::string::npos);
  EXPECT_NE(o->find("[0.0000, 90.0000]"), std::string::npos) << *o;
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> q1(-300, 300), q2(-10, 100);
  for (int n = 0; n < 10000; ++n) {  // contains() is outside() without the message
    const Eigen::Vector2d q(q1(rng) * kRad, q2(rng) * kRad);
    ASSERT_EQ(l.contains(q), !l.outside(q).has_value()) << q.transpose() / kRad;
  }
  EXPECT_EQ(l.end_stop_hi()[1] / kRad, 91.0);
  EXPECT_EQ(l.end_stop_lo()[0] / kRad, -271.0);
}

TEST(StoppingDistance, MatchesTheIntegratedJerkLimitedDeceleration) {
  // Integrate the deceleration (jerk -j to the plateau -a, hold, jerk +j back to 0) finely and
  // compare with the closed form, in both regimes (triangle and trapezoid of acceleration).
  const double a = 2 * kRad, j = 8 * kRad;
  for (double v0_deg : {0.01, 0.2, 0.5, 1.0, 3.0, 5.0, -2.0}) {
    const double v0 = v0_deg * kRad, sgn = v0 > 0 ? 1 : -1;
    double v = std::abs(v0), acc = 0, x = 0;
    const double dt = 1e-6;
    const double a_peak = std::min(a, std::sqrt(v * j));
    // Phase 1: ramp to -a_peak; phase 2: hold until the remaining velocity is a_peak^2/(2j); phase 3: ramp back.
    while (acc > -a_peak + 1e-15 && v > 0) {
      acc = std::max(acc - j * dt, -a_peak);
      v += acc * dt;
      x += v * dt;
    }
    while (v > a_peak * a_peak / (2 * j)) {
      v += acc * dt;
      x += v * dt;
    }
    while (acc < 0 && v > 0) {
      acc = std::min(acc + j * dt, 0.0);
      v = std::max(v + acc * dt, 0.0);
      x += v * dt;
    }
    EXPECT_NEAR(motion::stopping_distance(v0, {5 * kRad, a, j}), sgn * x, 1e-5 * std::abs(x) + 1e-9) << v0_deg;
  }
}
