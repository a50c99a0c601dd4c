#include "service/operator_args.hpp"

#include "astro/bodies.hpp"
#include "astro/coordinates.hpp"

#include <fmt/format.h>

#include "control/controller.hpp"

namespace lmt::service {
namespace {
const Range kRaRange{0.0, 360.0, false, true};
const Range kDecRange = Range::closed(-90.0, 90.0);
}  // namespace

const Range kTrackDurationRange{0.0, 86400.0, true, false};

namespace {
/// parse_track, check_track and parse_pointing_sync (`what`; a sync has no duration): `now` null
/// only validates (apparent coordinates are not converted).
TrackArgs read_track(const Json& args, const astro::Catalogue& catalogue, const TimeNs* now,
                     const std::string& what = "track") {
  ObjectReader r(args, what);
  const bool by_name = r.has("star");
  const bool by_coords = astro::gives_equatorial(r);
  const bool by_body = r.has("body");
  if (by_name + by_coords + by_body > 1)
    throw ConfigError(what + ": give one of \"star\", \"body\", or \"ra\" and \"dec\" (or \"ra_deg\" and \"dec_deg\"), "
                      "not more");
  if (!by_name && !by_coords && !by_body)
    throw ConfigError(what + ": give either \"star\" (a catalogue name), \"body\" (" +
                      fmt::format("{}", fmt::join(astro::body_names(), ", ")) + "), \"ra\" (" + astro::kRaForms +
                      ") and \"dec\" (" + astro::kDecForms + "), or \"ra_deg\" in " + kRaRange.describe() +
                      " and \"dec_deg\" in " + kDecRange.describe() + "; with coordinates, \"frame\": icrs (default) "
                      "or apparent");
  TrackArgs t;
  if (by_body) {
    const std::string name = r.string("body");
    try {
      t.star = astro::body_target(astro::body_from_string(name));
    } catch (const ConfigError& e) {
      throw ConfigError(r.field("body") + ": " + e.what());
    }
  } else if (by_name) {
    const std::string name = r.string("star");
    try {
      t.star = catalogue.find(name);
    } catch (const ConfigError& e) {
      throw ConfigError(r.field("star") + ": " + e.what());
    }
  } else {
    astro::Equatorial c = astro::read_equatorial(r);
    if (now) c = astro::to_icrs(c, *now);
    t.star = astro::star_from_radec(c.ra_deg, c.dec_deg, fmt::format("RA {:.4f} Dec {:+.4f}", c.ra_deg, c.dec_deg));
  }
  if (what == "track" && r.has("duration_s")) t.duration_s = r.number("duration_s", kTrackDurationRange);
  r.finish();
  return t;
}
}  // namespace

TrackArgs parse_track(const Json& args, const astro::Catalogue& catalogue, TimeNs now) {
  return read_track(args, catalogue, &now);
}

void check_track(const Json& args, const astro::Catalogue& catalogue) { read_track(args, catalogue, nullptr); }

astro::Star parse_pointing_sync(const Json& args, const astro::Catalogue& catalogue, TimeNs now) {
  return read_track(args, catalogue, &now, "pointing-sync").star;
}

astro::PointingModel parse_pointing_load(const Json& args) {
  ObjectReader r(args, "pointing-load");
  const Json& m = r.object("model");
  astro::PointingModel p = astro::PointingModel::from_json(m, "pointing-load.model");
  r.finish();
  return p;
}

SlewArgs parse_slew(const Json& args, const model::MountLimits& limits) {
  ObjectReader r(args, "slew");
  SlewArgs s;
  s.az_deg = r.number("az_deg", Range{0.0, 360.0, false, true});
  s.alt_deg = r.number("alt_deg", Range::closed(limits.min_altitude_deg, limits.max_altitude_deg));
  r.finish();
  return s;
}

GuideArgs parse_guide(const Json& args, const std::string& name) {
  const bool jog = name == "jog";
  ObjectReader r(args, name);
  GuideArgs g;
  const std::string d = r.one_of("direction", {"north", "south", "east", "west"});
  g.direction = d == "north" ? SkyDirection::north : d == "south" ? SkyDirection::south
                : d == "east"  ? SkyDirection::east  : SkyDirection::west;
  g.rate = r.has("rate") ? r.number("rate", Range{0.0, jog ? 64.0 : 1.0, true, false}) : (jog ? 8.0 : 0.5);
  g.duration_s = r.number("duration_ms", Range::closed(0.0, 10000.0)) / 1000.0;
  r.finish();
  return g;
}

OffsetArgs parse_offset(const Json& args, const model::MountLimits& limits) {
  ObjectReader r(args, "offset");
  const double lim = limits.max_offset_arcsec;
  OffsetArgs o;
  o.daz_arcsec = r.number("daz_arcsec", Range::closed(-lim, lim));
  o.dalt_arcsec = r.number("dalt_arcsec", Range::closed(-lim, lim));
  r.finish();
  return o;
}

std::string parse_controller(const Json& args) {
  ObjectReader r(args, "controller");
  std::string name = r.one_of("controller", control::controller_names());
  r.finish();
  return name;
}

GainsArgs parse_gains(const Json& args) {
  ObjectReader r(args, "gains");
  GainsArgs g;
  g.controller = r.one_of("controller", control::controller_names());
  g.gains = r.object("gains");
  r.finish();
  if (g.gains.contains("delta"))
    throw ConfigError("gains.delta: the perturbation bound the stability condition is checked against is a design "
                      "value of controllers.json, not changeable at runtime");
  return g;
}

void parse_no_args(const Json& args, const std::string& command) { ObjectReader(args, command).finish(); }

}  // namespace lmt::service
