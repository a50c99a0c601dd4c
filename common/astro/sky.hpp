#pragma once
// Where a mount points on the sky, for the operators (issue 27 item 3 "invert it for every
// readback", issue 28 item 2): from its axis angles, through the pointing model's inverse, the
// observed place, then ICRS and apparent (JNow) RA/Dec, the hour angle, the local apparent
// sidereal time, the airmass and the parallactic angle. lmt-ephemeris computes it (SkyReadout,
// idl/lmt.idl), the clients show it.
//
//  * ICRS and apparent: eraAtoi13 (observed -> CIRS, taking refraction and diurnal aberration
//    off with the site's atmosphere) then eraAtic13 (CIRS -> ICRS astrometric; it also gives the
//    equation of the origins EO, so RA_app = RA_CIRS - EO).
//  * Hour angle and sidereal time (IERS 2003 / ERFA's CIO-based form): H = ERA + lon - RA_CIRS, and
//    LAST = ERA + lon - EO (eraEra00 on UT1), so H = LAST - RA_app.
//  * Airmass: Kasten & Young (1989), X = 1 / (sin h + 0.50572 (h + 6.07995 deg)^-1.6364), h the
//    observed altitude in degrees (38 at the horizon; 1.0004 at 85 deg against sec z's 1.0038);
//    -1 below the horizon.
//  * Parallactic angle: q = atan2(sin H, tan(lat) cos(dec) - sin(dec) cos H) (Meeus 1998,
//    "Astronomical Algorithms", eq. 14.1), with the apparent declination.
#include <Eigen/Core>

#include "astro/catalogue.hpp"
#include "astro/observer.hpp"
#include "astro/pointing_model.hpp"
#include "util/time.hpp"

namespace lmt::astro {

struct SkyPosition {
  HorizontalPlace observed;  ///< az [0, 2pi) north through east, alt
  RaDec icrs, apparent;
  double ha_rad = 0;      ///< [-pi, pi), west positive
  double lst_rad = 0;     ///< local apparent sidereal time, [0, 2pi)
  double airmass = -1;    ///< -1 below the horizon
  double parallactic_rad = 0;
};

/// The sky at an observed place from `site` at UTC instant t (refraction as the site says).
SkyPosition sky_at(HorizontalPlace observed, const Site& site, TimeNs t);

/// The observed place the axis angles point at: q1 (unwrapped) and q2 through the pointing
/// model's inverse (the identity without one).
HorizontalPlace observed_from_axis(double q1_rad, double q2_rad, const PointingModel* model);

/// Kasten & Young (1989) at observed altitude `alt_rad`; -1 below the horizon.
double airmass_kasten_young(double alt_rad);

/// The angle between two observed places, sqrt((daz cos alt)^2 + dalt^2) (small angles), rad.
double on_sky_error_rad(HorizontalPlace a, HorizontalPlace b);

/// A small displacement on the sky, (east, north) = (dRA cos dec, dDec), as the change of the
/// horizontal place (d az, d alt) at (az, alt) for latitude `lat`: the guide corrections of INDI
/// and PHD2, turned into axis angles at the current parallactic angle. From the geometry of the
/// local horizontal frame (x north, y east, z up): the star s = (cos h cos A, cos h sin A, sin h),
/// the celestial pole p = (cos lat, 0, sin lat); east e = s x p / |s x p| (towards increasing RA),
/// north n = e x s (towards the pole along the hour circle); d az = d . (-sin A, cos A, 0) / cos h,
/// d alt = d . (-sin h cos A, -sin h sin A, cos h). The rotation by the parallactic angle, without
/// its sign conventions. Columns: east, north. ConfigError at the pole or the zenith (singular).
struct SkyOffsetFrame {
  Eigen::Matrix2d jacobian;  ///< (d az, d alt) = jacobian * (east, north), rad per rad
  double dec_rad = 0;        ///< the declination of (az, alt): a rate in RA moves the sky by cos dec
};
SkyOffsetFrame sky_offset_frame(double az_rad, double alt_rad, double latitude_rad);

}  // namespace lmt::astro
