// Safe pointing (common/astro): the zenith keyhole of a sidereal track and the cable-wrap choice.
// The keyhole is checked against spherical astronomy (the azimuth rate at transit is
// omega cos(dec) / sin(z_min)), its edges against the need itself just inside and outside, its
// symmetry about the culmination; the wrap choice against a brute-force search.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <functional>
#include <random>

#include <erfa.h>
#include <erfam.h>

#include <Eigen/LU>

#include "astro/keyhole.hpp"
#include "astro/observer.hpp"
#include "astro/wrap.hpp"
#include "tests/unit/sky.hpp"

namespace {

using namespace lmt;
using namespace lmt::astro;

constexpr double kDeg = ERFA_DD2R;
constexpr double kOmega = ERFA_D2PI * 1.00273781191135448 / 86400.0;  // sidereal rate, rad/s

const Site& site() {
  static const Site s;  // the seed's site, no refraction
  return s;
}
TimeNs transit_time() { return parse_utc_iso8601("2024-03-20T06:00:00Z"); }
double secs(TimeNs a, TimeNs b) { return static_cast<double>(a - b) * 1e-9; }

/// The bounds of the shipped telescope.json: 0.5 x (5 deg/s, 2 deg/s^2, 8 deg/s^3) per axis.
TrackBounds shipped_bounds() {
  return TrackBounds::from_limits_deg({5.0, 5.0}, {2.0, 2.0}, {8.0, 8.0}, 0.5);
}

using lmt::testing::Observe;
Star star_on_meridian(const Observe& observe, TimeNs T, double zd_north_deg) {
  return lmt::testing::star_on_meridian(observe, site(), T, zd_north_deg);
}
Observe erfa_observe() {
  auto obs = std::make_shared<ErfaObserver>(site());
  return [obs](const Star& s, TimeNs t) { return obs->observe(s, t); };
}
Observe eq83_observe() {
  return [](const Star& s, TimeNs t) { return eq83_place(s, site(), t); };
}

PlaceFunction place_of(const Observe& observe, const Star& s) {
  return [observe, s](TimeNs t) { return observe(s, t); };
}

struct Pass {
  PlaceFunction place;
  Star star;
  TimeNs start;
  double duration_s;
};
/// A 3600 s track centred on the meridian transit at transit_time().
Pass pass(const Observe& observe, double zd_north_deg) {
  const Star s = star_on_meridian(observe, transit_time(), zd_north_deg);
  return {place_of(observe, s), s, transit_time() - 1800 * kNsPerSecond, 3600.0};
}

// ---- keyhole -------------------------------------------------------------------------------

class KeyholeModels : public ::testing::TestWithParam<const char*> {
 protected:
  Observe observe() const { return std::string(GetParam()) == "erfa" ? erfa_observe() : eq83_observe(); }
};

TEST_P(KeyholeModels, FoundForACulminationTwoHundredthsOfADegreeFromTheZenithWithEdgesWhereTheNeedMeetsTheBound) {
  const Pass p = pass(observe(), 0.02);
  const TrackBounds b = shipped_bounds();
  const auto culm = find_culminations(p.place, p.start, p.duration_s);
  ASSERT_EQ(culm.size(), 1u);
  std::printf("[%s] dec %.6f deg (latitude %.6f): culminates %.5f deg from the zenith at %s (%.3f s from the wanted transit)\n",
              GetParam(), p.star.dec_rad / kDeg, site().latitude_deg, culm[0].zenith_distance_rad / kDeg,
              format_utc_iso8601(culm[0].t, 3).c_str(), secs(culm[0].t, transit_time()));
  EXPECT_NEAR(culm[0].zenith_distance_rad / kDeg, 0.02, 2e-4);
  EXPECT_LT(std::abs(secs(culm[0].t, transit_time())), 0.5);

  // The azimuth rate at the culmination: omega cos(dec) / sin(z_min) (the triangle PZX at transit).
  const TrackNeed at_c = track_need(p.place, culm[0].t, b, 0.01);
  const double predicted = kOmega * std::cos(p.star.dec_rad) / std::sin(culm[0].zenith_distance_rad);
  std::printf("[%s] azimuth rate at the culmination %.5f deg/s, omega cos(dec)/sin(z) %.5f deg/s, bound %.2f deg/s\n",
              GetParam(), std::abs(at_c.v[0]) / kDeg, predicted / kDeg, b.v[0] / kDeg);
  EXPECT_NEAR(std::abs(at_c.v[0]), predicted, 0.01 * predicted);

  const auto w = find_keyholes(p.place, p.start, p.duration_s, b);
  ASSERT_FALSE(w.empty());
  for (const auto& k : w)
    std::printf("[%s] keyhole %s .. %s (%.3f s), peak %.2f x the %s bound of axis %d, culmination %s\n", GetParam(),
                format_utc_iso8601(k.enter, 3).c_str(), format_utc_iso8601(k.leave, 3).c_str(), secs(k.leave, k.enter),
                k.peak_ratio, need_order_name(k.order), k.axis + 1, format_utc_iso8601(k.culmination, 3).c_str());
  // The velocity window contains the culmination (and the acceleration pieces lie inside it for
  // these bounds): one window, symmetric about the culmination.
  ASSERT_EQ(w.size(), 1u);
  const auto& k = w[0];
  EXPECT_LT(k.enter, culm[0].t);
  EXPECT_GT(k.leave, culm[0].t);
  EXPECT_EQ(k.culmination, culm[0].t);
  EXPECT_EQ(k.axis, 0);
  const double asym = secs(k.leave, culm[0].t) - secs(culm[0].t, k.enter);
  std::printf("[%s] half-widths %.3f s before, %.3f s after: asymmetry %.4f s\n", GetParam(), secs(culm[0].t, k.enter),
              secs(k.leave, culm[0].t), asym);
  EXPECT_LT(std::abs(asym), 0.05);
  // Straight-line model A = atan(s t / d): |dA/dt| = v_b at |s t| = d sqrt(v_peak / v_b - 1).
  const double s = kOmega * std::cos(p.star.dec_rad), d = culm[0].zenith_distance_rad;
  const double half_model = d / s * std::sqrt(predicted / b.v[0] - 1.0);
  std::printf("[%s] half-width %.3f s; straight-line model %.3f s\n", GetParam(), 0.5 * secs(k.leave, k.enter), half_model);
  EXPECT_NEAR(0.5 * secs(k.leave, k.enter), half_model, 0.02 * half_model);

  // At the edges the need equals the bound: just outside under it, just inside over it.
  for (const auto& [edge, out_sign] : {std::pair{k.enter, -1}, std::pair{k.leave, +1}}) {
    const TimeNs outside = edge + out_sign * 50'000'000, inside = edge - out_sign * 50'000'000;
    const TrackNeed no = track_need(p.place, outside, b), yes = track_need(p.place, inside, b);
    const TrackNeed there = track_need(p.place, edge, b);
    std::printf("[%s] edge %s: ratio %.4f 0.05 s outside, %.4f at it, %.4f 0.05 s inside (|dA/dt| %.4f deg/s)\n",
                GetParam(), format_utc_iso8601(edge, 3).c_str(), no.ratio, there.ratio, yes.ratio,
                std::abs(there.v[0]) / kDeg);
    EXPECT_LT(no.ratio, 1.0);
    EXPECT_GT(yes.ratio, 1.0);
    EXPECT_NEAR(there.ratio, 1.0, 2e-3);
  }
}

TEST_P(KeyholeModels, NoneForACulminationFiveDegreesFromTheZenith) {
  for (double zd : {5.0, -5.0}) {
    const Pass p = pass(observe(), zd);
    const auto culm = find_culminations(p.place, p.start, p.duration_s);
    ASSERT_EQ(culm.size(), 1u);
    const TrackNeed n = track_need(p.place, culm[0].t, shipped_bounds());
    std::printf("[%s] %.5f deg from the zenith: peak azimuth rate %.4f deg/s (%.3f of the bound)\n", GetParam(),
                culm[0].zenith_distance_rad / kDeg, std::abs(n.v[0]) / kDeg, n.ratio);
    EXPECT_LT(n.ratio, 1.0);
    EXPECT_TRUE(find_keyholes(p.place, p.start, p.duration_s, shipped_bounds()).empty());
  }
}

INSTANTIATE_TEST_SUITE_P(Places, KeyholeModels, ::testing::Values("erfa", "eq83"));

TEST(Keyhole, AVeryClosePassIsSeenThoughItsSpikeLastsMilliseconds) {
  // 0.0005 deg: tau = d / s = 0.13 s; the velocity window shrinks (sqrt(d)) while the
  // acceleration and jerk windows are wider (d^(1/3), d^(1/4)): a coarse grid would miss them all.
  const Pass p = pass(eq83_observe(), 0.0005);
  const auto w = find_keyholes(p.place, p.start, p.duration_s, shipped_bounds());
  ASSERT_FALSE(w.empty());
  double total = 0;
  for (const auto& k : w) {
    total += secs(k.leave, k.enter);
    std::printf("0.0005 deg pass: keyhole %.3f s .. %.3f s around the transit, peak %.3g x (%s)\n",
                secs(k.enter, transit_time()), secs(k.leave, transit_time()), k.peak_ratio, need_order_name(k.order));
    EXPECT_LT(track_need(p.place, k.enter - 20'000'000, shipped_bounds(), 0.005).ratio, 1.0);
    EXPECT_LT(track_need(p.place, k.leave + 20'000'000, shipped_bounds(), 0.005).ratio, 1.0);
  }
  EXPECT_LE(w.front().enter, transit_time());
  EXPECT_GE(w.back().leave, transit_time());
  EXPECT_GT(total, 0.1);
}

TEST(Keyhole, ATrackStartingOrEndingInsideIsClippedToTheInterval) {
  const Pass p = pass(eq83_observe(), 0.02);
  const auto from_culm = find_keyholes(p.place, transit_time(), 600, shipped_bounds());
  ASSERT_EQ(from_culm.size(), 1u);
  EXPECT_EQ(from_culm[0].enter, transit_time());
  EXPECT_GT(from_culm[0].leave, transit_time());
  const auto to_culm = find_keyholes(p.place, transit_time() - 600 * kNsPerSecond, 600, shipped_bounds());
  ASSERT_EQ(to_culm.size(), 1u);
  EXPECT_EQ(to_culm[0].leave, transit_time());
  const auto before = find_keyholes(p.place, transit_time() - 600 * kNsPerSecond, 500, shipped_bounds());
  EXPECT_TRUE(before.empty());
}

TEST(Keyhole, BadInputsAreRejected) {
  const Pass p = pass(eq83_observe(), 1.0);
  const TrackBounds b = shipped_bounds();
  EXPECT_THROW(find_keyholes(PlaceFunction{}, p.start, 10, b), std::invalid_argument);
  EXPECT_THROW(find_keyholes(p.place, p.start, -1, b), std::invalid_argument);
  EXPECT_THROW(find_keyholes(p.place, p.start, NAN, b), std::invalid_argument);
  EXPECT_THROW(find_keyholes(p.place, p.start, INFINITY, b), std::invalid_argument);
  TrackBounds zero = b;
  zero.a[0] = 0;
  EXPECT_THROW(find_keyholes(p.place, p.start, 10, zero), std::invalid_argument);
  TrackBounds nan = b;
  nan.j[1] = NAN;
  EXPECT_THROW(find_keyholes(p.place, p.start, 10, nan), std::invalid_argument);
  EXPECT_THROW(track_need(p.place, p.start, b, 0.0), std::invalid_argument);
  EXPECT_THROW(track_need(p.place, p.start, b, NAN), std::invalid_argument);
  EXPECT_THROW(TrackBounds::from_limits_deg({5, 5}, {2, 2}, {8, 8}, 0.0), std::invalid_argument);
  EXPECT_THROW(TrackBounds::from_limits_deg({5, 5}, {2, 2}, {8, 8}, 1.5), std::invalid_argument);
  EXPECT_THROW(TrackBounds::from_limits_deg({5, -5}, {2, 2}, {8, 8}, 0.5), std::invalid_argument);
  EXPECT_THROW(find_culminations(p.place, p.start, -5), std::invalid_argument);
  EXPECT_NO_THROW(find_keyholes(p.place, p.start, 0, b));
}

// ---- cable wrap ----------------------------------------------------------------------------

std::vector<double> linear_path(double from_deg, double to_deg, std::size_t n) {
  std::vector<double> az(n);
  for (std::size_t i = 0; i < n; ++i)
    az[i] = (from_deg + (to_deg - from_deg) * static_cast<double>(i) / static_cast<double>(n - 1)) * kDeg;
  return az;
}

TEST(Wrap, TheTurnThatStaysInsideLongestIsChosenEvenWhenItIsFarther) {
  // 150 -> 260 deg over 3600 s, range [-300, 200]: as 150 it leaves at 200 (after 50/110 of the
  // track); as -210 it stays inside the whole time.
  const auto az = linear_path(150, 260, 3601);
  const WrapChoice c = choose_wrap(az, 1.0, 0.0, -300 * kDeg, 200 * kDeg);
  ASSERT_EQ(c.options.size(), 2u);
  ASSERT_NE(c.best(), nullptr);
  EXPECT_EQ(c.best()->turn, -1);
  EXPECT_TRUE(c.best()->whole);
  EXPECT_DOUBLE_EQ(c.best()->inside_s, 3600.0);
  EXPECT_NEAR(c.best()->axis_start_rad / kDeg, -210.0, 1e-9);
  const WrapOption& other = c.options[1];
  EXPECT_EQ(other.turn, 0);
  EXPECT_FALSE(other.whole);
  EXPECT_NEAR(other.inside_s, 3600.0 * 50.0 / 110.0, 1e-6);
  std::printf("wrap: chosen axis start %.1f deg (inside %.0f s); the other %.1f deg leaves after %.2f s\n",
              c.best()->axis_start_rad / kDeg, c.best()->inside_s, other.axis_start_rad / kDeg, other.inside_s);
}

TEST(Wrap, TiesGoToTheTurnNearestTheCurrentAxisAngle) {
  const auto az = linear_path(100, 120, 601);
  for (const auto& [q1_deg, want] : {std::pair{0.0, 0}, std::pair{-200.0, -1}, std::pair{-79.0, 0}, std::pair{-81.0, -1}}) {
    const WrapChoice c = choose_wrap(az, 1.0, q1_deg * kDeg, -270 * kDeg, 270 * kDeg);
    ASSERT_EQ(c.options.size(), 2u);
    EXPECT_TRUE(c.options[0].whole && c.options[1].whole);
    EXPECT_EQ(c.best()->turn, want) << "q1 " << q1_deg;
  }
}

TEST(Wrap, NoTurnInsideAndOneSample) {
  const WrapChoice none = choose_wrap(linear_path(100, 110, 11), 1.0, 0, -50 * kDeg, 50 * kDeg);
  EXPECT_TRUE(none.options.empty());
  EXPECT_EQ(none.best(), nullptr);
  const WrapChoice one = choose_wrap({1.0}, 1.0, 0, -kDeg * 270, kDeg * 270);
  ASSERT_NE(one.best(), nullptr);
  EXPECT_TRUE(one.best()->whole);
  EXPECT_EQ(one.duration_s, 0.0);
}

TEST(Wrap, MatchesABruteForceSearchOverRandomPaths) {
  std::mt19937_64 rng(20240320);
  std::uniform_real_distribution<double> U(0, 1);
  int tested = 0, far_chosen = 0;
  for (int trial = 0; trial < 3000; ++trial) {
    const std::size_t n = 2 + static_cast<std::size_t>(U(rng) * 60);
    const double period = 0.5 + 2 * U(rng);
    std::vector<double> az(n);
    az[0] = U(rng) * 360 * kDeg;
    const double drift = (U(rng) - 0.5) * 20 * kDeg;
    for (std::size_t i = 1; i < n; ++i) az[i] = az[i - 1] + drift + (U(rng) - 0.5) * 40 * kDeg;
    const double lo = (-540 + 440 * U(rng)) * kDeg, hi = std::min(540 * kDeg, lo + (50 + 750 * U(rng)) * kDeg);
    const double q1 = lo + (hi - lo) * U(rng);
    const WrapChoice c = choose_wrap(az, period, q1, lo, hi);
    // Brute force: every turn in -4..4, the path cut into 200 pieces per step.
    double best_inside = -1;
    std::vector<std::pair<double, double>> found;  // (inside, slew)
    for (int k = -4; k <= 4; ++k) {
      const double off = 2 * ERFA_DPI * k;
      if (az[0] + off < lo || az[0] + off > hi) continue;
      double inside = static_cast<double>(n - 1) * period;
      for (std::size_t i = 1; i < n && inside == static_cast<double>(n - 1) * period; ++i)
        for (int m = 1; m <= 200; ++m) {
          const double f = m / 200.0, x = az[i - 1] + off + f * (az[i] - az[i - 1]);
          if (x < lo || x > hi) {
            inside = (static_cast<double>(i - 1) + f) * period;
            break;
          }
        }
      found.push_back({inside, std::abs(az[0] + off - q1)});
      best_inside = std::max(best_inside, inside);
    }
    ASSERT_EQ(found.size(), c.options.size()) << "trial " << trial;
    if (found.empty()) {
      EXPECT_EQ(c.best(), nullptr);
      continue;
    }
    ++tested;
    const double tol = period / 200.0 + 1e-9;
    ASSERT_NE(c.best(), nullptr);
    EXPECT_NEAR(c.best()->inside_s, best_inside, tol) << "trial " << trial;
    double nearest = INFINITY;
    for (const auto& [inside, slew] : found)
      if (inside >= c.best()->inside_s - 1e-9) nearest = std::min(nearest, slew);
    EXPECT_DOUBLE_EQ(c.best()->slew_rad, nearest) << "trial " << trial;
    for (const auto& o : c.options)
      if (o.slew_rad < c.best()->slew_rad) ++far_chosen;
  }
  std::printf("wrap: %d random paths with a turn inside; %d times a nearer turn lost to a longer stay\n", tested,
              far_chosen);
  EXPECT_GT(tested, 1500);
  EXPECT_GT(far_chosen, 50);
}

TEST(Wrap, BadInputsAreRejected) {
  const auto az = linear_path(10, 20, 11);
  EXPECT_THROW(choose_wrap({}, 1.0, 0, -1, 1), std::invalid_argument);
  EXPECT_THROW(choose_wrap(az, 0.0, 0, -1, 1), std::invalid_argument);
  EXPECT_THROW(choose_wrap(az, NAN, 0, -1, 1), std::invalid_argument);
  EXPECT_THROW(choose_wrap(az, 1.0, NAN, -1, 1), std::invalid_argument);
  EXPECT_THROW(choose_wrap(az, 1.0, 0, 1, -1), std::invalid_argument);
  EXPECT_THROW(choose_wrap(az, 1.0, 0, 1, 1), std::invalid_argument);
  EXPECT_THROW(choose_wrap({0.0, NAN}, 1.0, 0, -1, 1), std::invalid_argument);
  EXPECT_THROW(choose_wrap({0.0, 100 * kDeg}, 1.0, 0, -5, 5), std::invalid_argument);  // too coarse
  EXPECT_THROW(choose_wrap({0.0, 2 * ERFA_DPI}, 1.0, 0, -5, 5), std::invalid_argument);  // not unwrapped
}

}  // namespace
