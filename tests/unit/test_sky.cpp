// common/astro/sky.hpp: the sky readout's computation. The observed place of a star read back to
// its ICRS and apparent places; the hour angle, sidereal time and parallactic angle against
// independent relations (eraGst06a; the spherical triangle's sine rule); the airmass against
// sec z; the axis angles through a pointing model's inverse; SkyReadout's codec.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <random>

#include <erfa.h>

#include "astro/sky.hpp"
#include "bus/codec.hpp"
#include "util/config.hpp"

using namespace lmt;
using namespace lmt::astro;

namespace {

constexpr double kPi = std::numbers::pi;
constexpr double kDeg = kPi / 180;
const TimeNs kNight = parse_utc_iso8601("2026-12-24T05:00:00Z");

Site refracting() {
  Site s = Site::load(default_deploy_dir() / "config" / "site.json");
  s.refraction = true;
  return s;
}

double sep_arcsec(const RaDec& a, const RaDec& b) {
  return std::acos(std::clamp(std::sin(a.dec_rad) * std::sin(b.dec_rad) +
                                  std::cos(a.dec_rad) * std::cos(b.dec_rad) * std::cos(a.ra_rad - b.ra_rad),
                              -1.0, 1.0)) *
         kArcsecPerRad;
}

}  // namespace

TEST(Sky, AStarsObservedPlaceReadsBackToItsIcrsAndApparentPlacesOverANight) {
  const Site site = refracting();
  ErfaObserver obs(site);
  std::mt19937_64 rng(28);
  std::uniform_real_distribution<double> ra(0, 360), dec(-40, 85);
  double worst_icrs = 0, worst_app = 0;
  int n = 0;
  for (int i = 0; n < 200 && i < 5000; ++i) {
    const Star star = star_from_radec(ra(rng), dec(rng));
    const TimeNs t = kNight + static_cast<TimeNs>(i % 40) * 900 * kNsPerSecond;  // 10 h
    const HorizontalPlace p = obs.observe(star, t);
    if (p.alt_rad < 15 * kDeg) continue;
    ++n;
    const SkyPosition s = sky_at(p, site, t);
    worst_icrs = std::max(worst_icrs, sep_arcsec(s.icrs, {star.ra_rad, star.dec_rad}));
    worst_app = std::max(worst_app, sep_arcsec(s.apparent, jnow_from_icrs(star, t)));
  }
  ASSERT_EQ(n, 200);
  std::printf("observed place read back: ICRS within %.2e\", apparent within %.2e\" (200 stars above 15 deg)\n",
              worst_icrs, worst_app);
  EXPECT_LT(worst_icrs, 0.05);  // issue 27's target for the observed place
  EXPECT_LT(worst_app, 0.05);
}

TEST(Sky, HourAngleSiderealTimeAndParallacticAngleAgreeWithIndependentRelations) {
  const Site site = refracting();
  std::mt19937_64 rng(14);
  std::uniform_real_distribution<double> az(0, 2 * kPi), alt(5 * kDeg, 89 * kDeg);
  std::uniform_int_distribution<TimeNs> when(0, 86400 * kNsPerSecond);
  const double lat = site.latitude_deg * kDeg, lon = site.longitude_deg * kDeg;
  for (int i = 0; i < 500; ++i) {
    const TimeNs t = kNight + when(rng);
    const SkyPosition s = sky_at({az(rng), alt(rng)}, site, t);
    // H = LAST - RA_app, both in range.
    EXPECT_NEAR(std::remainder(s.lst_rad - s.apparent.ra_rad - s.ha_rad, 2 * kPi), 0.0, 1e-12);
    EXPECT_GE(s.ha_rad, -kPi);
    EXPECT_LT(s.ha_rad, kPi);
    // LAST against the equinox-based GAST (eraGst06a) plus the longitude.
    const JulianDate2 u = utc_to_jd(t);
    double tai1 = 0, tai2 = 0, tt1 = 0, tt2 = 0, ut1 = 0, ut2 = 0;
    eraUtctai(u.jd1, u.jd2, &tai1, &tai2);
    eraTaitt(tai1, tai2, &tt1, &tt2);
    eraUtcut1(u.jd1, u.jd2, site.dut1_s, &ut1, &ut2);
    EXPECT_NEAR(std::remainder(s.lst_rad - (eraGst06a(ut1, ut2, tt1, tt2) + lon), 2 * kPi) * kArcsecPerRad, 0.0, 1e-3);
    // The astronomical triangle's sine rule, with the unrefracted (topocentric) zenith distance:
    // sin q sin z = cos(lat) sin H; and cos z from the declination and hour angle.
    const double cos_z = std::sin(lat) * std::sin(s.apparent.dec_rad) +
                         std::cos(lat) * std::cos(s.apparent.dec_rad) * std::cos(s.ha_rad);
    const double sin_z = std::sqrt(1 - cos_z * cos_z);
    EXPECT_NEAR(std::sin(s.parallactic_rad) * sin_z, std::cos(lat) * std::sin(s.ha_rad), 1e-9);
  }
  // On the meridian south of the zenith the parallactic angle is 0; west of it, positive.
  const SkyPosition south = sky_at({kPi, 40 * kDeg}, site, kNight);
  EXPECT_NEAR(std::remainder(south.ha_rad, 2 * kPi), 0.0, 1e-5);
  EXPECT_NEAR(south.parallactic_rad, 0.0, 1e-5);
  EXPECT_GT(sky_at({250 * kDeg, 40 * kDeg}, site, kNight).parallactic_rad, 0.0);
}

