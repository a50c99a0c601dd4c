// lmtctl without DDS (common/client): the command line becomes the command name and JSON arguments
// OperatorCommand carries, or a ConfigError naming the flag or word; and what lmtctl prints, as
// text and as --json, from the samples' views.
#include <gtest/gtest.h>

#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <cmath>
#include <random>
#include <set>
#include <string>
#include <vector>

#include "client/command.hpp"
#include "telemetry/sample_json.hpp"
#include "telemetry/schema.hpp"
#include "control/controller.hpp"
#include "client/format.hpp"
#include "bus/codec.hpp"
#include "client/pointing_obs.hpp"
#include "client/samples.hpp"
#include "bus/bus.hpp"

namespace {

using namespace lmt;
using namespace lmt::client;
using namespace lmt::bus;
namespace fs = std::filesystem;

bus::CommandAck ack(int state, std::string owner, std::string reason, double expected_duration_s) {
  bus::CommandAck a;
  a.state = state;
  a.owner = std::move(owner);
  a.reason = std::move(reason);
  a.expected_duration_s = expected_duration_s;
  return a;
}

Invocation parse(const std::vector<std::string>& words) { return parse_invocation(words); }
Plan plan(const std::vector<std::string>& words) { return parse(words).plan; }

/// The ConfigError's message of a command line that must be refused.
std::string refusal(const std::vector<std::string>& words) {
  try {
    parse(words);
  } catch (const ConfigError& e) {
    return e.what();
  }
  std::string line;
  for (const auto& w : words) line += w + " ";
  ADD_FAILURE() << "accepted: " << line;
  return {};
}

// ---- command building ---------------------------------------------------------------------

TEST(LmtctlCommand, EachCommandBecomesItsNameAndJsonArguments) {
  struct Case {
    std::vector<std::string> words;
    std::string command;
    std::string args;
  };
  const std::vector<Case> cases = {
      {{"status"}, "status", "{}"},
      {{"events"}, "events", "{}"},
      {{"wait", "on-target"}, "wait", "{}"},
      {{"track", "--star", "Regulus"}, "track", R"({"star":"Regulus"})"},
      {{"track", "--star", "Regulus", "--duration", "60"}, "track", R"({"star":"Regulus","duration_s":60.0})"},
      {{"track", "--ra", "152.0929", "--dec", "+11.967"}, "track", R"({"ra_deg":152.0929,"dec_deg":11.967})"},
      {{"track", "--ra", "10h", "--dec", "-0d30m"}, "track", R"({"ra_deg":150.0,"dec_deg":-0.5})"},
      {{"track", "--ra", "10:00", "--dec", "-00:30:00", "--frame", "apparent"}, "track",
       R"({"ra_deg":150.0,"dec_deg":-0.5,"frame":"apparent"})"},
      {{"track", "--ra", "10 00 00", "--dec", "-0.5", "--frame", "ICRS", "--duration", "60"}, "track",
       R"({"ra_deg":150.0,"dec_deg":-0.5,"duration_s":60.0})"},
      {{"track", "--body", "jupiter", "--duration", "600"}, "track", R"({"body":"jupiter","duration_s":600.0})"},
      {{"track", "--body", "pluto"}, "track", R"({"body":"pluto"})"},  // the ephemeris refuses, naming the bodies
      {{"slew", "--az", "10", "--alt", "45.5"}, "slew", R"({"az_deg":10.0,"alt_deg":45.5})"},
      {{"offset", "--daz", "20", "--dalt", "-10"}, "offset", R"({"daz_arcsec":20.0,"dalt_arcsec":-10.0})"},
      {{"controller", "idc"}, "controller", R"({"controller":"idc"})"},
      {{"controller", "no-such-law"}, "controller", R"({"controller":"no-such-law"})"},  // the owner decides
      {{"gains", "idc", R"({"omega_rad_s": [4, 4]})"}, "gains", R"({"controller":"idc","gains":{"omega_rad_s":[4,4]}})"},
      {{"mirror", "focal-length", "1.2"}, "mirror-focal-length", R"({"focal_length_m":1.2})"},
      {{"mirror", "focal-length", "-1"}, "mirror-focal-length", R"({"focal_length_m":-1.0})"},  // the owner refuses
      {{"mirror", "stop"}, "mirror-stop", "{}"},
      {{"stop"}, "stop", "{}"},
      {{"estop"}, "estop", "{}"},
      {{"reset"}, "reset", "{}"},
      {{"park"}, "park", "{}"},
      {{"unpark"}, "unpark", "{}"},
  };
  for (const auto& c : cases) {
    const Plan p = plan(c.words);
    EXPECT_EQ(p.command, c.command) << c.words[0];
    EXPECT_EQ(p.args.dump(), c.args) << c.words[0];
    EXPECT_FALSE(p.watch);
  }
  EXPECT_TRUE(plan({"status", "--watch"}).watch);
  EXPECT_TRUE(plan({"events", "--watch"}).watch);
  EXPECT_TRUE(plan({"status", "--all"}).all);
  EXPECT_TRUE(plan({"status", "--all", "--watch"}).watch);
  EXPECT_FALSE(plan({"status"}).all);
}

TEST(LmtctlCommand, GlobalFlagsGoAnywhereAndHaveDefaults) {
  const Invocation d = parse({"status"});
  EXPECT_EQ(d.options.domain, 0);
  EXPECT_EQ(d.options.mount_id, "lmt1");
  EXPECT_FALSE(d.options.json);
  EXPECT_EQ(d.options.timeout_s, 5.0);
  EXPECT_FALSE(d.options.command_id);
  EXPECT_EQ(d.options.log_level, "warn");
  const Invocation o =
      parse({"--domain", "7", "slew", "--json", "--az", "1", "--mount-id", "lmt2", "--alt", "2", "--timeout", "2.5",
             "--command-id", "abc", "--log-level", "debug"});
  EXPECT_EQ(o.options.domain, 7);
  EXPECT_EQ(o.options.mount_id, "lmt2");
  EXPECT_TRUE(o.options.json);
  EXPECT_EQ(o.options.timeout_s, 2.5);
  EXPECT_EQ(o.options.command_id.value_or(""), "abc");
  EXPECT_EQ(o.options.log_level, "debug");
  EXPECT_EQ(o.plan.command, "slew");
  EXPECT_TRUE(parse({"--help"}).help);
  // --timeout given or not (wait on-target: the ETA unless it is given); --no-wait
  EXPECT_FALSE(d.options.timeout_given);
  EXPECT_TRUE(o.options.timeout_given);
  EXPECT_FALSE(d.options.no_wait);
  EXPECT_TRUE(parse({"mirror", "focal-length", "1.0", "--no-wait"}).options.no_wait);
  EXPECT_TRUE(parse({"--no-wait", "track", "--star", "Vega"}).options.no_wait);
}

TEST(LmtctlCommand, BadCommandLinesAreRefusedNamingTheFlagOrWord) {
  const std::vector<std::pair<std::vector<std::string>, std::string>> cases = {
      {{}, "no command given"},
      {{"fly"}, "unknown command 'fly'"},
      {{"track", "--az", "1", "--star", "Vega"}, "--az is not a flag of 'track'"},
      {{"stop", "--watch"}, "--watch is not a flag of 'stop'"},
      {{"stop", "now"}, "'stop': unexpected word 'now'"},
      {{"controller"}, "'controller' needs a law: tida-pbc, idc, nbc-stsm, tida-pbc-i, idc-i, nbc-stsm-d"},
      {{"controller", ""}, "controller: the law's name is empty"},
      {{"gains", "idc"}, "'gains' needs a law and a JSON object"},
      {{"gains", "idc", "{"}, "gains: the JSON for 'idc' does not parse"},
      {{"gains", "idc", "[1, 2]"}, "gains: the JSON for 'idc' must be an object"},
      {{"wait"}, "'wait' needs what to wait for: on-target"},
      {{"wait", "forever"}, "wait: 'forever' is not one of: on-target"},
      {{"mirror"}, "'mirror' needs focal-length METRES, or stop"},
      {{"mirror", "spin"}, "mirror: 'spin' is not one of: focal-length, stop"},
      {{"mirror", "focal-length", "1m"}, "mirror focal-length: '1m' is not a number"},
      {{"mirror", "focal-length", "inf"}, "mirror focal-length: 'inf' is not a finite number"},
      {{"track"}, "track: needs --star NAME, --body NAME or --ra RA --dec DEC"},
      {{"track", "--star", "Vega", "--ra", "1"}, "not more"},
      {{"track", "--body", "moon", "--star", "Vega"}, "not more"},
      {{"track", "--ra", "1"}, "track: --ra needs --dec too"},
      {{"track", "--dec", "1"}, "track: --dec needs --ra too"},
      {{"track", "--ra", "nan", "--dec", "1"}, "--ra: 'nan' is not a right ascension: expected a digit at 'nan'"},
      {{"track", "--ra", "1e999", "--dec", "1"}, "--ra: '1e999' is not a right ascension: out of the range of a double"},
      {{"track", "--ra", "12abc", "--dec", "1"}, "--ra: '12abc' is not a right ascension: unexpected 'abc'"},
      {{"track", "--ra", "++1", "--dec", "1"}, "--ra: '++1' is not a right ascension: a right ascension has no sign"},
      {{"track", "--ra", "400", "--dec", "1"}, "--ra: '400' is not a right ascension: 400 degrees is not in 0 <= deg < 360"},
      {{"track", "--ra", "24h", "--dec", "1"}, "--ra: '24h' is not a right ascension: hours 24 are not < 24; accepted: "},
      {{"track", "--ra", "10h08m22.3s", "--dec", "+11d60m"}, "--dec: '+11d60m' is not a declination: minutes 60"},
      {{"track", "--ra", "1", "--dec", "-95"}, "--dec: '-95' is not a declination: -95 degrees is not in -90 <= deg <= 90"},
      {{"track", "--ra", "1", "--dec", "2", "--frame", "fk5"}, "--frame: 'fk5' is not one of: icrs, apparent (or jnow)"},
      {{"track", "--star", "Vega", "--frame", "apparent"}, "--frame: the frame of --ra and --dec"},
      {{"slew", "--az", "1", "--alt", "2", "--frame", "icrs"}, "--frame is not a flag of 'slew'"},
      {{"track", "--star", "Vega", "--duration", "x"}, "--duration: 'x' is not a number"},
      {{"slew", "--az", "1"}, "slew: needs --az DEG and --alt DEG"},
      {{"offset", "--dalt", "1"}, "offset: needs --daz ARCSEC and --dalt ARCSEC"},
      {{"--timeout", "0", "status"}, "--timeout: '0' is not a number of seconds in (0, 86400]"},
      {{"--timeout", "86401", "status"}, "--timeout: '86401' is not a number of seconds in (0, 86400]"},
      {{"--domain", "231", "status"}, "--domain"},
      {{"--mount-id", "", "status"}, "--mount-id: 1 to 64 characters"},
      {{"--command-id", "", "status"}, "--command-id: must not be empty"},
      {{"--mount-id", "lmt2", "status", "--all"}, "status --all: every mount is shown; --mount-id does not apply"},
      {{"events", "--all"}, "--all is not a flag of 'events'"},
  };
  for (const auto& [words, needle] : cases) {
    const std::string what = refusal(words);
    EXPECT_NE(what.find(needle), std::string::npos) << "'" << what << "' lacks '" << needle << "'";
  }
}

TEST(LmtctlCommand, EveryNumberThatIsAcceptedIsTheFiniteNumberWritten) {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(-1e6, 1e6);
  for (int i = 0; i < 500; ++i) {
    const double az = u(rng), alt = u(rng);
    const std::string a = format_number(az, 17), b = format_number(alt, 17);
    const Plan p = plan({"slew", "--az", a, "--alt", b});
    EXPECT_EQ(p.args["az_deg"].get<double>(), std::stod(a));
    EXPECT_EQ(p.args["alt_deg"].get<double>(), std::stod(b));
  }
}

TEST(LmtctlCommand, TheHelpNamesEveryLaw) {
  const std::string help = lmt::client::kUsage;
  const auto named = [&](const std::string& w) {  // as a whole word
    for (std::size_t at = help.find(w); at != std::string::npos; at = help.find(w, at + 1)) {
      const char after = at + w.size() < help.size() ? help[at + w.size()] : ' ';
      if (at > 0 && help[at - 1] == ' ' && (after == ' ' || after == ',' || after == '\n')) return true;
    }
    return false;
  };
  for (const auto& law : lmt::control::controller_names()) EXPECT_TRUE(named(law)) << law << " in:\n" << help;
}

TEST(LmtctlCommand, OwnerHints) {
  EXPECT_EQ(owner_hint("track"), "lmt-ephemeris");
  EXPECT_EQ(owner_hint("mirror-stop"), "lmt-mirror-controller");
  EXPECT_EQ(owner_hint("slew"), "lmt-axis-controller");
  // Secured, the identities that may own each: the co-located drive holds both controllers.
  using V = std::vector<std::string>;
  EXPECT_EQ(lmt::client::owner_identities("track"), V{"ephemeris"});
  EXPECT_EQ(lmt::client::owner_identities("pointing-sync"), V{"ephemeris"});
  EXPECT_EQ(lmt::client::owner_identities("slew"), (V{"axis-controller", "drive"}));
  EXPECT_EQ(lmt::client::owner_identities("mirror-stop"), (V{"mirror-controller", "drive"}));
}

// ---- output -------------------------------------------------------------------------------

TimeNs t0() { return parse_utc_iso8601("2023-03-02T04:00:00Z"); }

Snapshot tracking_snapshot() {
  Snapshot m;
  bus::ControllerStatus s;
  s.t_ns = t0() + 500'000'000;
  s.mode = kModeTracking;
  s.controller = "idc";
  s.target = "Regulus";
  s.q[0] = 0.1;
  s.q[1] = 0.2;
  s.ref[0] = -0.1;  // an unwrapped azimuth: printed in [0, 360)
  s.ref[1] = 0.5;
  s.err_arcsec[0] = 0.0012;
  s.err_arcsec[1] = -0.0034;
  s.on_target = true;
  s.steps = 1500;
  s.switches = 2;
  m.status = s;
  bus::AxisState a;
  a.t_ns = t0() + 1'500'000'000;
  a.seq = 1500;
  a.q[0] = 1.0;
  a.q[1] = 0.5;
  a.qd[0] = 1e-4;
  a.deadline_misses = 3;
  a.latency_us_p50 = 190.25;
  a.latency_us_p99 = 425.5;
  a.latency_us_p999 = 601.0;
  a.latency_us_max = 1250.5;
  a.commands_received = 1499;
  m.axis = a;
  m.clock = bus::SimClock{"", a.t_ns, 1500, 0.001};
  m.status_age_s = 0.12345;
  return m;
}

TEST(LmtctlFormat, StatusJsonHasTheDocumentedFieldsInOrderFromTheRightSamples) {
  const OJson j = status_json(tracking_snapshot(), "lmt1");
  std::vector<std::string> keys;
  for (auto it = j.begin(); it != j.end(); ++it) keys.push_back(it.key());
  const std::vector<std::string> documented = {
      "mount_id", "t_s",     "utc",    "mode",          "controller", "target",   "q_deg",
      "qd_deg_s", "ref_deg", "err_arcsec", "on_target", "parked",     "estop",    "offset_arcsec", "guide_arcsec",
      "eta_s",    "motion_command", "track_id",
      "fault",    "fault_reason", "fault_code", "loop", "braked",     "controller_steps", "switches", "status_utc",
      "status_age_s", "recording", "recorders", "recorders_evicted", "mirror", "mirror_age_s", "sky", "alarms"};
  EXPECT_EQ(keys, documented);
  EXPECT_DOUBLE_EQ(j["t_s"].get<double>(), 1.5);
  EXPECT_EQ(j["utc"], "2023-03-02T04:00:01.500Z");
  EXPECT_EQ(j["mode"], "TRACKING");
  EXPECT_NEAR(j["q_deg"][0].get<double>(), 1.0 * 180 / M_PI, 1e-12);  // the plant's q, not the status's
  EXPECT_NEAR(j["ref_deg"][0].get<double>(), 360 - 0.1 * 180 / M_PI, 1e-12);
  EXPECT_EQ(j["on_target"], true);
  EXPECT_EQ(j["fault"], false);
  EXPECT_EQ(j["fault_reason"], "");
  EXPECT_EQ(j["loop"]["steps"], 1500);
  EXPECT_EQ(j["loop"]["deadline_misses"], 3);
  EXPECT_EQ(j["loop"]["latency_us_p999"], 601.0);
  EXPECT_EQ(j["loop"]["latency_us_max"], 1250.5);
  EXPECT_EQ(j["fault_code"], "NONE");
  EXPECT_EQ(j["braked"], false);
  EXPECT_EQ(j["status_utc"], "2023-03-02T04:00:00.500Z");
  EXPECT_DOUBLE_EQ(j["status_age_s"].get<double>(), 0.123);
  EXPECT_TRUE(j["mirror"].is_null());
  EXPECT_EQ(j["mirror_age_s"], 0.0);
  EXPECT_NE(status_text(tracking_snapshot(), "lmt1").find("mirror: no MirrorStatus heard for 0.0 s"), std::string::npos);
  EXPECT_EQ(j["recording"], "NONE");  // no recorder heard
  EXPECT_EQ(j["recorders"], OJson::array());
  EXPECT_TRUE(j["sky"].is_null());
  EXPECT_NE(status_text(tracking_snapshot(), "lmt1").find("sky: no SkyReadout heard (is lmt-ephemeris running?)"),
            std::string::npos);
}

// The sky readout (issue 28 item 2's names): "sky" in --json, lines for a person, the target's
// place and the on-sky error only with a target, airmass null below the horizon.
TEST(LmtctlFormat, StatusShowsTheSkyReadoutWithTheDocumentedNames) {
  Snapshot m = tracking_snapshot();
  bus::SkyReadout v;
  v.t_ns = 1677729601500000000;
  v.az_deg = 120.25, v.alt_deg = 55.5, v.ra_icrs_deg = 152.09, v.dec_icrs_deg = 11.967, v.ra_app_deg = 152.41;
  v.dec_app_deg = 11.85, v.ha_deg = -20.5, v.lst_deg = 131.91, v.airmass = 1.2127, v.parallactic_deg = -33.25;
  v.has_target = true, v.target = "Regulus", v.target_ra_icrs_deg = 152.0930, v.target_dec_icrs_deg = 11.9672;
  v.on_sky_error_arcsec = 0.0125, v.pointing_model = "none", v.atmosphere = "site.json's standard atmosphere";
  m.sky = v;
  m.sky_age_s = 0.25;
  OJson j = status_json(m, "lmt1");
  for (const char* k : {"ra_icrs_deg", "dec_icrs_deg", "ra_app_deg", "dec_app_deg", "ha_deg", "lst_deg", "airmass",
                        "parallactic_deg", "on_sky_error_arcsec", "az_deg", "alt_deg", "target", "pointing_model",
                        "atmosphere", "utc", "age_s"})
    EXPECT_TRUE(j["sky"].contains(k)) << k;
  EXPECT_EQ(j["sky"]["ra_icrs_deg"], 152.09);
  EXPECT_EQ(j["sky"]["airmass"], 1.2127);
  EXPECT_EQ(j["sky"]["on_sky_error_arcsec"], 0.0125);
  EXPECT_EQ(j["sky"]["target"]["name"], "Regulus");
  EXPECT_EQ(j["sky"]["utc"], "2023-03-02T04:00:01.500Z");
  std::string t = status_text(m, "lmt1");
  EXPECT_NE(t.find("sky: RA 10h08m21.60s Dec +11d58m01.2s (ICRS)"), std::string::npos) << t;
  EXPECT_NE(t.find("hour angle -1.3667 h, LST 8.7940 h, airmass 1.213, parallactic angle -33.25 deg"), std::string::npos)
      << t;
  EXPECT_NE(t.find("target Regulus at RA 10h08m22.32s Dec +11d58m01.9s (ICRS); on-sky error 0.013\""), std::string::npos)
      << t;
  m.sky->has_target = false;
  m.sky->airmass = -1;
  j = status_json(m, "lmt1");
  EXPECT_TRUE(j["sky"]["target"].is_null());
  EXPECT_TRUE(j["sky"]["on_sky_error_arcsec"].is_null());
  EXPECT_TRUE(j["sky"]["airmass"].is_null());
  t = status_text(m, "lmt1");
  EXPECT_NE(t.find("below the horizon"), std::string::npos) << t;
  EXPECT_EQ(t.find("sky: target"), std::string::npos) << t;
}

TEST(LmtctlFormat, StatusShowsEachRecorderAndTheWorstOfThemAndSaysWhenNoneIsHeard) {
  Snapshot m = tracking_snapshot();
  std::string t = status_text(m, "lmt1");
  EXPECT_NE(t.find("recorder: NONE heard on the domain: nothing is being recorded"), std::string::npos) << t;

  bus::RecorderHealth r;
  r.name = "lmt-telemetry@h";
  r.rows_per_s = 5030.4;
  r.lag_s = 0.0123;
  r.disk_free_bytes = 3ull << 30;
  r.file = "/run/telemetry/lmt-x-001.db";
  r.file_bytes = 1ull << 29;
  r.files = 2;
  r.age_s = 0.4;
  m.recorders = {r};
  OJson j = status_json(m, "lmt1");
  EXPECT_EQ(j["recording"], "RECORDING");
  ASSERT_EQ(j["recorders"].size(), 1u);
  EXPECT_EQ(j["recorders"][0]["recorder"], "lmt-telemetry@h");
  EXPECT_EQ(j["recorders"][0]["state"], "RECORDING");
  EXPECT_DOUBLE_EQ(j["recorders"][0]["rows_per_s"].get<double>(), 5030.4);
  EXPECT_DOUBLE_EQ(j["recorders"][0]["lag_s"].get<double>(), 0.0123);
  EXPECT_EQ(j["recorders"][0]["disk_free_bytes"], 3ull << 30);
  EXPECT_DOUBLE_EQ(j["recorders"][0]["age_s"].get<double>(), 0.4);
  // Every member of the IDL's RecorderHealth, by the IDL's name, in its order, then age_s: the
  // JSON comes from the IDL's reflection, not from a list here.
  std::vector<std::string> keys, members;
  for (const auto& [k, v] : j["recorders"][0].items()) keys.push_back(k);
  for (const auto& f : lmt::telemetry::topic("RecorderHealth").fields) members.push_back(f.name);
  members.push_back("age_s");
  EXPECT_EQ(keys, members);
  t = status_text(m, "lmt1");
  EXPECT_NE(t.find("recorder: RECORDING lmt-telemetry@h  5030 rows/s, lag 0.01 s, 0 gaps, disk free 3.00 GiB, "
                   "/run/telemetry/lmt-x-001.db (0.50 GiB, 2 files)"),
            std::string::npos)
      << t;

  // A second recorder, low on disk: the summary is the worst one, and the reason is shown.
  bus::RecorderHealth low = r;
  low.name = "lmt-telemetry@k";
  low.state = 1;
  low.reason = "disk_low";
  low.text = "0.5 GiB free";
  m.recorders.push_back(low);
  j = status_json(m, "lmt1");
  EXPECT_EQ(j["recording"], "DEGRADED");
  EXPECT_EQ(j["recorders"][1]["reason"], "disk_low");
  t = status_text(m, "lmt1");
  EXPECT_NE(t.find("recorder: DEGRADED lmt-telemetry@k"), std::string::npos) << t;
  EXPECT_NE(t.find("disk_low: 0.5 GiB free"), std::string::npos) << t;

  // Silent (its health too old): worse than DEGRADED, not as bad as a recorder that said STOPPED.
  m.recorders[0].age_s = kRecorderSilentAfter_s + 1;
  EXPECT_EQ(status_json(m, "lmt1")["recording"], "SILENT");
  EXPECT_EQ(status_json(m, "lmt1")["recorders"][0]["state"], "SILENT");
  EXPECT_NE(status_text(m, "lmt1").find("no health for 4 s: dead or stalled; the last said RECORDING"),
            std::string::npos);
  m.recorders[1].state = 2;
  m.recorders[1].reason = "recording_stopped";
  EXPECT_EQ(status_json(m, "lmt1")["recording"], "STOPPED");
  m.recorders[1].age_s = 60;  // it said STOPPED, then went away: still STOPPED
  EXPECT_EQ(status_json(m, "lmt1")["recorders"][1]["state"], "STOPPED");
}

// The JSON of each topic a client shows is the IDL's reflection: every member of the topic under
// its IDL name (a member added to the IDL appears without code), the members the listener does
// not reinterpret equal to telemetry::sample_json's, then the derived keys each function names.
TEST(LmtctlFormat, EachTopicsJsonIsTheIdlsReflectionPlusWhatTheListenerKnows) {
  const auto check = [](const char* topic, const OJson& j, const OJson& reflected, std::set<std::string> reinterpreted,
                        std::vector<std::string> derived) {
    std::vector<std::string> keys, expect;
    for (const auto& [k, v] : j.items()) keys.push_back(k);
    for (const auto& f : lmt::telemetry::topic(topic).fields) {
      expect.push_back(f.name);
      if (!reinterpreted.count(f.name)) {
        EXPECT_EQ(j.at(f.name), reflected.at(f.name)) << topic << "." << f.name;
      }
    }
    for (auto& d : derived)
      if (std::find(expect.begin(), expect.end(), d) == expect.end()) expect.push_back(d);
    EXPECT_EQ(keys, expect) << topic;
  };
  const Event e{"lmt1", t0(), "lmt-plant", "end_stop", "the altitude axis reached its end-stop", kEventError};
  lmt_Event es{};
  encode(e, es);
  OJson j = event_json(e);
  check("Event", j, lmt::telemetry::sample_json(lmt::telemetry::topic("Event"), &es), {}, {"utc"});
  EXPECT_EQ(j["severity"], "ERROR");
  EXPECT_EQ(j["utc"], "2023-03-02T04:00:00.000Z");

  Alarm a;
  a.mount_id = "lmt1", a.source = "lmt-plant", a.code = "end_stop", a.t_ns = t0() + 1000000000, a.severity = 2;
  a.active = false, a.acknowledged = true, a.acknowledged_by = "carol", a.acknowledged_t_ns = t0() + 2000000000;
  a.raised_t_ns = t0(), a.count = 3, a.text = "end-stop", a.cleared_by = "reset by carol";
  lmt_AlarmState as{};
  encode(a, as);
  j = alarm_json(a);
  check("AlarmState", j, lmt::telemetry::sample_json(lmt::telemetry::topic("AlarmState"), &as), {},
        {"state", "acknowledged_utc", "raised_utc", "utc"});
  EXPECT_EQ(j["severity"], "ERROR");
  EXPECT_EQ(j["state"], "CLEARED");
  EXPECT_EQ(j["acknowledged_utc"], "2023-03-02T04:00:02.000Z");
  a.acknowledged_t_ns = 0;
  EXPECT_EQ(alarm_json(a)["acknowledged_utc"], "");

  PlanState p;
  p.mount_id = "lmt1", p.t_ns = t0(), p.run_id = "r1", p.plan = "night.plan", p.operator_name = "carol";
  p.state = PlanRunState::running, p.step = 2, p.steps = 5, p.step_text = "track Vega", p.step_ack = "IN_PROGRESS";
  p.eta_s = 123.456;
  lmt_PlanState ps{};
  encode(p, ps);
  j = plan_json(p, 0.25);
  check("PlanState", j, lmt::telemetry::sample_json(lmt::telemetry::topic("PlanState"), &ps), {"eta_s"},
        {"utc", "heard_s_ago", "lost"});
  EXPECT_EQ(j["state"], "RUNNING");
  EXPECT_EQ(j["operator_name"], "carol");
  EXPECT_DOUBLE_EQ(j["eta_s"].get<double>(), 123.5);
  EXPECT_EQ(j["lost"], false);
  EXPECT_EQ(plan_json(p, kPlanLost_s + 1)["lost"], true);
  p.eta_s = -1;
  EXPECT_TRUE(plan_json(p, 0)["eta_s"].is_null());

  SkyReadout v;
  v.mount_id = "lmt1", v.t_ns = t0(), v.az_deg = 120.25, v.alt_deg = 55.5, v.airmass = 1.2, v.has_target = true;
  v.target = "Vega", v.target_az_deg = 120.3, v.on_sky_error_arcsec = 0.5, v.q_axis_deg[0] = 120.25;
  lmt_SkyReadout ss{};
  encode(v, ss);
  j = sky_json(v, 0.25);
  check("SkyReadout", j, lmt::telemetry::sample_json(lmt::telemetry::topic("SkyReadout"), &ss),
        {"airmass", "on_sky_error_arcsec", "target"}, {"utc", "age_s"});
  EXPECT_EQ(j["target"]["name"], "Vega");
  EXPECT_EQ(j["target_az_deg"], 120.3);
}

// The IDL's enums by their short names, from the reflection: every enumerator of every enum less
// the prefix they share, and never empty.
TEST(LmtctlFormat, EnumNamesAreTheIdlsLessTheirSharedPrefix) {
  for (const auto& e : lmt::telemetry::enums()) {
    ASSERT_EQ(e.names.size(), e.enumerators.size()) << e.name;
    for (std::size_t i = 0; i < e.names.size(); ++i) {
      EXPECT_FALSE(e.names[i].empty()) << e.name;
      EXPECT_TRUE(e.enumerators[i].ends_with(e.names[i])) << e.enumerators[i];
      EXPECT_STREQ(lmt::telemetry::enum_name(e.name, static_cast<long long>(i)), e.names[i].c_str());
    }
    EXPECT_STREQ(lmt::telemetry::enum_name(e.name, static_cast<long long>(e.names.size())), "UNKNOWN");
  }
  EXPECT_STREQ(fault_code_name(lmt_FAULT_STATE_JUMP), "STATE_JUMP");
  EXPECT_STREQ(mirror_state_name(lmt_MIRROR_SPINNING_DOWN), "SPINNING_DOWN");
  EXPECT_STREQ(lmt::telemetry::enum_name("NoSuchEnum", 0, "?"), "?");
  // The prefix ends at an underscore and never takes a whole name.
  const auto f = lmt::telemetry::parse_idl("module m { enum E { FOO_BAR }; enum F { A_X_1, A_X_2 }; "
                                           "enum G { M_S, M_SPIN }; enum H { PLAIN, OTHER }; };");
  ASSERT_EQ(f.enums.size(), 4u);
  EXPECT_EQ(f.enums[0].names, (std::vector<std::string>{"BAR"}));
  EXPECT_EQ(f.enums[1].names, (std::vector<std::string>{"1", "2"}));
  EXPECT_EQ(f.enums[2].names, (std::vector<std::string>{"S", "SPIN"}));
  EXPECT_EQ(f.enums[3].names, (std::vector<std::string>{"PLAIN", "OTHER"}));
}

TEST(LmtctlFormat, WithoutThePlantStatusJsonFallsBackToTheControllerAndSaysWhoseFaultItIs) {
  Snapshot m = tracking_snapshot();
  m.axis.reset();
  OJson j = status_json(m, "lmt1");
  EXPECT_TRUE(j["t_s"].is_null());
  EXPECT_TRUE(j["utc"].is_null());
  EXPECT_TRUE(j["loop"].is_null());
  EXPECT_TRUE(j["braked"].is_null());
  EXPECT_NEAR(j["q_deg"][0].get<double>(), 0.1 * 180 / M_PI, 1e-12);

  m = tracking_snapshot();
  m.axis->fault = true;
  m.axis->fault_reason = "watchdog: no valid command for 50 ms";
  j = status_json(m, "lmt1");
  EXPECT_EQ(j["fault"], true);
  EXPECT_EQ(j["fault_reason"], "plant: watchdog: no valid command for 50 ms");
  m.status->fault = true;
  m.status->fault_reason = "soft limit";
  EXPECT_EQ(status_json(m, "lmt1")["fault_reason"], "soft limit");  // the controller's first

  m.mirror = bus::MirrorStatus{"", 3, 2.2147, 2.2147, 1.0, 1.0, 0.8, 4.4, true, false, "", -1, ""};
  j = status_json(m, "lmt1");
  EXPECT_EQ(j["mirror"]["state"], "READY");
  EXPECT_EQ(j["mirror"]["ready"], true);
  EXPECT_DOUBLE_EQ(j["mirror"]["focal_length_m"].get<double>(), 1.0);
}

TEST(LmtctlFormat, StatusTextForAPerson) {
  Snapshot m = tracking_snapshot();
  std::string t = status_text(m, "lmt1");
  EXPECT_EQ(t.rfind("mount lmt1  2023-03-02T04:00:01.500Z  t = 1.500 s\n", 0), 0u) << t;
  EXPECT_NE(t.find("  mode TRACKING  law idc  target Regulus  on target: yes\n"), std::string::npos) << t;
  EXPECT_NE(t.find("  loop: 1500 steps, 3 deadline misses, latency p50 190.2 us, p99 425.5 us, p99.9 601.0 us, max 1250.5 us\n"), std::string::npos)
      << t;
  EXPECT_NE(t.find("  fault: none\n"), std::string::npos) << t;
  EXPECT_EQ(t.find("stale"), std::string::npos) << t;
  EXPECT_NE(t.find("  mirror: no MirrorStatus heard for"), std::string::npos) << t;  // none: said, with for how long

  m.axis.reset();
  m.status->estop = true;
  m.status->parked = true;
  m.status->offset_arcsec[0] = 20;
  m.status->fault = true;
  m.status->fault_reason = "emergency stop";
  m.status_age_s = 3.04;
  m.mirror = bus::MirrorStatus{"", 5, 0.1, 0.0, 0, 1.0, 0, 4.4, false, true, "watchdog", -1, ""};
  t = status_text(m, "lmt1");
  EXPECT_NE(t.find("(no AxisState from the plant; status of 2023-03-02T04:00:00.500Z)"), std::string::npos) << t;
  EXPECT_NE(t.find("  EMERGENCY STOP latched: axes braked until 'reset'\n"), std::string::npos) << t;
  EXPECT_NE(t.find("  parked: motion commands refused until 'unpark'\n"), std::string::npos) << t;
  EXPECT_NE(t.find("  pointing offset: az 20.000\", alt 0.000\"\n"), std::string::npos) << t;
  EXPECT_NE(t.find("  FAULT (controller): emergency stop\n"), std::string::npos) << t;
  EXPECT_EQ(t.find("fault: none"), std::string::npos) << t;
  EXPECT_NE(t.find("  mirror: FAULT  rate 0.100000 rad/s"), std::string::npos) << t;
  EXPECT_NE(t.find("  FAULT: watchdog\n"), std::string::npos) << t;
  EXPECT_NE(t.find("  (stale: last ControllerStatus 3.0 s ago)\n"), std::string::npos) << t;

  Options o;
  o.json = true;
  const std::string line = status_print(tracking_snapshot(), o);
  EXPECT_EQ(line.back(), '\n');
  EXPECT_EQ(OJson::parse(line), status_json(tracking_snapshot(), "lmt1"));
}

TEST(LmtctlFormat, StatusAllHasOneRowAndOneObjectPerMount) {
  Snapshot a = tracking_snapshot();
  Snapshot b = tracking_snapshot();
  b.status->mode = kModeFault;
  b.status->fault = true;
  b.status->fault_code = 2;  // ESTOP
  b.status->on_target = false;
  b.axis->seq = 777;
  const Fleet f = {{"lmt1", a}, {"lmt2", b}};
  const OJson j = fleet_json(f);
  ASSERT_EQ(j["count"], 2);
  ASSERT_EQ(j["mounts"].size(), 2u);
  EXPECT_EQ(j["mounts"][0], status_json(a, "lmt1"));
  EXPECT_EQ(j["mounts"][1], status_json(b, "lmt2"));
  EXPECT_EQ(j["mounts"][1]["mode"], "FAULT");
  const std::string line = fleet_print(f, true);
  EXPECT_EQ(line.back(), '\n');
  EXPECT_EQ(OJson::parse(line), j);

  const std::string t = fleet_text(f);
  EXPECT_EQ(std::count(t.begin(), t.end(), '\n'), 3) << t;  // the header and two rows
  EXPECT_EQ(t.rfind("mount ", 0), 0u) << t;
  const auto row2 = t.find("\nlmt2 ");
  ASSERT_NE(row2, std::string::npos) << t;
  EXPECT_NE(t.find("TRACKING"), std::string::npos) << t;
  EXPECT_NE(t.find("FAULT", row2), std::string::npos) << t;
  EXPECT_NE(t.find("ESTOP", row2), std::string::npos) << t;
  EXPECT_NE(t.find(" 777 ", row2), std::string::npos) << t;
  EXPECT_EQ(fleet_text({}), std::string("mount        mode      law       target            az [deg]  alt [deg]    err az\"   err alt\" on  fault           steps  misses\n(no mount)\n"));
}

TEST(LmtctlFormat, WaitEventsAndAcks) {
  Options o;
  o.domain = 7;
  o.timeout_s = 2.5;
  const bus::ControllerStatus s = *tracking_snapshot().status;
  EXPECT_EQ(on_target_text(s, "lmt1"), "mount lmt1 on target (TRACKING, err 0.001\", -0.003\")\n");
  bus::ControllerStatus f = s;
  f.fault = true;
  f.fault_reason = "stall";
  EXPECT_EQ(not_on_target_message(f, o),
            "lmtctl: mount 'lmt1' not on target within 2.5 s (mode TRACKING, err 0.001\", -0.003\", fault: stall)\n");
  EXPECT_EQ(no_status_message(o),
            "lmtctl: no ControllerStatus from mount 'lmt1' on domain 7 within 2.5 s (is lmt-axis-controller "
            "running?)\n");

  const bus::Event e{"", t0(), "lmt-axis-controller", "recovered", "re-armed after the watchdog", 1};
  EXPECT_EQ(event_line(e, false),
            "2023-03-02T04:00:00.000Z WARNING lmt-axis-controller recovered        re-armed after the watchdog\n");
  const OJson ej = OJson::parse(event_line(e, true));
  EXPECT_EQ(ej["t_ns"], t0());
  EXPECT_EQ(ej["severity"], "WARNING");
  EXPECT_EQ(ej["code"], "recovered");
  EXPECT_EQ(event_line(bus::Event{"", 0, "x", "y", "z", 9}, false).rfind("- ?", 0), 0u);
  EXPECT_EQ(no_events_text(o), "no events from mount 'lmt1' on domain 7\n");

  EXPECT_EQ(progress_line("slew", "id1", ack(kAckInProgress, "lmt-axis-controller", "", 2.9075)),
            "slew id1: IN_PROGRESS by lmt-axis-controller, on target in ~2.9 s\n");
  EXPECT_EQ(progress_line("track", "id2", ack(kAckInProgress, "lmt-ephemeris", "", 12.84)),
            "track id2: IN_PROGRESS by lmt-ephemeris, on target in ~12.8 s\n");
  EXPECT_EQ(progress_line("park", "id3", ack(kAckInProgress, "lmt-axis-controller", "", 40.0)),
            "park id3: IN_PROGRESS by lmt-axis-controller, parked in ~40.0 s\n");
  EXPECT_EQ(progress_line("mirror-focal-length", "id4", ack(kAckInProgress, "lmt-mirror-controller", "", 177.04)),
            "mirror-focal-length id4: IN_PROGRESS by lmt-mirror-controller, mirror READY in ~177.0 s\n");
  EXPECT_EQ(progress_line("track", "id2", ack(kAckInProgress, "lmt-ephemeris", "", 0)),
            "track id2: IN_PROGRESS by lmt-ephemeris\n");  // the join not planned yet: no ETA
  EXPECT_EQ(progress_line("track", "id2", ack(kAckAccepted, "lmt-ephemeris", "Regulus", 0)),
            "track id2: ACCEPTED by lmt-ephemeris: Regulus\n");

  {  // a newer motion took over: SUPERSEDED, with the reason, exit 2 like FAILED
    const Outcome sup = final_outcome("slew", "id1", ack(kAckSuperseded, "lmt-axis-controller", "superseded by park p1", 0),
                                      false);
    EXPECT_EQ(sup.out, "");
    EXPECT_EQ(sup.err, "lmtctl: slew id1: SUPERSEDED by lmt-axis-controller: superseded by park p1\n");
    EXPECT_EQ(sup.exit, kExitUsage);
  }
  Outcome r = final_outcome("slew", "id1", ack(kAckComplete, "lmt-axis-controller", "", 0), false);
  EXPECT_EQ(r.out, "slew id1: COMPLETE by lmt-axis-controller\n");
  EXPECT_EQ(r.err, "");
  EXPECT_EQ(r.exit, kExitOk);
  r = final_outcome("track", "id2", ack(kAckRejected, "lmt-ephemeris", "the mount is parked", 0), false);
  EXPECT_EQ(r.out, "");
  EXPECT_EQ(r.err, "lmtctl: track id2: REJECTED by lmt-ephemeris: the mount is parked\n");
  EXPECT_EQ(r.exit, kExitUsage);
  r = final_outcome("slew", "id3", ack(kAckFailed, "lmt-axis-controller", "", 0), false);
  EXPECT_EQ(r.err, "lmtctl: slew id3: FAILED by lmt-axis-controller: (no reason given)\n");
  EXPECT_EQ(r.exit, kExitUsage);
  r = final_outcome("slew", "id4", ack(kAckTimeout, "lmt-axis-controller", "too slow", 0), true);
  EXPECT_EQ(r.exit, kExitNothing);
  const OJson aj = OJson::parse(r.out);
  EXPECT_EQ(aj.dump(),
            R"({"command_id":"id4","command":"slew","state":"TIMEOUT","owner":"lmt-axis-controller","operator":"","reason":"too slow"})");
  EXPECT_NE(r.err.find("TIMEOUT"), std::string::npos);
}

TEST(LmtctlFormat, NamesOfEveryEnumValueAndAzimuthsInOneTurn) {
  const char* modes[] = {"IDLE", "SLEWING", "TRACKING", "HOLDING", "FAULT"};
  for (int i = 0; i < 5; ++i) EXPECT_STREQ(mode_name(i), modes[i]);
  EXPECT_STREQ(mode_name(5), "UNKNOWN");
  const char* acks[] = {"ACCEPTED", "IN_PROGRESS", "COMPLETE", "REJECTED", "FAILED", "TIMEOUT"};
  for (int i = 0; i < 6; ++i) EXPECT_STREQ(ack_name(i), acks[i]);
  EXPECT_STREQ(ack_name(-1), "UNKNOWN");
  EXPECT_STREQ(mirror_state_name(1), "SPINNING_UP");
  EXPECT_STREQ(mirror_state_name(6), "?");
  EXPECT_STREQ(severity_name(2), "ERROR");
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(-1e4, 1e4);
  for (int i = 0; i < 10000; ++i) {
    const double a = u(rng), w = wrap360(a);
    EXPECT_GE(w, 0.0);
    EXPECT_LT(w, 360.0);
    EXPECT_NEAR(std::remainder(w - a, 360.0), 0.0, 1e-9);
  }
  EXPECT_EQ(wrap360(-1e-18), 0.0);
}

// Acks match on (command id, sender) on the mount: another client's command under the same id
// (refused by the owner, to that client) never answers this one.
TEST(AckMatching, OnlyTheAcksOfThisIdToThisSenderOnThisMountAreThisCommands) {
  const SentCommand sent{"lmt1", "id-7", "0123456789abcdef0123456789abcdef"};
  std::string mount = "lmt1", id = "id-7", sender = sent.sender, other = "fedcba9876543210fedcba9876543210";
  lmt_CommandAck a{};
  bus::put(a.mount_id, mount, "mount_id");
  bus::put(a.command_id, id, "command_id");
  bus::put(a.sender, sender, "sender");
  a.state = lmt_ACK_COMPLETE;
  EXPECT_TRUE(sent.answered_by(bus::decode(a)));
  EXPECT_FALSE(sent.reused_by_another(bus::decode(a)));
  bus::put(a.sender, other, "sender");
  a.state = lmt_ACK_REJECTED;
  EXPECT_FALSE(sent.answered_by(bus::decode(a)));  // the reuser's REJECTED
  EXPECT_TRUE(sent.reused_by_another(bus::decode(a)));
  a.sender[0] = '\0';  // an owner that names no sender: not an answer to anyone
  EXPECT_FALSE(sent.answered_by(bus::decode(a)));
  bus::put(a.sender, sender, "sender");
  std::string other_id = "id-8", other_mount = "lmt2";
  bus::put(a.command_id, other_id, "command_id");
  EXPECT_FALSE(sent.answered_by(bus::decode(a)));
  EXPECT_FALSE(sent.reused_by_another(bus::decode(a)));
  bus::put(a.command_id, id, "command_id");
  bus::put(a.mount_id, other_mount, "mount_id");
  EXPECT_FALSE(sent.answered_by(bus::decode(a)));
  EXPECT_FALSE(sent.reused_by_another(bus::decode(a)));
  a.mount_id[0] = '\0';
  EXPECT_FALSE(sent.answered_by(bus::decode(a)));
}

// new_command_id: unique per sender, so an honest client never reuses one.
TEST(AckMatching, NewCommandIdsDoNotRepeat) {
  std::set<std::string> ids;
  for (int k = 0; k < 1000; ++k) ids.insert(new_command_id("t-"));
  EXPECT_EQ(ids.size(), 1000u);
}

// What lmtctl events prints first: the recent Events and the marks (first and latest of each
// code) as one list in time order, an Event that is both recent and a mark once.
TEST(EventHistory, RecentEventsAndMarksMergeInTimeOrderEachOnce) {
  const bus::Event first{"", 100, "lmt-plant", "plant_restarted", "first", 1}, mid{"", 200, "lmt-plant", "x", "mid", 0},
      last{"", 300, "lmt-plant", "plant_restarted", "latest", 1}, same_time{"", 300, "lmt-axis-controller", "y", "other", 0};
  // The recent Events (one writer's order), then the marks (instance order).
  const auto h = event_history({mid, last, same_time, last, first, mid});
  ASSERT_EQ(h.size(), 4u);
  EXPECT_EQ(h[0].text, "first");
  EXPECT_EQ(h[1].text, "mid");
  EXPECT_EQ(h[2].text, "latest");  // equal times keep their order
  EXPECT_EQ(h[3].text, "other");
  EXPECT_TRUE(event_history({}).empty());
  // Two Events alike but for their text are two.
  EXPECT_EQ(event_history({first, bus::Event{"", 100, "lmt-plant", "plant_restarted", "again", 1}}).size(), 2u);
}

}  // namespace

