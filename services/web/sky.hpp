#pragma once
// What the page's polar sky plot shows, computed with common/astro: a target's observed path for
// the next hours (ERFA), its keyholes, and the mount's limits on the sky (altitude limits, the
// zenith keyhole's radius, the cable wrap). No DDS: tests/unit/test_web checks it.
#include "astro/catalogue.hpp"
#include "astro/keyhole.hpp"
#include "astro/observer.hpp"
#include "client/command.hpp"
#include "model/params.hpp"

namespace lmt::web {

using client::OJson;

/// {"target", "start_utc", "step_s", "path": [[t_s, az_deg, alt_deg], ...], "keyholes":
/// [{"enter_s", "leave_s", "axis", "order"}]}: the star's observed place from `start` every
/// `step_s` over `hours` (ERFA), and where its track would need more than `bounds`.
OJson sky_path(const astro::Star& star, const astro::Site& site, TimeNs start, double hours, double step_s,
               const astro::TrackBounds& bounds);

/// The largest zenith distance (deg) at which a star culminating there needs more than `bounds`
/// (the zenith keyhole), found by bisection to 1e-4 deg on stars culminating south of the
/// zenith at `latitude_deg` (eq. 83's geometry on the hour angle).
double keyhole_radius_deg(double latitude_deg, const astro::TrackBounds& bounds);

/// {"min_altitude_deg", "max_altitude_deg", "azimuth_range_deg", "keyhole_radius_deg", "site"}.
OJson sky_limits(const model::MountLimits& limits, const astro::Site& site, double keyhole_deg);

/// The bounds a track may use (model::MountLimits' v/a/j times track_fraction).
astro::TrackBounds track_bounds(const model::MountLimits& limits);

}  // namespace lmt::web
