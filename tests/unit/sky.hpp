#pragma once
// Test stars placed in the sky by the place model itself (unit tests of common/astro and
// common/tracking).
#include <cmath>
#include <functional>

#include <erfa.h>
#include <erfam.h>

#include <Eigen/LU>

#include "astro/observer.hpp"

namespace lmt::testing {

using astro::HorizontalPlace;
using astro::Site;
using astro::Star;
using Observe = std::function<HorizontalPlace(const Star&, TimeNs)>;
constexpr double kSkyDeg = ERFA_DD2R;

/// Local apparent sidereal time at T (the RA on the meridian), rad in [0, 2 pi).
inline double local_sidereal_time(const Site& site, TimeNs T) {
  const JulianDate2 utc = utc_to_jd(T);
  double u1 = 0, u2 = 0, a1 = 0, a2 = 0, t1 = 0, t2 = 0;
  eraUtcut1(utc.jd1, utc.jd2, 0, &u1, &u2);
  eraUtctai(utc.jd1, utc.jd2, &a1, &a2);
  eraTaitt(a1, a2, &t1, &t2);
  return eraAnp(eraGst06a(u1, u2, t1, t2) + site.longitude_deg * kSkyDeg);
}

/// (north, east, up) unit vector of a place.
inline Eigen::Vector3d nev(const HorizontalPlace& p) {
  return {std::cos(p.alt_rad) * std::cos(p.az_rad), std::cos(p.alt_rad) * std::sin(p.az_rad), std::sin(p.alt_rad)};
}

/// A star (ICRS, no proper motion) on the meridian at T, `zd_north_deg` north of the zenith
/// (negative: south), found by Newton's method on (RA, Dec) through the place model itself.
inline Star star_on_meridian(const Observe& observe, const Site& site, TimeNs T, double zd_north_deg) {
  // First guess: RA = local apparent sidereal time, Dec = latitude + zd.
  Star s;
  s.ra_rad = local_sidereal_time(site, T);
  s.dec_rad = (site.latitude_deg + zd_north_deg) * kSkyDeg;
  auto residual = [&](const Star& x) {
    const Eigen::Vector3d n = nev(observe(x, T));
    return Eigen::Vector2d(n.y(), n.x() - std::sin(zd_north_deg * kSkyDeg));
  };
  for (int it = 0; it < 12; ++it) {
    const Eigen::Vector2d r = residual(s);
    Eigen::Matrix2d J;
    const double e = 1e-7;
    Star sr = s, sd = s;
    sr.ra_rad += e;
    sd.dec_rad += e;
    J.col(0) = (residual(sr) - r) / e;
    J.col(1) = (residual(sd) - r) / e;
    const Eigen::Vector2d dx = -(J.inverse() * r);
    s.ra_rad += dx[0];
    s.dec_rad += dx[1];
  }
  s.ra_rad = eraAnp(s.ra_rad);
  s.name = "test star";
  return s;
}

}  // namespace lmt::testing