// wait on-target: without --timeout, until the announced ETA plus the margin (never less than
// the default timeout, extended by a re-plan, never shortened); an explicit --timeout wins.
TEST(LmtctlFormat, WaitOnTargetWaitsForTheAnnouncedEtaUnlessATimeoutIsGiven) {
  Options o;
  bus::ControllerStatus s;
  s.eta_s = -1;  // nothing planned: the default timeout
  EXPECT_DOUBLE_EQ(wait_deadline_s(s, o, 100, 100, 0), 100 + o.timeout_s);
  for (const double eta : {0.0, 2.0, 12.8, 177.0, 3600.0}) {
    s.eta_s = eta;
    const double d = wait_deadline_s(s, o, 100, 101, 0);
    EXPECT_GE(d, 101 + eta + kEtaMargin_s) << eta;
    EXPECT_GE(d, 100 + o.timeout_s) << eta;
    EXPECT_DOUBLE_EQ(d, std::max(100 + o.timeout_s, 101 + eta * (1 + kEtaMarginFraction) + kEtaMargin_s)) << eta;
    // later statuses of the same plan (the ETA counting down) keep it; a shorter one never shortens it
    if (eta >= 5) {
      s.eta_s = eta - 5;
      EXPECT_DOUBLE_EQ(wait_deadline_s(s, o, 100, 106, d), d) << eta;
      s.eta_s = eta + 20;  // re-planned longer: extended
      EXPECT_GT(wait_deadline_s(s, o, 100, 106, d), d) << eta;
    }
    s.eta_s = -1;
    EXPECT_DOUBLE_EQ(wait_deadline_s(s, o, 100, 150, d), std::max(d, 100 + o.timeout_s));
  }
  o.timeout_given = true;
  o.timeout_s = 2.5;
  s.eta_s = 177;
  EXPECT_DOUBLE_EQ(wait_deadline_s(s, o, 100, 101, 0), 102.5);  // --timeout wins
  EXPECT_DOUBLE_EQ(wait_deadline_s(s, o, 100, 101, 500), 102.5);
}