TEST(Sky, AirmassIsSecZHighUpGrowsTowardsTheHorizonAndIsUndefinedBelowIt) {
  double previous = 1e9;
  for (double h = 0; h <= 90; h += 0.5) {
    const double x = airmass_kasten_young(h * kDeg);
    EXPECT_LT(x, previous) << h;
    previous = x;
    if (h >= 30) {
      EXPECT_NEAR(x, 1 / std::sin(h * kDeg), 0.005 / std::sin(h * kDeg)) << h;
    }
  }
  EXPECT_NEAR(airmass_kasten_young(0), 37.9, 0.5);  // Kasten & Young's horizon value
  EXPECT_NEAR(airmass_kasten_young(90 * kDeg), 1.0, 0.001);
  EXPECT_EQ(airmass_kasten_young(-0.01 * kDeg), -1);
}

TEST(Sky, AxisAnglesThroughThePointingModelsInverseAreTheSkyItMapped) {
  const PointingModel m = PointingModel::from_json(
      Json{{"name", "t"}, {"terms", {{"IA", 45.0}, {"IE", -30.0}, {"CA", 12.0}, {"AN", 15.0}, {"TF", 20.0}}}}, "m");
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> az(0, 2 * kPi), el(10 * kDeg, 85 * kDeg);
  for (int i = 0; i < 200; ++i) {
    const AzEl sky{az(rng), el(rng)};
    const AzEl axis = m.sky_to_axis(sky);
    const double turns = static_cast<double>(i % 3 - 1) * 2 * kPi;  // the unwrapped azimuth axis, any turn
    const HorizontalPlace back = observed_from_axis(axis.az_rad + turns, axis.el_rad, &m);
    EXPECT_LT(on_sky_error_rad(back, {sky.az_rad, sky.el_rad}), 1e-11);
    const HorizontalPlace plain = observed_from_axis(axis.az_rad + turns, axis.el_rad, nullptr);
    EXPECT_GT(on_sky_error_rad(plain, {sky.az_rad, sky.el_rad}) * kArcsecPerRad, 1.0);
  }
  // The on-sky error: an azimuth difference counts cos(alt).
  EXPECT_NEAR(on_sky_error_rad({0.001, 60 * kDeg}, {0, 60 * kDeg}), 0.0005, 1e-9);
  EXPECT_NEAR(on_sky_error_rad({2 * kPi - 0.001, 0}, {0.001, 0}), 0.002, 1e-12);
}

