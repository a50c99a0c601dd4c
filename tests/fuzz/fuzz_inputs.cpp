// libFuzzer over every parser of outside input: the JSON configuration files and scenarios,
// every operator command's arguments (service/operator_args: what lmt-axis-controller and
// lmt-ephemeris parse; `gains` also applied to a controller bank), command lines, the
// TrackReference checker (tracking::PlausibleReference) and the operator command desk's bounds
// (supervisor::CommandDesk: id, size and duplicate checks before any parsing). The first
// byte picks the target, the rest is its input. What must hold: bad input is a ConfigError (a
// message naming the field), never another exception, a crash or undefined behaviour (ASan +
// UBSan); a rejected `gains` changes nothing, and an accepted command's values lie inside the
// ranges they were checked against. Also a DDS Security permissions document's <validity>
// (dds/security.hpp: read before Cyclone reads the file). And an IERS finals2000A file
// (astro::EopTable): an accepted table has strictly increasing days and finite values, and its
// interpolation is finite at every instant it covers. And a pointing model's MODEL.json
// (astro::PointingModel) and a pointing observations CSV (astro::parse_observations): an accepted
// model has finite coefficients within its bound, writes back to itself and maps the sky to axis
// angles and back; accepted observations are finite and inside their stated ranges. And a weather
// station's line (weather::parse_line): an accepted sample passes weather::check and its line
// parses back to it.
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <numbers>
#include <sstream>
#include <string>
#include <vector>

#include "astro/eop.hpp"
#include "client/night_plan.hpp"
#include "astro/observer.hpp"
#include "astro/pointing_fit.hpp"
#include "astro/pointing_model.hpp"
#include "control/bank.hpp"
#include "dds/security.hpp"
#include "mirror/spin_control.hpp"
#include "model/params.hpp"
#include "service/operator_args.hpp"
#include "config/scenario.hpp"
#include "supervisor/command_desk.hpp"
#include "tracking/plausible.hpp"
#include "util/cli.hpp"
#include "util/config.hpp"
#include "util/time.hpp"
#include "web/api.hpp"
#include "weather/weather.hpp"

using namespace lmt;