TEST(LmtctlFormat, StatusShowsTheEtaOfTheMotionAndOfTheMirror) {
  Snapshot m = tracking_snapshot();
  m.status->mode = kModeSlewing;
  m.status->eta_s = 12.84;
  m.status->track_id = 7;
  OJson j = status_json(m, "lmt1");
  EXPECT_DOUBLE_EQ(j["eta_s"].get<double>(), 12.8);
  EXPECT_EQ(j["track_id"], 7);
  EXPECT_NE(status_text(m, "lmt1").find("  motion: on target in ~12.8 s\n"), std::string::npos);
  m.status->track_id = 0;
  m.status->motion_command = "p1";
  m.status->target = "park";
  EXPECT_NE(status_text(m, "lmt1").find("  motion: parked in ~12.8 s, command p1\n"), std::string::npos);
  m.status->eta_s = -1;
  EXPECT_TRUE(status_json(m, "lmt1")["eta_s"].is_null());
  EXPECT_EQ(status_text(m, "lmt1").find("motion:"), std::string::npos);
  m.mirror = bus::MirrorStatus{"", 1, 1.0, 1.0, 5.0, 1.0, 0, 4.4, false, false, "", 176.96, "f1"};
  j = status_json(m, "lmt1");
  EXPECT_DOUBLE_EQ(j["mirror"]["eta_s"].get<double>(), 177.0);
  EXPECT_EQ(j["mirror"]["command"], "f1");
  EXPECT_NE(status_text(m, "lmt1").find("  mirror: mirror READY in ~177.0 s\n"), std::string::npos);
}

