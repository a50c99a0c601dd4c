#include "client/command.hpp"

#include "astro/coordinates.hpp"
#include "astro/pointing_model.hpp"
#include "client/night_plan.hpp"
#include "control/controller.hpp"
#include "util/log.hpp"
#include "vocab/operator_name.hpp"

#include <pwd.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <utility>

namespace lmt::client {

const char* const kUsage =
    "usage: lmtctl [global flags] COMMAND [command flags]\n"
    "The operator client of the LMT control system (reads status, sends commands over DDS).\n"
    "global flags (anywhere on the line):\n"
    "  --domain N         DDS domain id, 0..230 (default 0)\n"
    "  --mount-id ID      telescope key on the domain (default lmt1)\n"
    "  --json             machine output: one JSON object per print\n"
    "  --timeout S        seconds to wait for a status, an owner, or a final answer (default 5;\n"
    "                     an owner's expected duration adds to it; wait on-target without it waits\n"
    "                     for the motion's announced ETA plus a margin)\n"
    "  --command-id ID    send the command under this id (default: host-pid-monotonic_ns-counter)\n"
    "  --no-wait          a long command (slew, park, track, mirror focal-length): exit 0 at its\n"
    "                     first IN_PROGRESS with an ETA instead of waiting for its final answer\n"
    "  --log-level L      trace, debug, info, warn, error, critical, off (default warn)\n"
    "  --keystore DIR     DDS Security: the keystore of deploy/pki.sh (default $LMT_KEYSTORE; none: plain DDS)\n"
    "  --identity NAME    DDS Security: who lmtctl is, e.g. operator or observer (default $LMT_IDENTITY)\n"
    "  --operator NAME    who commands, named in every ack, log line and record (default the login\n"
    "                     name); 1-64 of A-Z a-z 0-9 . _ @ -\n"
    "commands:\n"
    "  status [--watch] [--all]                ControllerStatus + latest AxisState and SimClock;\n"
    "                                          --watch: once per second until SIGINT/SIGTERM;\n"
    "                                          --all: one row per mount seen on the domain\n"
    "  track --star NAME [--duration S]        track a catalogue star        (lmt-ephemeris)\n"
    "  track --ra RA --dec DEC [--frame F] [--duration S]\n"
    "                                          track coordinates             (lmt-ephemeris):\n"
    "                                          RA 10h08m22.3s, 10:08:22.3 or degrees (152.093);\n"
    "                                          Dec +11d58m02s, +11:58:02 or degrees (11.967);\n"
    "                                          F icrs (default) or apparent (JNow, of the stack's now)\n"
    "  track --body NAME [--duration S]        track the Moon or a planet: moon, mercury, venus, mars,\n"
    "                                          jupiter, saturn, uranus, neptune (lmt-ephemeris)\n"
    "  slew --az DEG --alt DEG                 slew to a fixed az/alt        (lmt-axis-controller)\n"
    "  stop                                    decelerate to rest, hold      (lmt-axis-controller)\n"
    "  estop                                   brake now; latched until reset (lmt-axis-controller)\n"
    "  reset                                   clear a fault or estop, hold  (lmt-axis-controller)\n"
    "  park / unpark                           go to the park position and stay / leave it (lmt-axis-controller)\n"
    "  offset --daz ARCSEC --dalt ARCSEC       pointing offset while tracking (0 0 clears) (lmt-axis-controller)\n"
    "  guide north|south|east|west MS [--rate R]  a guide pulse on the sky while tracking, R times\n"
    "                                          sidereal (0, 1] (default 0.5)  (lmt-axis-controller)\n"
    "  jog north|south|east|west MS [--rate R]  manual motion on the sky while tracking, R in (0, 64]\n"
    "                                          (default 8), 0 ms stops it    (lmt-axis-controller)\n"
    "  controller LAW                          switch the control law: the paper's tida-pbc, idc or\n"
    "                                          nbc-stsm, or with integral action tida-pbc-i, idc-i or\n"
    "                                          nbc-stsm-d                    (lmt-axis-controller)\n"
    "  gains NAME JSON                         set a law's gains, JSON object (lmt-axis-controller)\n"
    "  wait on-target                          wait until ControllerStatus.on_target (without --timeout:\n"
    "                                          the motion's announced ETA plus a margin)\n"
    "  events [--watch]                        the recent events (what the daemons did by themselves) and\n"
    "                                          the first and the latest of each code, in time order;\n"
    "                                          --watch: and new ones until SIGINT/SIGTERM\n"
    "  mirror focal-length M                   set the liquid mirror's focal length (lmt-mirror-controller)\n"
    "  mirror stop                             controlled spin-down of the mirror  (lmt-mirror-controller)\n"
    "  pointing add --out OBS.csv [--sigma S]  centred on the tracked star (after offsets): append its\n"
    "                                          observed place and the axis angles (lmt-ephemeris's\n"
    "                                          SkyReadout) to OBS.csv, for lmt-pointing fit\n"
    "  pointing load MODEL.json                make this pointing model the mount's: its content is\n"
    "                                          sent (lmt-ephemeris; a track restarts with it)\n"
    "  pointing sync --star NAME | --body NAME | --ra RA --dec DEC [--frame F]\n"
    "                                          the mount points there now: IA and IE of the model\n"
    "                                          change so that it does (lmt-ephemeris)\n"
    "  ack-alarm SOURCE CODE                   acknowledge an alarm of the mount's list (lmt-web shows\n"
    "                                          it; lmtctl --json status has it)  (lmt-axis-controller)\n"
    "  plan FILE.json                          run a night plan: its commands in turn, at their t_s or\n"
    "                                          \"after\" the previous one completes, with waits; stops\n"
    "                                          on a refusal, a fault or an estop, saying where; SIGINT\n"
    "                                          aborts it (the mount is left as it is). Shown by lmt-web\n"
    "exit status: 0 done; 1 internal error; 2 bad usage or command rejected/failed by its owner;\n"
    "  3 nothing within --timeout (no status, no owner, no answer, not on target); 130 interrupted\n";

const std::vector<std::string>& operator_command_names() {
  static const std::vector<std::string> names = {"track",  "slew",   "stop",       "estop", "reset",
                                                 "park",   "unpark", "offset",     "controller",
                                                 "gains",  "mirror-focal-length", "mirror-stop",
                                                 "pointing-load", "pointing-sync", "guide", "jog", "ack_alarm"};
  return names;
}

std::string owner_hint(const std::string& command) {
  if (command.rfind("mirror", 0) == 0) return "lmt-mirror-controller";
  return command == "track" || command.rfind("pointing-", 0) == 0 ? "lmt-ephemeris" : "lmt-axis-controller";
}

std::vector<std::string> owner_identities(const std::string& command) {
  std::string own = owner_hint(command).substr(4);  // lmt-axis-controller -> axis-controller
  if (own == "ephemeris") return {own};
  return {own, "drive"};  // lmt-drive holds both controllers under one identity (deploy/pki.sh)
}

namespace {

const std::vector<std::string> kGlobalFlags = {"domain",    "mount-id", "json",     "timeout", "command-id",
                                               "log-level", "keystore", "identity", "no-wait", "operator"};

/// The whole word must be a finite number (JSON cannot carry NaN or infinity).
double strict_number(const CommandLine& cli, const std::string& flag) {
  const std::string v = *cli.str(flag);
  std::string_view s = v;
  if (s.size() > 1 && s[0] == '+' && s[1] != '+' && s[1] != '-') s.remove_prefix(1);  // from_chars takes no '+'
  double x = 0;
  const auto [p, ec] = std::from_chars(s.data(), s.data() + s.size(), x);
  if (s.empty() || ec != std::errc() || p != s.data() + s.size())
    throw ConfigError("--" + flag + ": '" + v + "' is not a number" +
                      std::string(ec == std::errc::result_out_of_range ? " (out of the range of a double)" : ""));
  if (!std::isfinite(x)) throw ConfigError("--" + flag + ": '" + v + "' is not a finite number");
  return x;
}

}  // namespace

std::vector<CommandLine::Flag> all_flags() {
  return {{"domain", "N", "DDS domain id, 0..230 (default 0)"},
          {"mount-id", "ID", "telescope key (default lmt1)"},
          {"json", "", "JSON output", false},
          {"timeout", "S", "seconds (default 5)"},
          {"no-wait", "", "a long command: return at IN_PROGRESS", false},
          {"command-id", "ID", "command id"},
          {"log-level", "L", "log level (default warn)"},
          {"keystore", "DIR", "DDS Security keystore"},
          {"identity", "NAME", "DDS Security identity"},
          {"operator", "NAME", "who commands (default the login name)"},
          {"watch", "", "status: print once per second", false},
          {"all", "", "status: every mount on the domain, one row each", false},
          {"star", "NAME", "track: catalogue star"},
          {"body", "NAME", "track: moon, mercury, venus, mars, jupiter, saturn, uranus or neptune"},
          {"ra", "RA", "track: right ascension, 10h08m22.3s, 10:08:22.3 or degrees"},
          {"dec", "DEC", "track: declination, +11d58m02s, +11:58:02 or degrees"},
          {"frame", "F", "track: icrs (default) or apparent (JNow)"},
          {"duration", "S", "track: seconds"},
          {"az", "DEG", "slew: azimuth"},
          {"alt", "DEG", "slew: altitude"},
          {"daz", "ARCSEC", "offset: azimuth"},
          {"dalt", "ARCSEC", "offset: altitude"},
          {"out", "FILE", "pointing add: the observations' CSV (appended; made with its header)"},
          {"sigma", "ARCSEC", "pointing add: the centring's uncertainty, (0, 3600] (default 1)"},
          {"rate", "R", "guide, jog: times the sidereal rate (guide (0, 1], default 0.5; jog (0, 64], default 8)"}};
}

Options read_options(const CommandLine& cli) {
  Options o;
  o.domain = static_cast<int>(cli.integer("domain", 0, 230, 0));
  o.mount_id = cli.str("mount-id", "lmt1");
  if (o.mount_id.empty() || o.mount_id.size() > 64) throw ConfigError("--mount-id: 1 to 64 characters");
  o.json = cli.flag("json");
  if (cli.has("timeout")) {
    o.timeout_s = strict_number(cli, "timeout");
    o.timeout_given = true;
    if (!(o.timeout_s > 0) || !(o.timeout_s <= 86400))
      throw ConfigError("--timeout: '" + *cli.str("timeout") + "' is not a number of seconds in (0, 86400]");
  }
  if (auto id = cli.str("command-id")) {
    if (id->empty()) throw ConfigError("--command-id: must not be empty");
    o.command_id = *id;
  }
  o.no_wait = cli.flag("no-wait");
  o.log_level = cli.str("log-level", "warn");
  o.keystore = cli.str("keystore");
  o.identity = cli.str("identity");
  if (auto name = cli.str("operator")) {
    check_operator_name(*name, "--operator");
    o.operator_name = *name;
  } else {
    o.operator_name = login_name();
  }
  return o;
}

void check_operator_name(const std::string& name, const std::string& field) {
  if (!valid_operator_name(name))
    throw ConfigError(field + ": '" + bounded(name, 80) +
                      "' is not an operator's name: 1 to 64 characters of A-Z a-z 0-9 . _ @ -");
}

std::string login_name() {
  // The password database's name of the effective user (what `id -un` prints), else $LOGNAME or
  // $USER; an unnamed user (a container's uid without an entry) is "uid<N>".
  std::string name;
  if (const passwd* pw = ::getpwuid(::geteuid()); pw != nullptr && pw->pw_name != nullptr) name = pw->pw_name;
  for (const char* var : {"LOGNAME", "USER"})
    if (name.empty())
      if (const char* v = std::getenv(var)) name = v;
  try {
    check_operator_name(name, "login name");
  } catch (const ConfigError&) {
    name = "uid" + std::to_string(::geteuid());
  }
  return name;
}

namespace {
/// The target of `track` and `pointing sync`: --star, --body, or --ra and --dec with --frame.
Plan target_plan(const CommandLine& cli, const std::string& what, std::optional<double> duration) {
  const bool star = cli.has("star"), body = cli.has("body"), ra = cli.has("ra"), dec = cli.has("dec");
  if (star + body + (ra || dec) > 1)
    throw ConfigError(what + ": give one of --star NAME, --body NAME or --ra RA --dec DEC, not more");
  if (cli.has("frame") && !(ra || dec))
    throw ConfigError("--frame: the frame of --ra and --dec; --star and --body have none");
  if (star) return build::track_star(*cli.str("star"), duration);
  // The ephemeris names the bodies it knows when it refuses one.
  if (body) return build::track_body(*cli.str("body"), duration);
  if (ra && dec) {
    // Parsed here (astro/coordinates), so that a bad form is refused naming the flag, nothing sent.
    const double ra_deg = astro::parse_ra(*cli.str("ra"), "--ra");
    const double dec_deg = astro::parse_dec(*cli.str("dec"), "--dec");
    const astro::Frame frame =
        cli.has("frame") ? astro::frame_from_string(*cli.str("frame"), "--frame") : astro::Frame::icrs;
    return build::track_radec(ra_deg, dec_deg, duration, frame);
  }
  if (ra || dec)
    throw ConfigError(what + ": --" + (ra ? "ra" : "dec") + " needs --" + (ra ? "dec" : "ra") + " too");
  throw ConfigError(what + ": needs --star NAME, --body NAME or --ra RA --dec DEC");
}

/// `pointing load FILE`: the model checked here whole (astro::PointingModel::load: at most 64 KiB,
/// every field), then its JSON object sent as written; the daemon checks it again.
OJson read_model_file(const std::string& path) {
  astro::PointingModel::load(path);  // ConfigError naming the file and the field
  std::ifstream in(path);
  std::stringstream text;
  text << in.rdbuf();
  return OJson::parse(text.str());
}
}  // namespace

/// Checks the command, its words and flags, and builds its JSON arguments.
Plan make_plan(const CommandLine& cli) {
  const auto& words = cli.positional();
  if (words.empty()) throw ConfigError("no command given");
  Plan plan;
  plan.command = words[0];
  const auto& c = plan.command;

  std::vector<std::string> own_flags;
  std::size_t n_words = 1;
  if (c == "status") own_flags = {"watch", "all"};
  else if (c == "events") own_flags = {"watch"};
  else if (c == "track") own_flags = {"star", "body", "ra", "dec", "frame", "duration"};
  else if (c == "slew") own_flags = {"az", "alt"};
  else if (c == "controller") n_words = 2;
  else if (c == "gains") n_words = 3;
  else if (c == "wait") n_words = 2;
  else if (c == "mirror") n_words = words.size() >= 2 && words[1] == "focal-length" ? 3 : 2;
  else if (c == "offset") own_flags = {"daz", "dalt"};
  else if (c == "plan") n_words = 2;
  else if (c == "ack-alarm") n_words = 3;
  else if (c == "guide" || c == "jog") {
    n_words = 3;
    own_flags = {"rate"};
  }
  else if (c == "pointing") {
    const std::string what = words.size() >= 2 ? words[1] : "";
    n_words = what == "load" ? 3 : 2;
    if (what == "add") own_flags = {"out", "sigma"};
    if (what == "sync") own_flags = {"star", "body", "ra", "dec", "frame"};
  }
  else if (c != "stop" && c != "estop" && c != "reset" && c != "park" && c != "unpark")
    throw ConfigError("unknown command '" + c + "'");

  for (const auto& f : all_flags()) {
    const bool allowed = std::find(kGlobalFlags.begin(), kGlobalFlags.end(), f.name) != kGlobalFlags.end() ||
                         std::find(own_flags.begin(), own_flags.end(), f.name) != own_flags.end();
    if (!allowed && cli.has(f.name)) throw ConfigError("--" + f.name + " is not a flag of '" + c + "'");
  }
  if (words.size() < n_words) {
    const std::string laws = "a law: " + control::controller_names_text();
    const char* what = c == "controller" ? laws.c_str()
                       : c == "gains"    ? "a law and a JSON object: gains NAME JSON"
                       : c == "mirror"   ? "focal-length METRES, or stop"
                       : c == "pointing" ? "what to do: add, load MODEL.json or sync"
                       : c == "guide" || c == "jog" ? "a direction and milliseconds: north|south|east|west MS"
                       : c == "plan" ? "the plan's file: plan FILE.json"
                       : c == "ack-alarm" ? "the alarm's source and code: ack-alarm SOURCE CODE"
                                         : "what to wait for: on-target";
    throw ConfigError("'" + c + "' needs " + what);
  }
  if (words.size() > n_words) throw ConfigError("'" + c + "': unexpected word '" + words[n_words] + "'");

  if (c == "status" || c == "events") {
    plan.watch = cli.flag("watch");
    plan.all = c == "status" && cli.flag("all");
    if (plan.all && cli.has("mount-id")) throw ConfigError("status --all: every mount is shown; --mount-id does not apply");
  } else if (c == "ack-alarm") {
    plan = build::ack_alarm(words[1], words[2]);  // the owner checks that it is listed
  } else if (c == "plan") {
    check_plan_arguments(NightPlan::load(words[1]));  // checked whole before anything is sent
    plan.command = "night-plan";
    plan.args = {{"file", words[1]}};
  } else if (c == "wait") {
    if (words[1] != "on-target") throw ConfigError("wait: '" + words[1] + "' is not one of: on-target");
  } else if (c == "track") {
    const std::optional<double> duration =
        cli.has("duration") ? std::optional<double>(strict_number(cli, "duration")) : std::nullopt;
    plan = target_plan(cli, "track", duration);
  } else if (c == "slew") {
    if (!cli.has("az") || !cli.has("alt")) throw ConfigError("slew: needs --az DEG and --alt DEG");
    plan = build::slew(strict_number(cli, "az"), strict_number(cli, "alt"));
  } else if (c == "pointing" && words[1] == "load") {
    plan.command = "pointing-load";
    plan.args["model"] = read_model_file(words[2]);
  } else if (c == "pointing" && words[1] == "sync") {
    plan = target_plan(cli, "pointing sync", std::nullopt);
    plan.command = "pointing-sync";
  } else if (c == "pointing") {
    if (words[1] != "add") throw ConfigError("pointing: '" + words[1] + "' is not one of: add, load, sync");
    const auto out = cli.str("out");
    if (!out || out->empty()) throw ConfigError("pointing add: needs --out OBS.csv");
    double sigma = 1.0;
    if (cli.has("sigma")) {
      sigma = strict_number(cli, "sigma");
      if (!(sigma > 0 && sigma <= 3600)) throw ConfigError("--sigma: " + format_number(sigma) + " is outside (0, 3600]");
    }
    plan.command = "pointing-add";
    plan.args = {{"out", *out}, {"sigma_arcsec", sigma}};
  } else if (c == "guide" || c == "jog") {
    const std::string& w = words[2];
    char* end = nullptr;
    const double ms = std::strtod(w.c_str(), &end);
    if (w.empty() || end != w.c_str() + w.size() || !std::isfinite(ms))
      throw ConfigError(c + ": '" + w + "' is not a number of milliseconds");
    const std::optional<double> rate = cli.has("rate") ? std::optional<double>(strict_number(cli, "rate")) : std::nullopt;
    plan = build::guide(c, words[1], ms, rate);  // the owner checks the direction and the ranges
  } else if (c == "offset") {
    if (!cli.has("daz") || !cli.has("dalt")) throw ConfigError("offset: needs --daz ARCSEC and --dalt ARCSEC");
    plan = build::offset(strict_number(cli, "daz"), strict_number(cli, "dalt"));
  } else if (c == "mirror") {
    if (words[1] == "focal-length") {
      const std::string& w = words[2];
      char* end = nullptr;
      const double f = std::strtod(w.c_str(), &end);
      if (w.empty() || end != w.c_str() + w.size()) throw ConfigError("mirror focal-length: '" + w + "' is not a number");
      if (!std::isfinite(f)) throw ConfigError("mirror focal-length: '" + w + "' is not a finite number");
      plan = build::mirror_focal_length(f);  // the owner checks the range (> 0, within the drive's rate)
    } else if (words[1] == "stop") {
      plan.command = "mirror-stop";
    } else {
      throw ConfigError("mirror: '" + words[1] + "' is not one of: focal-length, stop");
    }
  } else if (c == "controller") {
    plan = build::controller(words[1]);  // the owner validates the name
  } else if (c == "gains") {
    if (words[1].empty()) throw ConfigError("gains: the law's name is empty");
    OJson gains;
    try {
      gains = OJson::parse(words[2]);
    } catch (const OJson::parse_error& e) {
      throw ConfigError("gains: the JSON for '" + words[1] + "' does not parse: " + e.what());
    }
    if (!gains.is_object())
      throw ConfigError("gains: the JSON for '" + words[1] + "' must be an object, e.g. '{\"kp\": [1, 2]}', not " +
                        std::string(gains.type_name()));
    plan.args["controller"] = words[1];
    plan.args["gains"] = std::move(gains);
  }
  return plan;
}

namespace build {
namespace {
double finite(double x, const char* what) {
  if (!std::isfinite(x)) throw ConfigError(std::string(what) + ": not a finite number");
  return x;
}
Plan with_duration(Plan p, std::optional<double> duration_s) {
  if (duration_s) p.args["duration_s"] = finite(*duration_s, "track.duration_s");
  return p;
}
}  // namespace

Plan track_star(const std::string& star, std::optional<double> duration_s) {
  Plan p{"track"};
  p.args["star"] = star;
  return with_duration(std::move(p), duration_s);
}
Plan track_body(const std::string& body, std::optional<double> duration_s) {
  Plan p{"track"};
  p.args["body"] = body;
  return with_duration(std::move(p), duration_s);
}
Plan track_radec(double ra_deg, double dec_deg, std::optional<double> duration_s, astro::Frame frame) {
  Plan p{"track"};
  p.args["ra_deg"] = finite(ra_deg, "track.ra_deg");
  p.args["dec_deg"] = finite(dec_deg, "track.dec_deg");
  if (frame != astro::Frame::icrs) p.args["frame"] = astro::to_string(frame);
  return with_duration(std::move(p), duration_s);
}
Plan pointing_sync(double ra_deg, double dec_deg, astro::Frame frame) {
  Plan p = track_radec(ra_deg, dec_deg, std::nullopt, frame);
  p.command = "pointing-sync";
  return p;
}
Plan guide(const std::string& name, const std::string& direction, double duration_ms, std::optional<double> rate) {
  Plan p{name};
  p.args["direction"] = direction;
  p.args["duration_ms"] = finite(duration_ms, (name + ".duration_ms").c_str());
  if (rate) p.args["rate"] = finite(*rate, (name + ".rate").c_str());
  return p;
}
Plan slew(double az_deg, double alt_deg) {
  Plan p{"slew"};
  p.args["az_deg"] = finite(az_deg, "slew.az_deg");
  p.args["alt_deg"] = finite(alt_deg, "slew.alt_deg");
  return p;
}
Plan offset(double daz_arcsec, double dalt_arcsec) {
  Plan p{"offset"};
  p.args["daz_arcsec"] = finite(daz_arcsec, "offset.daz_arcsec");
  p.args["dalt_arcsec"] = finite(dalt_arcsec, "offset.dalt_arcsec");
  return p;
}
Plan mirror_focal_length(double focal_length_m) {
  Plan p{"mirror-focal-length"};
  p.args["focal_length_m"] = finite(focal_length_m, "mirror-focal-length.focal_length_m");
  return p;
}
Plan controller(const std::string& law) {
  if (law.empty()) throw ConfigError("controller: the law's name is empty");
  Plan p{"controller"};
  p.args["controller"] = law;
  return p;
}
Plan ack_alarm(const std::string& source, const std::string& code) {
  if (source.empty() || code.empty()) throw ConfigError("ack-alarm: needs the alarm's SOURCE and CODE");
  Plan p{"ack_alarm"};
  p.args["source"] = source;
  p.args["code"] = code;
  return p;
}
Plan bare(const std::string& command) { return Plan{command}; }
}  // namespace build

Invocation parse_invocation(int argc, char** argv) {
  CommandLine cli("lmtctl", "The LMT operator client.", all_flags());
  cli.parse(argc, argv);
  Invocation inv;
  if (cli.help_requested()) {
    inv.help = true;
    return inv;
  }
  inv.options = read_options(cli);
  inv.plan = make_plan(cli);
  return inv;
}

Invocation parse_invocation(const std::vector<std::string>& words) {
  std::vector<std::string> w = words;
  w.insert(w.begin(), "lmtctl");
  std::vector<char*> argv;
  for (auto& s : w) argv.push_back(s.data());
  return parse_invocation(static_cast<int>(argv.size()), argv.data());
}

}  // namespace lmt::client