namespace {

[[noreturn]] void finding(const char* target, const char* what) {
  std::fprintf(stderr, "fuzz_inputs: %s: %s\n", target, what);
  std::abort();
}

const control::ControllersConfig& shipped_controllers() {
  static const control::ControllersConfig c =
      control::ControllersConfig::load(default_deploy_dir() / "config" / "controllers.json");
  return c;
}

void gains_command(const Json& args) {
  // As lmt-axis-controller's `gains`: {"controller": NAME, "gains": {...}}.
  static const model::MountModel model(model::TelescopeParams{});
  static control::ControllerBank bank(model, shipped_controllers(), Eigen::Vector2d(60.0, 15.0));
  const auto g = service::parse_gains(args);
  const Json before = bank.gains(g.controller);
  try {
    bank.configure(g.controller, g.gains);
  } catch (const ConfigError&) {
    if (bank.gains(g.controller) != before) finding("gains", "a rejected gains command changed the law's gains");
    throw;
  }
}

const astro::Catalogue& shipped_catalogue() {
  static const astro::Catalogue c = astro::Catalogue::load_csv(default_deploy_dir() / "catalogue" / "bright_stars.csv");
  return c;
}

/// Every other operator command, by the first character of its input: track (and pointing-sync,
/// the same target without a duration), slew, offset, controller (and pointing-load), or one
/// without arguments.
void operator_command(const std::string& text) {
  if (text.empty()) return;
  const Json args = parse_json_text(text.substr(1), "fuzz command");
  const model::MountLimits limits;
  switch (static_cast<unsigned char>(text[0]) % 5) {
    case 0: {
      static const TimeNs epoch = parse_utc_iso8601("2026-12-24T00:00:00Z");  // of "frame": "apparent"
      try {
        const astro::Star s = service::parse_pointing_sync(args, shipped_catalogue(), epoch);
        if (!(s.dec_rad >= -1.5707963268 && s.dec_rad <= 1.5707963268)) finding("pointing-sync", "declination out");
        if (args.contains("duration_s")) finding("pointing-sync", "a duration accepted");
      } catch (const ConfigError&) {
      }
      const auto t = service::parse_track(args, shipped_catalogue(), epoch);
      if (t.duration_s && !service::kTrackDurationRange.contains(*t.duration_s))
        finding("track", "an accepted duration_s outside its range");
      if (!(t.star.dec_rad >= -1.5707963268 && t.star.dec_rad <= 1.5707963268)) finding("track", "declination out");
      break;
    }
    case 1: {
      const auto s = service::parse_slew(args, limits);
      if (!(s.az_deg >= 0 && s.az_deg < 360 && s.alt_deg >= limits.min_altitude_deg &&
            s.alt_deg <= limits.max_altitude_deg))
        finding("slew", "an accepted slew outside the limits");
      break;
    }
    case 2: {
      for (const char* name : {"guide", "jog"}) try {
          const auto g = service::parse_guide(args, name);
          if (!(g.rate > 0 && g.rate <= 64 && g.duration_s >= 0 && g.duration_s <= 10)) finding(name, "a rate or duration out");
        } catch (const ConfigError&) {
        }
      const auto o = service::parse_offset(args, limits);
      if (!(std::abs(o.daz_arcsec) <= limits.max_offset_arcsec && std::abs(o.dalt_arcsec) <= limits.max_offset_arcsec))
        finding("offset", "an accepted offset beyond max_offset_arcsec");
      break;
    }
    case 3:
      try {
        const astro::PointingModel m = service::parse_pointing_load(args);
        for (double c : m.coefficients_arcsec())
          if (!(std::abs(c) <= astro::PointingModel::kMaxCoefficientArcsec)) finding("pointing-load", "a coefficient out");
      } catch (const ConfigError&) {
      }
      (void)service::parse_controller(args);
      break;
    default: service::parse_no_args(args, "stop"); break;
  }
}

void command_line(const std::string& text) {
  std::vector<std::string> words = {"lmt-fuzz"};
  std::string w;
  for (char c : text) {
    if (c == '\0' || c == ' ') {
      words.push_back(w);
      w.clear();
    } else {
      w += c;
    }
  }
  words.push_back(w);
  std::vector<char*> argv;
  for (auto& x : words) argv.push_back(x.data());
  CommandLine cli("lmt-fuzz", "fuzz", {{"domain", "N", ""}, {"timeout", "S", ""}, {"mode", "M", ""}, {"json", "", "", false}});
  cli.parse(static_cast<int>(argv.size()), argv.data());
  (void)cli.integer("domain", 0, 230, 0);
  (void)cli.number("timeout", Range{0.0, 86400.0, true, false}, 5.0);
  (void)cli.one_of("mode", {"realtime", "lockstep"}, "realtime");
}

/// lmt-web's parsers of HTTP input, by the first character: a POST /api/commands body, a
/// ControllerStatus target, an owner's refusal, an Authorization header, a ?mount= value.
void web_request(const std::string& text) {
  if (text.empty()) return;
  const std::string rest = text.substr(1);
  const auto& names = client::operator_command_names();
  try {
    switch (static_cast<unsigned char>(text[0]) % 5) {
      case 0: {
        const auto r = web::parse_command_request(rest, "lmt1");
        if (std::find(names.begin(), names.end(), r.name) == names.end()) finding("web", "an unknown command accepted");
        if (!r.args.is_object()) finding("web", "args accepted that are not an object");
        (void)web::check_mount_id(r.mount);
        break;
      }
      case 1:
        if (const auto star = web::target_star(shipped_catalogue(), rest))
          if (!(std::abs(star->dec_rad) <= 1.5707963268 && star->ra_rad >= 0 && star->ra_rad < 6.2831853072))
            finding("web", "a target outside the sky");
        break;
      case 2: {
        const std::string f = web::refusal_field("slew", rest);
        if (f.rfind("args", 0) != 0) finding("web", "a refusal field outside args");
        break;
      }
      case 3:
        if (const auto t = web::bearer_token(rest); t && (!web::token_equal(*t, *t) || web::token_equal(*t, *t + "x")))
          finding("web", "token_equal is not equality");
        break;
      default: (void)web::check_mount_id(rest); break;
    }
  } catch (const web::ApiError& e) {
    if (e.status() < 400 || e.status() > 499 || e.field().empty()) finding("web", "an error that is not a 4xx naming a field");
  }
}

/// Reads a T from the input at `at`, if there is one.
template <class T>
bool take(const std::string& text, std::size_t& at, T& out) {
  if (at + sizeof(T) > text.size()) return false;
  std::memcpy(&out, text.data() + at, sizeof(T));
  at += sizeof(T);
  return true;
}

/// TrackReference samples, each: a step of seq (u16), a t_ns offset (i32 ms from the seq's
/// instant), a flag byte (bit 0: a new track id from the next u64), then q, qd, qdd as 6 doubles.
/// What must hold: every accepted sample is finite and within v_max and a_max; an accepted
/// sample of the same track after the previous one lies within the jerk-limited bound.
void track_references(const std::string& text) {
  const model::MountLimits limits;
  tracking::PlausibleReference p(limits, 0.1);
  constexpr TimeNs kNow = 1'800'000'000'000'000'000;
  tracking::ReferenceSample s;
  s.track_id = kNow;
  std::size_t at = 0;
  for (;;) {
    std::uint16_t dk = 0;
    std::int32_t dt_ms = 0;
    std::uint8_t flags = 0;
    if (!take(text, at, dk) || !take(text, at, dt_ms) || !take(text, at, flags)) return;
    tracking::ReferenceSample n = s;
    if (flags & 1) {
      if (!take(text, at, n.track_id)) return;
      n.seq = 0;
    }
    n.seq += dk;
    // Any instant, also far off (track ids come from the input): wrapping, unsigned arithmetic.
    n.t_ns = static_cast<TimeNs>(static_cast<std::uint64_t>(n.track_id) + (n.seq % 100000) * 100'000'000ULL +
                                 static_cast<std::uint64_t>(static_cast<std::int64_t>(dt_ms) * 1'000'000));
    double v[6];
    for (double& x : v)
      if (!take(text, at, x)) return;
    n.q = {v[0], v[1]};
    n.qd = {v[2], v[3]};
    n.qdd = {v[4], v[5]};
    const auto before = p.previous();
    if (p.check(n, kNow)) continue;
    if (!(n.q.allFinite() && n.qd.allFinite() && n.qdd.allFinite())) finding("TrackReference", "accepted not finite");
    for (int i = 0; i < 2; ++i)
      if (std::abs(n.qd[i]) > limits.v_max_deg_s[i] * 3.1415926535897932 / 180 ||
          std::abs(n.qdd[i]) > limits.a_max_deg_s2[i] * 3.1415926535897932 / 180)
        finding("TrackReference", "an accepted sample beyond v_max or a_max");
    if (before && before->track_id == n.track_id && n.seq > before->seq) {
      const double dt = static_cast<double>(n.seq - before->seq) * 0.1;
      for (int i = 0; i < 2; ++i)
        if (std::abs(n.qdd[i] - before->qdd[i]) >
            limits.j_max_deg_s3[i] * 3.1415926535897932 / 180 * dt + tracking::PlausibleReference::kTolerance)
          finding("TrackReference", "an accepted sample beyond the jerk bound");
    }
    s = n;
  }
}

/// Operator commands as the desk receives them: id, name and args split at the first two NULs.
/// What must hold: too long an id or args is refused before its handler (or the JSON parser)
/// sees it; every owned command gets exactly one final answer, and each answer goes to the sender
/// of that command (the same id from a second sender is never answered to the first).
void command_desk(const std::string& text) {
  std::vector<supervisor::Ack> acks;
  const Clock clock;
  supervisor::CommandDesk desk([&](const supervisor::Ack& a) { acks.push_back(a); }, clock);
  std::size_t handled = 0;
  desk.own("stop", [&](const Json&) { ++handled; });
  const std::size_t a = text.find('\0'), b = a == std::string::npos ? a : text.find('\0', a + 1);
  std::string id = text.substr(0, a), name = a == std::string::npos ? "stop" : text.substr(a + 1, b - a - 1),
              args = b == std::string::npos ? "" : text.substr(b + 1);
  if (name.empty()) name = "stop";
  // Sizes past the bounds without a huge input: a byte of the id repeats it.
  if (!id.empty() && static_cast<unsigned char>(id[0]) % 4 == 0) id = std::string(300, id[0]);
  if (!args.empty() && static_cast<unsigned char>(args[0]) % 4 == 0) args += std::string(70 * 1024, ' ');
  desk.handle(id, "first", name, args);
  const std::size_t first_acks = acks.size();
  desk.handle(id, "second", name, args);  // the same id again, from another sender: refused to it
  for (std::size_t i = 0; i < acks.size(); ++i)
    if (acks[i].sender != (i < first_acks ? "first" : "second"))
      finding("command desk", "an answer went to the other sender");
  if (!desk.owns(name)) {
    if (!acks.empty()) finding("command desk", "a command it does not own was answered");
    return;
  }
  const bool too_big = id.empty() || id.size() > supervisor::CommandDesk::kMaxIdBytes ||
                       args.size() > supervisor::CommandDesk::kMaxArgsBytes;
  if (too_big && handled != 0) finding("command desk", "an oversized command reached its handler");
  if (handled > 1) finding("command desk", "a duplicate id was handled twice");
  std::size_t finals = 0;
  for (const auto& x : acks)
    finals += x.state != supervisor::AckState::accepted && x.state != supervisor::AckState::in_progress;
  if (finals != 2) finding("command desk", "not exactly one final answer per command");
}

/// An IERS finals2000A file: refused with a ConfigError, or a table whose days strictly increase,
/// whose values are finite, and whose interpolation is finite wherever it covers.
void eop_table(const std::string& text) {
  std::istringstream in(text);
  const astro::EopTable t = astro::EopTable::parse(in, "fuzz finals2000A");
  const auto& rows = t.rows();
  for (std::size_t i = 0; i < rows.size(); ++i) {
    const auto& r = rows[i];
    if (!std::isfinite(r.xp_arcsec) || !std::isfinite(r.yp_arcsec) || !std::isfinite(r.dut1_s) ||
        !std::isfinite(r.ut1_tai_s))
      finding("finals2000A", "an accepted row with a value that is not finite");
    if (i > 0 && rows[i - 1].mjd >= r.mjd) finding("finals2000A", "accepted days that do not strictly increase");
  }
  if (rows.empty()) return;
  constexpr std::int64_t kDayNs = 86'400'000'000'000;
  constexpr std::int64_t kMjdUnixEpoch = 40587;  // 1970-01-01
  for (std::size_t i = 0; i < rows.size() && i < 64; ++i)
    for (const double f : {0.0, 0.25, 0.5, 0.999}) {
      const TimeNs ti = (rows[i].mjd - kMjdUnixEpoch) * kDayNs + static_cast<std::int64_t>(f * kDayNs);
      if (const auto e = t.at(ti))
        if (!std::isfinite(e->dut1_s) || !std::isfinite(e->xp_arcsec) || !std::isfinite(e->yp_arcsec))
          finding("finals2000A", "an interpolated value that is not finite");
    }
}

/// MODEL.json text: refused with a ConfigError, or a model within its bounds that writes back to
/// itself and whose forward and inverse maps are finite and agree over a few directions.
void pointing_model(const std::string& text) {
  const astro::PointingModel m = astro::PointingModel::parse(text, "fuzz MODEL.json");
  for (double c : m.coefficients_arcsec())
    if (!std::isfinite(c) || std::abs(c) > astro::PointingModel::kMaxCoefficientArcsec)
      finding("MODEL.json", "an accepted coefficient that is not finite or beyond its bound");
  if (astro::PointingModel::from_json(m.to_json(), "again").to_json() != m.to_json())
    finding("MODEL.json", "a model that does not write back to itself");
  // The inverse is unique where the correction's slope is below 1: sum |c| <= 360" keeps it so
  // at these elevations (up to 80 deg) for any harmonic order (n <= 9).
  double total = 0;
  for (double c : m.coefficients_arcsec()) total += std::abs(c);
  if (total > 360.0) return;
  for (const double el : {0.2, 0.8, 1.4})
    for (const double az : {0.0, 2.0, 4.5}) {
      const astro::AzEl a = m.sky_to_axis({az, el});
      if (!std::isfinite(a.az_rad) || !std::isfinite(a.el_rad)) finding("MODEL.json", "axis angles not finite");
      try {
        const astro::AzEl s = m.axis_to_sky(a);
        if (std::abs(std::remainder(s.az_rad - az, 2 * std::numbers::pi)) * std::cos(el) + std::abs(s.el_rad - el) > 1e-9)
          finding("MODEL.json", "the inverse does not return the sky position");
      } catch (const std::runtime_error& e) {
        std::fprintf(stderr, "fuzz_inputs: MODEL.json: %s\n", e.what());
        finding("MODEL.json", "the inverse did not converge");
      }
    }
}

/// OBS.csv text: refused with a ConfigError, or observations with finite values in their ranges.
void pointing_observations(const std::string& text) {
  std::istringstream in(text);
  for (const auto& o : astro::parse_observations(in, "fuzz OBS.csv"))
    if (!(o.sky.az_rad >= 0 && o.sky.az_rad < 2 * std::numbers::pi && o.sky.el_rad >= 0 && o.sky.el_rad <= std::numbers::pi / 2 &&
          o.axis.az_rad >= 0 && o.axis.az_rad < 2 * std::numbers::pi && std::isfinite(o.axis.el_rad) && o.sigma_arcsec > 0))
      finding("OBS.csv", "an accepted observation outside its stated ranges");
}

/// A station's line: refused with a ConfigError, or a sample in its ranges whose line parses back.
void weather_line(const std::string& text) {
  const auto w = weather::parse_line(text, "fuzz weather line");
  if (!w) return;
  try {
    weather::check(*w, "accepted");
  } catch (const ConfigError& e) {
    std::fprintf(stderr, "fuzz_inputs: weather line: %s\n", e.what());
    finding("weather line", "an accepted sample outside its ranges");
  }
  const auto again = weather::parse_line(weather::format_line(*w), "again");
  if (!again || std::abs(again->pressure_hpa - w->pressure_hpa) > 1e-6 ||
      std::abs(again->temperature_c - w->temperature_c) > 1e-6 ||
      std::abs(again->relative_humidity - w->relative_humidity) > 1e-6 ||
      std::abs(again->wind_speed_m_s - w->wind_speed_m_s) > 1e-6 || std::abs(again->t_ns - w->t_ns) > 1000)
    finding("weather line", "an accepted sample whose line does not parse back to it");
}

/// A night plan (lmtctl plan): refused with a ConfigError, or steps whose names, times and pauses
/// are in their ranges and in time order.
void night_plan(const std::string& text) {
  const auto p = client::NightPlan::from_json(parse_json_text(text, "fuzz plan"), "fuzz.json");
  if (p.steps.empty() || p.steps.size() > client::NightPlan::kMaxSteps) finding("night plan", "an accepted empty or oversized plan");
  double last = 0;
  for (const auto& s : p.steps) {
    if (!(s.t_s >= 0 && s.t_s <= 86400 && s.delay_s >= 0 && s.delay_s <= 86400 && s.wait_s >= 0 && s.wait_s <= 86400))
      finding("night plan", "an accepted time outside [0, 86400] s");
    if (s.name == "wait" && !(s.wait_s > 0)) finding("night plan", "an accepted wait of no duration");
    if (s.start == client::NightPlanStep::Start::at_time) {
      if (s.t_s < last) finding("night plan", "accepted timed steps out of order");
      last = s.t_s;
    }
    (void)s.text();
  }
}

/// A token file's text: refused with a ConfigError, or people with valid names, tokens of 16 or
/// more characters, all different, each found by its own token.
void token_file(const std::string& text) {
  const auto ops = web::parse_operators(text, "fuzz-token-file");
  for (const auto& o : ops) {
    client::check_operator_name(o.name, "accepted");
    if (o.token.size() < 16) finding("token file", "an accepted token shorter than 16 characters");
    const auto* who = web::find_operator(ops, o.token);
    if (who == nullptr || who->name != o.name) finding("token file", "a token that does not find its own person");
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size < 1) return 0;
  const int target = data[0] % 19;
  const std::string text(reinterpret_cast<const char*>(data + 1), size - 1);
  static const char* names[] = {"telescope.json", "controllers.json", "scenario", "mirror.json",
                                "site.json",      "gains command",    "command line", "limits",
                                "operator command", "web request", "permissions validity", "TrackReference",
                                "command desk", "finals2000A", "MODEL.json", "OBS.csv", "weather line",
                                "night plan", "token file"};
  try {
    if (target == 6) {
      command_line(text);
      return 0;
    }
    if (target == 8) {
      operator_command(text);
      return 0;
    }
    if (target == 9) {
      web_request(text);
      return 0;
    }
    if (target == 10) {
      const auto v = dds::permissions_validity(text);
      if (v.not_after < v.not_before) finding("permissions validity", "an accepted period that ends before it starts");
      return 0;
    }
    if (target == 11) {
      track_references(text);
      return 0;
    }
    if (target == 12) {
      command_desk(text);
      return 0;
    }
    if (target == 13) {
      eop_table(text);
      return 0;
    }
    if (target == 14) {
      pointing_model(text);
      return 0;
    }
    if (target == 15) {
      pointing_observations(text);
      return 0;
    }
    if (target == 16) {
      weather_line(text);
      return 0;
    }
    if (target == 17) {
      night_plan(text);
      return 0;
    }
    if (target == 18) {
      token_file(text);
      return 0;
    }
    const Json j = parse_json_text(text, "fuzz input");
    switch (target) {
      case 0: (void)model::TelescopeConfig::from_json(j, "telescope.json"); break;
      case 1: (void)control::ControllersConfig::from_json(j, "controllers.json"); break;
      case 2: (void)config::Scenario::from_json(j, "scenario"); break;
      case 3: (void)mirror::MirrorConfig::from_json(j, "mirror.json"); break;
      case 4: (void)astro::Site::from_json(j, "site.json"); break;
      case 5: gains_command(j); break;
      default: (void)model::MountLimits::from_json(j, "telescope.json.limits"); break;
    }
  } catch (const ConfigError&) {
    // the expected answer to bad input
  } catch (const std::exception& e) {
    std::fprintf(stderr, "fuzz_inputs: %s: %s\n", names[target], e.what());
    finding(names[target], "an exception other than ConfigError escaped (no clear message for the operator)");
  }
  return 0;
}