// lmtctl pointing add: the command line, the observation from a SkyReadout (the target's place and
// the axis angles of one instant), each reason there is none, and the OBS.csv it appends to.
TEST(LmtctlPointing, TheObservationIsTheReadoutsTargetAndAxisAnglesAndEachRefusalSaysWhy) {
  EXPECT_EQ(parse_invocation({"pointing", "add", "--out", "obs.csv"}).plan.command, "pointing-add");
  EXPECT_EQ(parse_invocation({"pointing", "add", "--out", "o.csv", "--sigma", "2"}).plan.args["sigma_arcsec"], 2.0);
  for (const auto& [words, why] : std::vector<std::pair<std::vector<std::string>, std::string>>{
           {{"pointing"}, "'pointing' needs what to do: add"},
           {{"pointing", "fit"}, "pointing: 'fit' is not one of: add"},
           {{"pointing", "add"}, "pointing add: needs --out OBS.csv"},
           {{"pointing", "add", "--out", "o.csv", "--sigma", "0"}, "--sigma: 0 is outside (0, 3600]"},
           {{"pointing", "add", "--out", "o.csv", "--star", "Vega"}, "--star is not a flag of 'pointing'"}}) {
    EXPECT_NE(refusal(words).find(why), std::string::npos) << refusal(words);
  }
  Snapshot m = tracking_snapshot();
  const auto refused = [&](const Snapshot& s) {
    try {
      pointing_observation(s, 1.0);
    } catch (const ConfigError& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  EXPECT_NE(refused(m).find("no SkyReadout heard"), std::string::npos);
  bus::SkyReadout v;
  v.t_ns = t0() + 1'400'000'000;
  v.has_target = true;
  v.target = "Regulus";
  v.target_az_deg = 100.25;
  v.target_alt_deg = 55.5;
  v.q_axis_deg[0] = -259.76;  // the unwrapped azimuth axis: 100.24 deg
  v.q_axis_deg[1] = 55.49;
  m.sky = v;
  const astro::PointingObservation o = pointing_observation(m, 1.5);
  EXPECT_EQ(o.utc, v.t_ns);
  EXPECT_NEAR(o.sky.az_rad * 180 / M_PI, 100.25, 1e-12);
  EXPECT_NEAR(o.sky.el_rad * 180 / M_PI, 55.5, 1e-12);
  EXPECT_NEAR(o.axis.az_rad * 180 / M_PI, 100.24, 1e-9);
  EXPECT_NEAR(o.axis.el_rad * 180 / M_PI, 55.49, 1e-12);
  EXPECT_EQ(o.sigma_arcsec, 1.5);
  Snapshot stale = m;
  stale.sky_age_s = 2.5;
  EXPECT_NE(refused(stale).find("2.5 s old"), std::string::npos) << refused(stale);
  Snapshot no_target = m;
  no_target.sky->has_target = false;
  EXPECT_NE(refused(no_target).find("no current track"), std::string::npos);
  Snapshot slewing = m;
  slewing.status->mode = kModeSlewing;
  slewing.status->on_target = false;
  EXPECT_NE(refused(slewing).find("not on target on its track (mode SLEWING, not on target)"), std::string::npos)
      << refused(slewing);

  // Appended: the header once, then a row each; a file that is not OBS.csv is refused untouched.
  const fs::path f = fs::temp_directory_path() / ("lmtctl-obs-" + std::to_string(::getpid()) + ".csv");
  fs::remove(f);
  EXPECT_EQ(append_observation(f, o), 1u);
  EXPECT_EQ(append_observation(f, o), 2u);
  const auto back = astro::load_observations(f);
  ASSERT_EQ(back.size(), 2u);
  EXPECT_NEAR(back[1].axis.az_rad, o.axis.az_rad, 1e-15);
  EXPECT_NEAR(back[1].sky.el_rad, o.sky.el_rad, 1e-15);
  EXPECT_EQ(back[1].sigma_arcsec, 1.5);
  { std::ofstream(f) << "not,a,pointing,file\n1,2,3,4\n"; }
  const auto size = fs::file_size(f);
  EXPECT_THROW(append_observation(f, o), ConfigError);
  EXPECT_EQ(fs::file_size(f), size);
  fs::remove(f);
}

namespace {
// lmtctl pointing load: the file checked here whole, then its JSON sent as written; pointing sync:
// the target as track takes it, without a duration; each bad form refused naming the flag or field.
TEST(LmtctlPointing, LoadSendsTheModelsContentAndSyncTakesATargetAsTrackDoes) {
  const fs::path dir = fs::temp_directory_path() / ("lmtctl-pointing-" + std::to_string(::getpid()));
  fs::create_directories(dir);
  std::ofstream(dir / "m.json") << R"({"name": "night 1", "terms": {"IA": 12.5, "IE": -3}, "rms_after_arcsec": 1.2})";
  const Plan load = parse_invocation({"pointing", "load", (dir / "m.json").string()}).plan;
  EXPECT_EQ(load.command, "pointing-load");
  EXPECT_EQ(load.args.at("model").at("name"), "night 1");
  EXPECT_EQ(load.args.at("model").at("terms").at("IA"), 12.5);
  EXPECT_EQ(owner_hint(load.command), "lmt-ephemeris");
  const Plan sync = parse_invocation({"pointing", "sync", "--ra", "10h08m22.3s", "--dec", "+11:58:02"}).plan;
  EXPECT_EQ(sync.command, "pointing-sync");
  EXPECT_NEAR(sync.args.at("ra_deg").get<double>(), 152.092917, 1e-6);
  EXPECT_EQ(parse_invocation({"pointing", "sync", "--star", "Regulus"}).plan.args.at("star"), "Regulus");
  EXPECT_EQ(parse_invocation({"pointing", "sync", "--ra", "1", "--dec", "2", "--frame", "apparent"}).plan.args.at("frame"),
            "apparent");
  std::ofstream(dir / "bad.json") << R"({"name": "x", "terms": {"IB": 1}})";
  std::ofstream(dir / "text.json") << "not json";
  for (const auto& [words, why] : std::vector<std::pair<std::vector<std::string>, std::string>>{
           {{"pointing", "load"}, "'pointing' needs what to do"},
           {{"pointing", "load", (dir / "bad.json").string()}, "term 'IB' is not a term of this model"},
           {{"pointing", "load", (dir / "text.json").string()}, "text.json"},
           {{"pointing", "load", (dir / "missing.json").string()}, "missing.json"},
           {{"pointing", "sync"}, "pointing sync: needs --star NAME, --body NAME or --ra RA --dec DEC"},
           {{"pointing", "sync", "--star", "Vega", "--ra", "1"}, "pointing sync: give one of"},
           {{"pointing", "sync", "--ra", "25h", "--dec", "0"}, "--ra"},
           {{"pointing", "sync", "--star", "Vega", "--duration", "5"}, "--duration is not a flag of 'pointing'"},
           {{"pointing", "load", "m.json", "--out", "x"}, "--out is not a flag of 'pointing'"}}) {
    EXPECT_NE(refusal(words).find(why), std::string::npos) << refusal(words);
  }
  fs::remove_all(dir);
}
}  // namespace

namespace {
// lmtctl guide / jog: DIRECTION MS [--rate R] as the owner reads them; a word that is not a number
// of milliseconds is refused here, the direction and the ranges by the owner.
TEST(LmtctlGuide, AGuidePulseAndAJogAreADirectionMillisecondsAndARate) {
  Plan g = parse_invocation({"guide", "north", "2000", "--rate", "0.5"}).plan;
  EXPECT_EQ(g.command, "guide");
  EXPECT_EQ(g.args.dump(), R"({"direction":"north","duration_ms":2000.0,"rate":0.5})");
  Plan j = parse_invocation({"jog", "west", "0"}).plan;
  EXPECT_EQ(j.command, "jog");
  EXPECT_EQ(j.args.dump(), R"({"direction":"west","duration_ms":0.0})");
  EXPECT_EQ(owner_hint("guide"), "lmt-axis-controller");
  for (const auto& [words, why] : std::vector<std::pair<std::vector<std::string>, std::string>>{
           {{"guide", "north"}, "'guide' needs a direction and milliseconds"},
           {{"guide", "north", "2s"}, "guide: '2s' is not a number of milliseconds"},
           {{"jog", "up", "100", "--rate", "x"}, "--rate: 'x' is not a number"},
           {{"guide", "north", "100", "--star", "Vega"}, "--star is not a flag of 'guide'"}}) {
    EXPECT_NE(refusal(words).find(why), std::string::npos) << refusal(words);
  }
}
TEST(LmtctlOperator, EveryCommandNamesItsOperatorTheLoginNameUnlessGiven) {
  const Invocation named = parse_invocation({"--operator", "carol.s@ops", "stop"});
  EXPECT_EQ(named.options.operator_name, "carol.s@ops");
  const Invocation login = parse_invocation({"stop"});
  EXPECT_EQ(login.options.operator_name, login_name());
  EXPECT_FALSE(login_name().empty());
  EXPECT_NO_THROW(check_operator_name(login_name(), "login name"));
  for (const auto& [name, ok] : std::vector<std::pair<std::string, bool>>{
           {"alice", true}, {"a-b_c.d@e", true}, {std::string(64, 'x'), true}, {"", false},
           {std::string(65, 'x'), false}, {"al ice", false}, {"al/ice", false}, {"alice\n", false}}) {
    if (ok) {
      EXPECT_NO_THROW(check_operator_name(name, "--operator")) << name;
    } else {
      EXPECT_NE(refusal({"--operator", name, "stop"}).find("is not an operator's name: 1 to 64 characters"),
                std::string::npos)
          << name;
    }
  }
  // The final ack names them in JSON (the text is lmtctl's own operator's: not repeated).
  bus::CommandAck a = ack(kAckComplete, "lmt-axis-controller", "", 0);
  a.operator_name = "alice";
  EXPECT_EQ(final_outcome("stop", "id1", a, false).out, "stop id1: COMPLETE by lmt-axis-controller\n");
  EXPECT_NE(final_outcome("stop", "id1", a, true).out.find(R"("operator":"alice")"), std::string::npos);
}

TEST(LmtctlPlanAndAlarms, APlanFileIsCheckedWholeAndAnAlarmIsAckedBySourceAndCode) {
  const fs::path dir = fs::temp_directory_path() / ("lmtctl-plan-" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const auto write = [&](const std::string& name, const std::string& text) {
    std::ofstream(dir / name) << text;
    return (dir / name).string();
  };
  const std::string good = write("good.json", R"([{"name": "stop"}, {"after": "previous", "name": "park"}])");
  const Plan p = plan({"plan", good});
  EXPECT_EQ(p.command, "night-plan");
  EXPECT_EQ(p.args["file"], good);
  const std::string bad = write("bad.json", R"([{"name": "stop"}, {"name": "park"}])");
  EXPECT_NE(refusal({"plan", bad}).find("plan[1]: when? give \"t_s\""), std::string::npos) << refusal({"plan", bad});
  EXPECT_NE(refusal({"plan", (dir / "none.json").string()}).find("plan: cannot read"), std::string::npos);
  EXPECT_NE(refusal({"plan", write("nojson.json", "{")}).find("is not JSON"), std::string::npos);
  EXPECT_NE(refusal({"plan"}).find("'plan' needs the plan's file"), std::string::npos);
  const Plan a = plan({"ack-alarm", "lmt-plant", "end_stop"});
  EXPECT_EQ(a.command, "ack_alarm");
  EXPECT_EQ(a.args.dump(), R"({"source":"lmt-plant","code":"end_stop"})");
  EXPECT_EQ(owner_hint("ack_alarm"), "lmt-axis-controller");
  EXPECT_NE(refusal({"ack-alarm", "lmt-plant"}).find("'ack-alarm' needs the alarm's source and code"), std::string::npos);
  fs::remove_all(dir);
}
}  // namespace