TEST(Sky, TheReadoutsCodecKeepsEveryMember) {
  bus::SkyReadout in;
  in.mount_id = "lmt2";
  in.t_ns = kNight;
  in.az_deg = 1.5, in.alt_deg = 2.5, in.ra_icrs_deg = 3.5, in.dec_icrs_deg = -4.5, in.ra_app_deg = 5.5;
  in.dec_app_deg = -6.5, in.ha_deg = 7.5, in.lst_deg = 8.5, in.airmass = 1.25, in.parallactic_deg = -9.5;
  in.has_target = true, in.target = "Regulus", in.target_az_deg = 10.5, in.target_alt_deg = 11.5;
  in.target_ra_icrs_deg = 12.5, in.target_dec_icrs_deg = 13.5, in.target_ra_app_deg = 14.5;
  in.target_dec_app_deg = 15.5, in.on_sky_error_arcsec = 0.125, in.pointing_model = "night 1";
  in.atmosphere = "station mast (file:/x)";
  in.q_axis_deg[0] = -190.25;
  in.q_axis_deg[1] = 44.5;
  lmt_SkyReadout s{};
  bus::encode(in, s);
  const bus::SkyReadout out = bus::decode(s);
  EXPECT_EQ(out.mount_id, in.mount_id);
  EXPECT_EQ(out.t_ns, in.t_ns);
  const double a[] = {in.az_deg, in.alt_deg, in.ra_icrs_deg, in.dec_icrs_deg, in.ra_app_deg, in.dec_app_deg, in.ha_deg,
                      in.lst_deg, in.airmass, in.parallactic_deg, in.target_az_deg, in.target_alt_deg,
                      in.target_ra_icrs_deg, in.target_dec_icrs_deg, in.target_ra_app_deg, in.target_dec_app_deg,
                      in.on_sky_error_arcsec};
  const double b[] = {out.az_deg, out.alt_deg, out.ra_icrs_deg, out.dec_icrs_deg, out.ra_app_deg, out.dec_app_deg,
                      out.ha_deg, out.lst_deg, out.airmass, out.parallactic_deg, out.target_az_deg, out.target_alt_deg,
                      out.target_ra_icrs_deg, out.target_dec_icrs_deg, out.target_ra_app_deg, out.target_dec_app_deg,
                      out.on_sky_error_arcsec};
  for (std::size_t i = 0; i < std::size(a); ++i) EXPECT_EQ(a[i], b[i]) << i;
  EXPECT_TRUE(out.has_target);
  EXPECT_EQ(out.target, in.target);
  EXPECT_EQ(out.pointing_model, in.pointing_model);
  EXPECT_EQ(out.atmosphere, in.atmosphere);
  EXPECT_EQ(out.q_axis_deg[0], -190.25);
  EXPECT_EQ(out.q_axis_deg[1], 44.5);
}

// The sky offset frame (guide and jog): a small step in apparent Dec, and one in apparent RA of
// eps / cos dec (the true equator of date: a guider's north), move ERFA's observed place by the
// frame's jacobian times (0, eps) and (eps, 0), to 0.1 % of the step over the sky (no refraction;
// aberration scales the step by about 1e-4).
TEST(SkyOffsetFrame, IsErfasDisplacementOfAStepInRaAndDec) {
  astro::Site site;  // the seed's site, no refraction
  astro::ErfaObserver obs(site);
  const TimeNs t = parse_utc_iso8601("2024-03-20T06:00:00Z");
  const double eps = 10.0 / astro::kArcsecPerRad, deg = std::numbers::pi / 180;
  int n = 0;
  for (double ra = 0; ra < 360; ra += 20)
    for (double dec = -60; dec <= 80; dec += 10) {
      const astro::RaDec app = astro::jnow_from_icrs(astro::star_from_radec(ra, dec, "grid"), t);
      const auto place = [&](double dra, double ddec) {
        const astro::RaDec icrs = astro::icrs_from_jnow({app.ra_rad + dra, app.dec_rad + ddec}, t);
        return obs.observe(astro::star_from_radec(icrs.ra_rad / deg, icrs.dec_rad / deg, "g"), t);
      };
      const astro::HorizontalPlace p = place(0, 0);
      if (p.alt_rad < 10 * deg || p.alt_rad > 85 * deg) continue;
      const astro::SkyOffsetFrame f = astro::sky_offset_frame(p.az_rad, p.alt_rad, site.latitude_deg * deg);
      const auto moved = [&](double dra, double ddec) {
        const astro::HorizontalPlace q = place(dra, ddec);
        return Eigen::Vector2d(std::remainder(q.az_rad - p.az_rad, 2 * std::numbers::pi), q.alt_rad - p.alt_rad);
      };
      const Eigen::Vector2d north = moved(0, eps), east = moved(eps / std::cos(app.dec_rad), 0);
      const auto on_sky = [&](const Eigen::Vector2d& d) { return std::hypot(d[0] * std::cos(p.alt_rad), d[1]); };
      EXPECT_LT(on_sky(north - f.jacobian * Eigen::Vector2d(0, eps)), 1e-3 * eps) << ra << " " << dec;
      EXPECT_LT(on_sky(east - f.jacobian * Eigen::Vector2d(eps, 0)), 1e-3 * eps) << ra << " " << dec;
      EXPECT_NEAR(f.dec_rad, app.dec_rad, 0.01 * deg);  // diurnal aberration, no refraction
      ++n;
    }
  EXPECT_GT(n, 40);
  EXPECT_THROW(astro::sky_offset_frame(0.3, std::numbers::pi / 2, 0.3), ConfigError);
}
