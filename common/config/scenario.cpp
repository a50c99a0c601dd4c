#include "config/scenario.hpp"

#include <fmt/format.h>

#include "astro/bodies.hpp"
#include "astro/coordinates.hpp"

#include <cmath>
#include <numbers>

#include "control/design.hpp"

namespace lmt::config {
namespace {
constexpr double kRad = std::numbers::pi / 180.0;
}

Json Target::to_json() const {
  if (star) return Json{{"star", *star}};
  if (body) return Json{{"body", *body}};
  return Json{{"ra_deg", ra_deg}, {"dec_deg", dec_deg}};
}

const std::vector<std::string>& timeline_command_names() {
  static const std::vector<std::string> names{"track",  "slew",   "stop",   "estop",      "reset",
                                              "park",   "unpark", "offset", "controller", "gains"};
  return names;
}

namespace {

std::vector<TimelineCommand> parse_timeline(const Json& list, const std::string& context, double duration_s) {
  if (!list.is_array()) throw ConfigError(context + ": expected an array of {\"t_s\", \"name\", \"args\"}");
  std::vector<TimelineCommand> out;
  for (std::size_t i = 0; i < list.size(); ++i) {
    const std::string ctx = context + "[" + std::to_string(i) + "]";
    ObjectReader c(list[i], ctx);
    TimelineCommand t;
    t.t_s = c.number("t_s", Range::closed(0.0, duration_s));
    if (!out.empty() && t.t_s < out.back().t_s)
      throw ConfigError(c.field("t_s") + ": " + format_number(t.t_s) + " is before the previous command's " +
                        format_number(out.back().t_s) + " s; list the timeline in time order");
    t.name = c.one_of("name", timeline_command_names());
    if (c.has("args")) {
      t.args = c.raw("args");
      if (!t.args.is_object()) throw ConfigError(c.field("args") + ": expected a JSON object");
    }
    t.id = c.string_or("id", "timeline-" + std::to_string(i) + "-" + t.name);
    if (t.id.empty()) throw ConfigError(c.field("id") + ": empty; every command needs a unique id");
    for (const auto& o : out)
      if (o.id == t.id) throw ConfigError(c.field("id") + ": '" + t.id + "' is used twice");
    c.finish();
    out.push_back(std::move(t));
  }
  return out;
}

}  // namespace

long Scenario::steps() const { return std::lround(duration_s / step_s); }

Scenario Scenario::from_json(const Json& j, const std::string& context) {
  ObjectReader r(j, context);
  Scenario s;
  s.name = r.string("name");
  const std::string start = r.string("start_utc");
  try {
    s.start = parse_utc_iso8601(start);
  } catch (const std::invalid_argument& e) {
    throw ConfigError(r.field("start_utc") + ": " + e.what());
  }
  s.duration_s = r.number("duration_s", Range{0.0, 172800.0, true, false});
  s.step_s = r.number_or("step_s", Range{1e-5, 0.1, false, false}, 0.001);
  if (r.has("commands")) s.commands = parse_timeline(r.raw("commands"), r.field("commands"), s.duration_s);
  if (r.has("target") || s.commands.empty()) {
    ObjectReader t = r.child("target");
    const bool coords = astro::gives_equatorial(t);
    if (t.has("star")) {
      s.target.star = t.string("star");
    } else if (t.has("body")) {
      const std::string b = t.string("body");
      try {
        astro::body_from_string(b);
      } catch (const ConfigError& e) {
        throw ConfigError(t.field("body") + ": " + e.what());
      }
      if (r.has("ephemeris") && r.raw("ephemeris").is_object() && r.raw("ephemeris").value("model", "erfa") == "eq83")
        throw ConfigError(t.field("body") + ": the eq83 model has stars only; use \"ephemeris\": {\"model\": \"erfa\"}");
      s.target.body = b;
    } else if (coords) {
      // Apparent coordinates are the sky of start_utc (t = 0), in ICRS from here on.
      const astro::Equatorial c = astro::to_icrs(astro::read_equatorial(t), s.start);
      s.target.ra_deg = c.ra_deg;
      s.target.dec_deg = c.dec_deg;
    } else {
      throw ConfigError(t.context() + ": give \"star\", \"body\" (" +
                        fmt::format("{}", fmt::join(astro::body_names(), ", ")) +
                        "), \"ra\" and \"dec\" (10h08m22.3s, +11d58m02s, or degrees) or \"ra_deg\" and \"dec_deg\", "
                        "with \"frame\": icrs (default) or apparent");
    }
    t.finish();
  }
  if (r.has("ephemeris")) {
    ObjectReader e = r.child("ephemeris");
    s.ephemeris = astro::ephemeris_model_from_string(e.one_of_or("model", {"erfa", "eq83"}, "erfa"));
    if (e.has("refraction")) s.refraction = e.boolean_or("refraction", false);
    e.finish();
  }
  if (r.has("initial_state")) {
    ObjectReader x = r.child("initial_state");
    const auto q = x.numbers_or("q_deg", 2, Range::closed(-720.0, 720.0), {0, 0});
    const auto qd = x.numbers_or("qd_deg_s", 2, Range::closed(-100.0, 100.0), {0, 0});
    s.x0.q = {q[0] * kRad, q[1] * kRad};
    s.x0.qd = {qd[0] * kRad, qd[1] * kRad};
    x.finish();
  }
  s.start_on_track = r.boolean_or("start_on_track", false);
  if (s.start_on_track && r.has("initial_state"))
    throw ConfigError(r.field("start_on_track") + ": true sets the initial state from the track; remove initial_state");
  s.limits = r.boolean_or("limits", true);
  if (r.has("plant") && r.object("plant").contains("step_s"))
    throw ConfigError(r.field("plant.step_s") + ": the scenario's step_s sets the plant's step; remove this field");
  s.plant = r.has("plant") ? plant::PlantConfig::from_json(r.object("plant"), r.field("plant")) : plant::PlantConfig{};
  s.plant.step_s = s.step_s;
  if (r.has("metrics")) s.metrics = MetricsConfig::from_json(r.object("metrics"), r.field("metrics"));
  if (!s.plant.disturbances.empty()) {
    double on = INFINITY, off = -INFINITY;
    for (const auto& d : s.plant.disturbances) {
      on = std::min(on, d.t_on_s);
      off = std::max(off, d.t_off_s);
    }
    s.metrics.disturbance_on_s = on;
    s.metrics.disturbance_off_s = off;
  }
  if (r.has("gain_design")) {
    ObjectReader g = r.child("gain_design");
    const auto f = g.numbers("bandwidth_hz", 2, Range{0.0, 100.0, true, false});
    s.bandwidth_hz = Eigen::Vector2d(f[0], f[1]);
    s.design_altitude_deg = g.number_or("altitude_deg", Range::closed(0.0, 90.0), s.design_altitude_deg);
    g.finish();
  }
  if (r.has("load_twist_compensation")) {
    ObjectReader l = r.child("load_twist_compensation");
    Scenario::LoadTwistSpec spec;
    const auto f = l.numbers("filter_hz", 2, Range{0.0, 5.0, true, false});
    spec.filter_hz = Eigen::Vector2d(f[0], f[1]);
    spec.max_arcsec = l.number("max_arcsec", Range{0.0, 3600.0, true, false});
    l.finish();
    s.load_twist = spec;
  }
  if (r.has("controller")) s.controller = r.one_of("controller", control::controller_names());
  if (r.has("mirror")) {
    ObjectReader m = r.child("mirror");
    s.mirror_focal_length_m = m.number("focal_length_m", Range::positive());  // the spin law checks the drive's range
    m.finish();
  }
  r.finish();
  return s;
}

Scenario Scenario::load(const std::filesystem::path& path) {
  return from_json(load_json_file(path), path.filename().string());
}

Environment Environment::load(const std::filesystem::path& config_dir, const std::filesystem::path& deploy_dir) {
  Environment env;
  env.telescope = model::TelescopeConfig::load(config_dir / "telescope.json");
  env.controllers = control::ControllersConfig::load(config_dir / "controllers.json");
  env.site = astro::Site::load(config_dir / "site.json");
  env.mirror = mirror::MirrorConfig::load(config_dir / "mirror.json");
  env.catalogue = astro::Catalogue::load_csv(deploy_dir / "catalogue" / "bright_stars.csv");
  return env;
}

control::ControllersConfig controllers_for(const Scenario& scenario, const Environment& env) {
  control::ControllersConfig c = env.controllers;
  if (!scenario.bandwidth_hz) return c;
  try {
    const model::MountModel m(env.telescope.params);
    c.gains.merge_patch(control::bandwidth_gains(m, *scenario.bandwidth_hz, scenario.design_altitude_deg * kRad));
  } catch (const ConfigError& e) {
    throw ConfigError(scenario.name + ": gain_design." + e.what());
  }
  return c;
}

astro::Star resolve_target(const Target& target, const astro::Catalogue& catalogue) {
  if (target.star) return catalogue.find(*target.star);
  if (target.body) return astro::body_target(astro::body_from_string(*target.body));
  return astro::star_from_radec(target.ra_deg, target.dec_deg);
}

astro::ReferenceTrajectory make_reference(const Scenario& scenario, const Environment& env) {
  const astro::Star star = resolve_target(scenario.target, env.catalogue);
  astro::Site site = env.site;
  if (scenario.refraction) site.refraction = *scenario.refraction;
  const double min_alt = env.telescope.limits.min_altitude_deg * kRad;
  // The axis angles: the observed place through the site's pointing model (if any).
  if (scenario.ephemeris == astro::EphemerisModel::eq83) {
    return astro::ReferenceTrajectory::generate(
        astro::to_axis_angles([&](TimeNs t) { return astro::eq83_place(star, site, t); }, site.pointing_model),
        scenario.start, scenario.duration_s, min_alt);
  }
  astro::ErfaObserver observer(site);
  return astro::ReferenceTrajectory::generate(
      astro::to_axis_angles([&](TimeNs t) { return observer.observe(star, t); }, site.pointing_model), scenario.start,
      scenario.duration_s, min_alt);
}

model::AxisState initial_state(const Scenario& scenario, const astro::ReferenceTrajectory& reference) {
  if (!(scenario.start_on_track && scenario.direct_track())) return scenario.x0;
  const auto r0 = reference.at(0.0);
  return model::AxisState{r0.q, r0.qd};
}

model::AxisState initial_state(const Scenario& scenario, const Environment& env) {
  if (!(scenario.start_on_track && scenario.direct_track())) return scenario.x0;
  return initial_state(scenario, make_reference(scenario, env));
}

}  // namespace lmt::config
