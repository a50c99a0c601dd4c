#pragma once
// The zenith keyhole of an alt-azimuth mount: the part of a sidereal track, near the zenith,
// where the azimuth axis would need more velocity, acceleration or jerk than a track may use.
//
// Why it exists (spherical astronomy: the astronomical triangle pole P - zenith Z - star X, as in
// Smart, "Textbook on Spherical Astronomy", or Green, "Spherical Astronomy"): with hour
// angle H, declination dec, latitude phi, zenith distance z, azimuth A and parallactic angle q,
// differentiating the cosine and sine rules of PZX with dH/dt = omega (sidereal rate) gives
//     dz/dt = omega cos(phi) sin(A)                   (|dz/dt| <= omega cos(phi): altitude is slow)
//     dA/dt = omega cos(dec) cos(q) / sin(z)          (the azimuth rate)
// At transit q = 0 (or 180 deg) and z is smallest, so the azimuth rate peaks at the culmination at
// omega cos(dec) / sin(z_min): it grows without bound as the star passes closer to the zenith.
// Near the zenith the star moves on an almost straight line at s = omega cos(dec) past Z at the
// distance d = z_min, so A(t) ~ atan(s t / d): the spike has the time scale tau = d / s (5 s for
// d = 0.02 deg at dec 21 deg), and its derivatives scale as (s/d)^n, n = 1, 2, 3 (velocity,
// acceleration, jerk). Acceleration is zero at the culmination itself (A is odd about it) and
// peaks at s t = ±d/sqrt(3); jerk peaks at the culmination. So the set where a bound is exceeded
// is an interval about the culmination (velocity, jerk) possibly with pieces beside it
// (acceleration, the jerk's side lobes), all symmetric about the culmination.
#include <vector>

#include <Eigen/Core>

#include "astro/reference.hpp"

namespace lmt::astro {

/// What a track may use per axis (index 0: azimuth q1, 1: altitude q2), all > 0 and finite.
struct TrackBounds {
  Eigen::Vector2d v = Eigen::Vector2d::Zero();  ///< rad/s
  Eigen::Vector2d a = Eigen::Vector2d::Zero();  ///< rad/s^2
  Eigen::Vector2d j = Eigen::Vector2d::Zero();  ///< rad/s^3

  /// fraction x (v_max, a_max, j_max), the limits in degrees as telescope.json gives them
  /// (model::MountLimits: track_fraction, v_max_deg_s, a_max_deg_s2, j_max_deg_s3).
  static TrackBounds from_limits_deg(const Eigen::Vector2d& v_max_deg_s, const Eigen::Vector2d& a_max_deg_s2,
                                     const Eigen::Vector2d& j_max_deg_s3, double fraction);
};

/// What the track needs at one instant: derivatives of q = (azimuth unwrapped, altitude).
struct TrackNeed {
  Eigen::Vector2d v = Eigen::Vector2d::Zero();  ///< rad/s
  Eigen::Vector2d a = Eigen::Vector2d::Zero();  ///< rad/s^2
  Eigen::Vector2d j = Eigen::Vector2d::Zero();  ///< rad/s^3
  double ratio = 0;  ///< max over axes and orders of |need| / bound: > 1 inside a keyhole
  int axis = 0;      ///< where the ratio is largest: 0 azimuth, 1 altitude
  int order = 1;     ///< 1 velocity, 2 acceleration, 3 jerk
};

/// The derivatives at t by 5-point central differences of `place` with step h_s (velocity and
/// acceleration to O(h^4), jerk to O(h^2)); h must be small against the local time scale
/// sin(z) / (omega cos(dec)). Throws std::invalid_argument for an empty place, bad bounds or h.
TrackNeed track_need(const PlaceFunction& place, TimeNs t, const TrackBounds& bounds, double h_s = 0.05);

/// A maximum of altitude (upper culmination, or the highest point of the interval's edge region).
struct Culmination {
  TimeNs t = 0;
  double zenith_distance_rad = 0;
};

/// The upper culminations (local maxima of altitude) within [start - 60 s, start + duration + 60 s],
/// each located to 1 ms by golden-section search; altitude is sampled every 60 s to find them
/// (one maximum per sidereal day, unimodal about it, so 60 s cannot miss one).
std::vector<Culmination> find_culminations(const PlaceFunction& place, TimeNs start, double duration_s);

/// One keyhole: the track needs more than `bounds` from enter to leave (bisected to 1 ms;
/// clipped to the interval asked about, so enter == start when it starts inside one).
struct KeyholeWindow {
  TimeNs enter = 0;
  TimeNs leave = 0;
  TimeNs peak = 0;          ///< where the need ratio is largest (sampled)
  double peak_ratio = 0;    ///< its ratio (> 1)
  int axis = 0;             ///< the axis / order of the peak, as TrackNeed
  int order = 1;
  TimeNs culmination = 0;   ///< the culmination nearest the window (the peak when none is near)
  double zenith_distance_rad = 0;  ///< at that culmination
};

/// Every keyhole of the track of `place` over [start, start + duration_s], in time order.
/// Method: the need ratio is sampled on a grid whose step follows the local time scale of the
/// azimuth motion, step = clamp(0.05 sin(z) / s, 1 ms, 30 s) with s the star's angular speed on
/// the sky (measured from `place` over 1 s) and z its zenith distance at the grid point. Over one
/// step z changes by at most 5 %, so the grid is dense (0.05 tau) exactly where the spike is and
/// no piece of a window wider than a few percent of the local time scale is missed, however close
/// to the zenith the pass is; the culminations themselves are grid points (the velocity and jerk
/// peaks). Derivatives use h = clamp(0.02 sin(z) / s, 1 ms, 0.1 s). Every change of sign of
/// (ratio - 1) between grid points is bisected to 1 ms. Throws std::invalid_argument for an
/// empty place, duration_s < 0 or not finite, bounds not finite or <= 0.
std::vector<KeyholeWindow> find_keyholes(const PlaceFunction& place, TimeNs start, double duration_s,
                                         const TrackBounds& bounds);

/// "velocity" | "acceleration" | "jerk" for TrackNeed::order.
const char* need_order_name(int order);

}  // namespace lmt::astro
