#pragma once
// The arguments of every operator command, parsed and validated before anything changes
// (docs/ARCHITECTURE.md §4): a bad field is a ConfigError naming it and its allowed range. The daemons call
// these in their command handlers; tests/fuzz/fuzz_inputs runs them on arbitrary input. The
// checks that need the daemon's state (the mount parked, the target below the horizon now) stay
// with the daemon.
#include <optional>
#include <string>

#include "astro/catalogue.hpp"
#include "astro/pointing_model.hpp"
#include "model/params.hpp"
#include "util/config.hpp"
#include "util/time.hpp"

namespace lmt::service {

/// `track`: a catalogue star by name ("star"), a body ("body"), or coordinates: "ra" and "dec"
/// (strings as astronomers write them, or numbers of degrees: astro/coordinates.hpp) or
/// "ra_deg" and "dec_deg" (numbers), with "frame": "icrs" (the default) or "apparent" (JNow);
/// an optional duration.
struct TrackArgs {
  astro::Star star;                  ///< ICRS: apparent coordinates are converted at `now`
  std::optional<double> duration_s;  ///< (0, 86400] s; none: until the target sets, at most 3600 s
};
/// `now`: the stack's clock when the owner accepts the command, the epoch of apparent coordinates
/// (astro::to_icrs). The star of coordinates is named "RA <deg> Dec <deg>" in ICRS degrees.
TrackArgs parse_track(const Json& args, const astro::Catalogue& catalogue, TimeNs now);
/// The same checks, without a clock, for those who only need to know whether the owner would
/// accept it (the drive, config::drive_action).
void check_track(const Json& args, const astro::Catalogue& catalogue);

/// `pointing-sync`: what the mount is centred on, given as `track` gives a target (a star, a body,
/// or coordinates with their frame), without a duration. The owner (lmt-ephemeris) turns it into
/// an index correction of the pointing model (astro::IndexSync).
astro::Star parse_pointing_sync(const Json& args, const astro::Catalogue& catalogue, TimeNs now);
/// `pointing-load`: {"model": a MODEL.json object} (astro::PointingModel::from_json, every field
/// checked; the command's args are at most 64 KiB, OperatorCommand.args).
astro::PointingModel parse_pointing_load(const Json& args);
extern const Range kTrackDurationRange;

/// `slew`: az in [0, 360), alt inside the altitude limits.
struct SlewArgs {
  double az_deg = 0, alt_deg = 0;
};
SlewArgs parse_slew(const Json& args, const model::MountLimits& limits);

/// `offset`: absolute, per axis within max_offset_arcsec.
struct OffsetArgs {
  double daz_arcsec = 0, dalt_arcsec = 0;
};
OffsetArgs parse_offset(const Json& args, const model::MountLimits& limits);

/// `guide` and `jog`: a correction on the sky while tracking, north (Dec+), south, east (RA+) or
/// west, at `rate` times the sidereal rate (15.041"/s of RA) for `duration_ms`; 0 ms ends the one
/// under way on that axis. `guide` (INDI's TIMED_GUIDE, PHD2): rate in (0, 1] (default 0.5), at
/// most 10 s; `jog` (manual motion, INDI's TELESCOPE_MOTION): rate in (0, 64], at most 10 s, ended
/// earlier by a release (0 ms) or at max_offset_arcsec.
enum class SkyDirection { north, south, east, west };
struct GuideArgs {
  SkyDirection direction = SkyDirection::north;
  double rate = 0.5;       ///< times the sidereal rate
  double duration_s = 0;   ///< 0: end the correction under way on that axis
};
GuideArgs parse_guide(const Json& args, const std::string& name);
constexpr double kSiderealArcsecPerS = 15.041067;  ///< 15" x 1.00273781 (sidereal / solar) of RA per second

/// `controller`: one of the laws' names.
std::string parse_controller(const Json& args);

/// `gains`: a law and a JSON object of its gains (the law validates them; delta is refused).
struct GainsArgs {
  std::string controller;
  Json gains;
};
GainsArgs parse_gains(const Json& args);

/// Commands without arguments (stop, estop, reset, park, unpark): args must be {}.
void parse_no_args(const Json& args, const std::string& command);

}  // namespace lmt::service
