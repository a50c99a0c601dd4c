#include "astro/sky.hpp"

#include <algorithm>

#include <Eigen/Geometry>

#include <cmath>

#include <erfa.h>
#include <erfam.h>

#include "astro/erfa_detail.hpp"

namespace lmt::astro {

namespace {

using detail::wrap_2pi;
double wrap_pi(double a) { return wrap_2pi(a + ERFA_DPI) - ERFA_DPI; }

}  // namespace

double airmass_kasten_young(double alt_rad) {
  if (alt_rad < 0) return -1;
  const double h_deg = alt_rad * ERFA_DR2D;
  return 1.0 / (std::sin(alt_rad) + 0.50572 * std::pow(h_deg + 6.07995, -1.6364));
}

double on_sky_error_rad(HorizontalPlace a, HorizontalPlace b) {
  const double daz = wrap_pi(a.az_rad - b.az_rad) * std::cos(0.5 * (a.alt_rad + b.alt_rad));
  return std::hypot(daz, a.alt_rad - b.alt_rad);
}

HorizontalPlace observed_from_axis(double q1_rad, double q2_rad, const PointingModel* model) {
  const AzEl axis{wrap_2pi(q1_rad), q2_rad};
  const AzEl sky = model ? model->axis_to_sky(axis) : axis;
  return {wrap_2pi(sky.az_rad), sky.el_rad};
}

SkyPosition sky_at(HorizontalPlace p, const Site& site, TimeNs t) {
  const JulianDate2 utc = detail::erfa_utc(t), tt = detail::tt_of(t);
  const EarthOrientation orientation = site.earth_orientation(t);
  const detail::ErfaSite e = detail::erfa_site(site, orientation);
  double ri = 0, di = 0;
  detail::check_erfa_status(eraAtoi13("A", p.az_rad, ERFA_DPI / 2 - p.alt_rad, utc.jd1, utc.jd2, orientation.dut1_s,
                                      e.elong, e.phi, e.hm, e.xp, e.yp, e.phpa, e.tc, e.rh, e.wl, &ri, &di),
                            "eraAtoi13", t);
  double rc = 0, dc = 0, eo = 0;
  eraAtic13(ri, di, tt.jd1, tt.jd2, &rc, &dc, &eo);  // TDB ~ TT to 2 ms: far below what matters here
  double ut11 = 0, ut12 = 0;
  detail::check_erfa_status(eraUtcut1(utc.jd1, utc.jd2, orientation.dut1_s, &ut11, &ut12), "eraUtcut1", t);
  const double era = eraEra00(ut11, ut12);
  SkyPosition s;
  s.observed = p;
  s.icrs = {wrap_2pi(rc), dc};
  s.apparent = {wrap_2pi(ri - eo), di};
  s.ha_rad = wrap_pi(era + e.elong - ri);
  s.lst_rad = wrap_2pi(era + e.elong - eo);
  s.airmass = airmass_kasten_young(p.alt_rad);
  s.parallactic_rad =
      std::atan2(std::sin(s.ha_rad), std::tan(e.phi) * std::cos(di) - std::sin(di) * std::cos(s.ha_rad));
  return s;
}

SkyOffsetFrame sky_offset_frame(double az_rad, double alt_rad, double latitude_rad) {
  const Eigen::Vector3d s(std::cos(alt_rad) * std::cos(az_rad), std::cos(alt_rad) * std::sin(az_rad), std::sin(alt_rad));
  const Eigen::Vector3d p(std::cos(latitude_rad), 0.0, std::sin(latitude_rad));
  const Eigen::Vector3d sp = s.cross(p);
  if (sp.norm() < 1e-6) throw ConfigError("a sky offset at the celestial pole has no east or west");
  if (std::cos(alt_rad) < 1e-6) throw ConfigError("a sky offset at the zenith has no azimuth");
  const Eigen::Vector3d e = sp.normalized();
  const Eigen::Vector3d n = e.cross(s);
  const Eigen::Vector3d u_az(-std::sin(az_rad), std::cos(az_rad), 0.0);
  const Eigen::Vector3d u_alt(-std::sin(alt_rad) * std::cos(az_rad), -std::sin(alt_rad) * std::sin(az_rad),
                              std::cos(alt_rad));
  SkyOffsetFrame f;
  f.jacobian << e.dot(u_az) / std::cos(alt_rad), n.dot(u_az) / std::cos(alt_rad), e.dot(u_alt), n.dot(u_alt);
  f.dec_rad = std::asin(std::clamp(s.dot(p), -1.0, 1.0));
  return f;
}

}  // namespace lmt::astro
