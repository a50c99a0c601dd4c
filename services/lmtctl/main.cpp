// lmtctl: the operator client (DESIGN.md §1, §4). Reads the mount's ControllerStatus, AxisState
// and SimClock, and sends OperatorCommands in Rubin's acknowledgement model: a unique command id,
// then the owner's CommandAcks (ACCEPTED / IN_PROGRESS, then COMPLETE, or REJECTED / FAILED /
// TIMEOUT with a reason). lmtctl checks syntax only; the owner validates ranges and says why.
// --timeout bounds each wait: for a status, for a matched OperatorCommand reader, and for the
// final ack (extended by the expected_duration_s an ACCEPTED / IN_PROGRESS ack announces).
//
// Exit status: 0 done; 1 internal error; 2 bad usage, or the owner rejected / failed the command;
// 3 nothing within --timeout (no status, no owner, no answer, not on target, owner TIMEOUT);
// 130 interrupted by SIGINT/SIGTERM while a command or a wait was pending (status --watch: 0).
#include <spdlog/spdlog.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <optional>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "service/bus.hpp"
#include "service/daemon.hpp"
#include "util/cli.hpp"
#include "util/clock.hpp"
#include "util/config.hpp"
#include "util/log.hpp"
#include "util/time.hpp"

using namespace lmt;
using OJson = nlohmann::ordered_json;  // output keeps the documented field order

namespace {

constexpr int kExitOk = 0;
constexpr int kExitUsage = 2;  // also: rejected / failed by the owner
constexpr int kExitNothing = 3;
constexpr int kExitInterrupted = 130;

constexpr double kRadToDeg = 180.0 / M_PI;
constexpr std::int64_t kMs = 1'000'000;

constexpr const char* kUsage =
    "usage: lmtctl [global flags] COMMAND [command flags]\n"
    "The operator client of the LMT control system (reads status, sends commands over DDS).\n"
    "global flags (anywhere on the line):\n"
    "  --domain N         DDS domain id, 0..230 (default 0)\n"
    "  --mount-id ID      telescope key on the domain (default lmt1)\n"
    "  --json             machine output: one JSON object per print\n"
    "  --timeout S        seconds to wait for a status, an owner, or a final answer (default 5;\n"
    "                     an owner's expected duration adds to it)\n"
    "  --command-id ID    send the command under this id (default: host-pid-monotonic_ns-counter)\n"
    "  --log-level L      trace, debug, info, warn, error, critical, off (default warn)\n"
    "commands:\n"
    "  status [--watch]                        ControllerStatus + latest AxisState and SimClock;\n"
    "                                          --watch: once per second until SIGINT/SIGTERM\n"
    "  track --star NAME [--duration S]        track a catalogue star        (lmt-ephemeris)\n"
    "  track --ra DEG --dec DEG [--duration S] track ICRS coordinates        (lmt-ephemeris)\n"
    "  slew --az DEG --alt DEG                 slew to a fixed az/alt        (lmt-axis-controller)\n"
    "  stop                                    decelerate to rest, hold      (lmt-axis-controller)\n"
    "  estop                                   brake now; latched until reset (lmt-axis-controller)\n"
    "  reset                                   clear a fault or estop, hold  (lmt-axis-controller)\n"
    "  park / unpark                           go to the park position and stay / leave it (lmt-axis-controller)\n"
    "  offset --daz ARCSEC --dalt ARCSEC       pointing offset while tracking (0 0 clears) (lmt-axis-controller)\n"
    "  controller tida-pbc|idc|nbc-stsm        switch the control law        (lmt-axis-controller)\n"
    "  gains NAME JSON                         set a law's gains, JSON object (lmt-axis-controller)\n"
    "  wait on-target                          wait until ControllerStatus.on_target\n"
    "  events [--watch]                        the recent events (what the daemons did by themselves);\n"
    "                                          --watch: and new ones until SIGINT/SIGTERM\n"
    "  mirror focal-length M                   set the liquid mirror's focal length (lmt-mirror-controller)\n"
    "  mirror stop                             controlled spin-down of the mirror  (lmt-mirror-controller)\n"
    "exit status: 0 done; 1 internal error; 2 bad usage or command rejected/failed by its owner;\n"
    "  3 nothing within --timeout (no status, no owner, no answer, not on target); 130 interrupted\n";

/// The daemon expected to own each command (only for messages; the bus decides who answers).
std::string owner_hint(const std::string& command) {
  if (command.rfind("mirror", 0) == 0) return "lmt-mirror-controller";
  return command == "track" ? "lmt-ephemeris" : "lmt-axis-controller";
}

std::string num(double x) { return format_number(x); }

std::string str_or_empty(const char* s) { return s ? s : ""; }

double wrap360(double deg) {
  double a = std::fmod(deg, 360.0);
  if (a < 0) a += 360.0;
  if (a >= 360.0) a = 0.0;  // fmod of a tiny negative number plus 360 can round to 360
  return a;
}

const char* mode_name(int mode) {
  switch (mode) {
    case lmt_MODE_IDLE: return "IDLE";
    case lmt_MODE_SLEWING: return "SLEWING";
    case lmt_MODE_TRACKING: return "TRACKING";
    case lmt_MODE_HOLDING: return "HOLDING";
    case lmt_MODE_FAULT: return "FAULT";
    default: return "UNKNOWN";
  }
}

const char* ack_name(int state) {
  switch (state) {
    case lmt_ACK_ACCEPTED: return "ACCEPTED";
    case lmt_ACK_IN_PROGRESS: return "IN_PROGRESS";
    case lmt_ACK_COMPLETE: return "COMPLETE";
    case lmt_ACK_REJECTED: return "REJECTED";
    case lmt_ACK_FAILED: return "FAILED";
    case lmt_ACK_TIMEOUT: return "TIMEOUT";
    default: return "UNKNOWN";
  }
}

// ------------------------------------------------------------------------------------------------
// Command line

struct Options {
  int domain = 0;
  std::string mount_id = "lmt1";
  bool json = false;
  double timeout_s = 5;
  std::optional<std::string> command_id;
  std::string log_level = "warn";
};

/// What to do, fully checked before any DDS entity exists.
struct Plan {
  std::string command;  ///< status | wait | an OperatorCommand name
  OJson args = OJson::object();
  bool watch = false;
};

const std::vector<std::string> kGlobalFlags = {"domain", "mount-id", "json", "timeout", "command-id", "log-level"};

std::vector<CommandLine::Flag> all_flags() {
  return {{"domain", "N", "DDS domain id, 0..230 (default 0)"},
          {"mount-id", "ID", "telescope key (default lmt1)"},
          {"json", "", "JSON output", false},
          {"timeout", "S", "seconds (default 5)"},
          {"command-id", "ID", "command id"},
          {"log-level", "L", "log level (default warn)"},
          {"watch", "", "status: print once per second", false},
          {"star", "NAME", "track: catalogue star"},
          {"ra", "DEG", "track: right ascension"},
          {"dec", "DEG", "track: declination"},
          {"duration", "S", "track: seconds"},
          {"az", "DEG", "slew: azimuth"},
          {"alt", "DEG", "slew: altitude"},
          {"daz", "ARCSEC", "offset: azimuth"},
          {"dalt", "ARCSEC", "offset: altitude"}};
}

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

Options read_options(const CommandLine& cli) {
  Options o;
  o.domain = static_cast<int>(cli.integer("domain", 0, 230, 0));
  o.mount_id = cli.str("mount-id", "lmt1");
  if (o.mount_id.empty() || o.mount_id.size() > 64) throw ConfigError("--mount-id: 1 to 64 characters");
  o.json = cli.flag("json");
  if (cli.has("timeout")) {
    o.timeout_s = strict_number(cli, "timeout");
    if (!(o.timeout_s > 0) || !(o.timeout_s <= 86400))
      throw ConfigError("--timeout: '" + *cli.str("timeout") + "' is not a number of seconds in (0, 86400]");
  }
  if (auto id = cli.str("command-id")) {
    if (id->empty()) throw ConfigError("--command-id: must not be empty");
    o.command_id = *id;
  }
  o.log_level = cli.str("log-level", "warn");
  return o;
}

/// Checks the command, its words and flags, and builds its JSON arguments.
Plan make_plan(const CommandLine& cli) {
  const auto& words = cli.positional();
  if (words.empty()) throw ConfigError("no command given");
  Plan plan;
  plan.command = words[0];
  const auto& c = plan.command;

  std::vector<std::string> own_flags;
  std::size_t n_words = 1;
  if (c == "status" || c == "events") own_flags = {"watch"};
  else if (c == "track") own_flags = {"star", "ra", "dec", "duration"};
  else if (c == "slew") own_flags = {"az", "alt"};
  else if (c == "controller") n_words = 2;
  else if (c == "gains") n_words = 3;
  else if (c == "wait") n_words = 2;
  else if (c == "mirror") n_words = words.size() >= 2 && words[1] == "focal-length" ? 3 : 2;
  else if (c == "offset") own_flags = {"daz", "dalt"};
  else if (c != "stop" && c != "estop" && c != "reset" && c != "park" && c != "unpark")
    throw ConfigError("unknown command '" + c + "'");

  for (const auto& f : all_flags()) {
    const bool allowed = std::find(kGlobalFlags.begin(), kGlobalFlags.end(), f.name) != kGlobalFlags.end() ||
                         std::find(own_flags.begin(), own_flags.end(), f.name) != own_flags.end();
    if (!allowed && cli.has(f.name)) throw ConfigError("--" + f.name + " is not a flag of '" + c + "'");
  }
  if (words.size() < n_words) {
    const char* what = c == "controller" ? "a law: tida-pbc, idc or nbc-stsm"
                       : c == "gains"    ? "a law and a JSON object: gains NAME JSON"
                       : c == "mirror"   ? "focal-length METRES, or stop"
                                         : "what to wait for: on-target";
    throw ConfigError("'" + c + "' needs " + what);
  }
  if (words.size() > n_words) throw ConfigError("'" + c + "': unexpected word '" + words[n_words] + "'");

  if (c == "status" || c == "events") {
    plan.watch = cli.flag("watch");
  } else if (c == "wait") {
    if (words[1] != "on-target") throw ConfigError("wait: '" + words[1] + "' is not one of: on-target");
  } else if (c == "track") {
    const bool star = cli.has("star"), ra = cli.has("ra"), dec = cli.has("dec");
    if (star && (ra || dec)) throw ConfigError("track: give either --star NAME or --ra DEG --dec DEG, not both");
    if (star) {
      plan.args["star"] = *cli.str("star");
    } else if (ra && dec) {
      plan.args["ra_deg"] = strict_number(cli, "ra");
      plan.args["dec_deg"] = strict_number(cli, "dec");
    } else if (ra || dec) {
      throw ConfigError(std::string("track: --") + (ra ? "ra" : "dec") + " needs --" + (ra ? "dec" : "ra") + " too");
    } else {
      throw ConfigError("track: needs --star NAME or --ra DEG --dec DEG");
    }
    if (cli.has("duration")) plan.args["duration_s"] = strict_number(cli, "duration");
  } else if (c == "slew") {
    if (!cli.has("az") || !cli.has("alt")) throw ConfigError("slew: needs --az DEG and --alt DEG");
    plan.args["az_deg"] = strict_number(cli, "az");
    plan.args["alt_deg"] = strict_number(cli, "alt");
  } else if (c == "offset") {
    if (!cli.has("daz") || !cli.has("dalt")) throw ConfigError("offset: needs --daz ARCSEC and --dalt ARCSEC");
    plan.args["daz_arcsec"] = strict_number(cli, "daz");
    plan.args["dalt_arcsec"] = strict_number(cli, "dalt");
  } else if (c == "mirror") {
    if (words[1] == "focal-length") {
      const std::string& w = words[2];
      char* end = nullptr;
      const double f = std::strtod(w.c_str(), &end);
      if (w.empty() || end != w.c_str() + w.size()) throw ConfigError("mirror focal-length: '" + w + "' is not a number");
      if (!std::isfinite(f)) throw ConfigError("mirror focal-length: '" + w + "' is not a finite number");
      plan.command = "mirror-focal-length";
      plan.args["focal_length_m"] = f;  // the owner checks the range (> 0, within the drive's rate)
    } else if (words[1] == "stop") {
      plan.command = "mirror-stop";
    } else {
      throw ConfigError("mirror: '" + words[1] + "' is not one of: focal-length, stop");
    }
  } else if (c == "controller") {
    if (words[1].empty()) throw ConfigError("controller: the law's name is empty");
    plan.args["controller"] = words[1];  // the owner validates the name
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

// ------------------------------------------------------------------------------------------------
// DDS context: one participant, every topic, and a guard condition the signal thread triggers.

std::atomic<dds_entity_t> g_stop_guard{0};  // what the signal thread triggers (0: nothing yet / gone)

struct Context {
  Context(const Options& o, service::ShutdownSignal& s)
      : opts(o), shutdown(s), bus(o.domain, false), stop(bus.participant) {
    g_stop_guard = stop.handle();
    if (shutdown.stop_requested()) stop.trigger();  // a signal came before the guard existed
  }
  ~Context() { g_stop_guard = 0; }
  Context(const Context&) = delete;
  Context& operator=(const Context&) = delete;

  bool stopped() const { return shutdown.stop_requested(); }
  std::int64_t timeout_ns() const { return seconds_to_ns(opts.timeout_s); }
  std::string domain_text() const { return "domain " + std::to_string(opts.domain); }

  const Options& opts;
  service::ShutdownSignal& shutdown;
  service::Bus bus;
  dds::GuardCondition stop;
};

/// A waitset on the stop guard plus any data conditions: sleeps until one triggers, at most
/// `max`, never past `deadline` (monotonic ns).
class Waiter {
 public:
  explicit Waiter(Context& ctx) : ws_(ctx.bus.participant) { ws_.attach(ctx.stop, 0); }
  void attach(const dds::Entity& condition, dds_attach_t token) { ws_.attach(condition, token); }
  void wait(std::int64_t deadline, std::chrono::nanoseconds max) {
    const std::int64_t left = deadline - Clock::monotonic_ns();
    if (left <= 0) return;
    ws_.wait(std::min(max, std::chrono::nanoseconds(left)));
  }

 private:
  dds::WaitSet ws_;
};

// ------------------------------------------------------------------------------------------------
// Status: the mount's ControllerStatus, latest AxisState and SimClock (copied out of the loans).

struct StatusView {
  TimeNs t_ns = 0;
  int mode = lmt_MODE_IDLE;
  std::string controller, target, fault_reason;
  double q[2] = {0, 0}, qd[2] = {0, 0}, ref[2] = {0, 0}, err_arcsec[2] = {0, 0};
  bool on_target = false, fault = false, parked = false, estop = false;
  double offset_arcsec[2] = {0, 0};
  std::uint64_t steps = 0, switches = 0;
};

struct AxisView {
  TimeNs t_ns = 0;
  std::uint64_t seq = 0;
  double q[2] = {0, 0}, qd[2] = {0, 0};
  bool braked = false, fault = false;
  std::string fault_reason;
  std::uint64_t commands_received = 0, deadline_misses = 0;
  double latency_us_p50 = 0, latency_us_p99 = 0;
};

const char* mirror_state_name(int state) {
  static const char* names[] = {"STOPPED", "SPINNING_UP", "SETTLING", "READY", "SPINNING_DOWN", "FAULT"};
  return state >= 0 && state < 6 ? names[state] : "?";
}

struct MirrorView {
  int state = lmt_MIRROR_STOPPED;
  double omega = 0, omega_ref = 0, focal_length = 0, focal_target = 0, focal_error_um = 0, dof_um = 0;
  bool ready = false, fault = false;
  std::string fault_reason;
};

struct ClockView {
  TimeNs t_ns = 0;
  std::uint64_t step = 0;
  double step_s = 0;
};

class StatusMonitor {
 public:
  explicit StatusMonitor(Context& ctx)
      : ctx_(ctx),
        status_reader_(ctx.bus.participant, ctx.bus.controller_status, dds::qos::status()),
        axis_reader_(ctx.bus.participant, ctx.bus.axis_state, dds::qos::axis_state(false)),  // no deadline
        clock_reader_(ctx.bus.participant, ctx.bus.sim_clock, dds::qos::sim_clock()),
        mirror_reader_(ctx.bus.participant, ctx.bus.mirror_status, dds::qos::status()),
        status_ready_(status_reader_),
        waiter_(ctx) {
    waiter_.attach(status_ready_, 1);  // AxisState (1 kHz) is taken when we look, not waited on
  }

  /// Takes everything that arrived; returns how many new ControllerStatus samples of the mount.
  std::size_t poll() {
    const std::string& id = ctx_.opts.mount_id;
    std::size_t n = 0;
    status_reader_.take_each([&](const lmt_ControllerStatus& s) {
      if (s.mount_id == nullptr || id != s.mount_id) return;
      StatusView v;
      v.t_ns = s.t_ns;
      v.mode = static_cast<int>(s.mode);
      v.controller = str_or_empty(s.controller);
      v.target = str_or_empty(s.target);
      v.fault_reason = str_or_empty(s.fault_reason);
      for (int i = 0; i < 2; ++i) {
        v.q[i] = s.q[i];
        v.qd[i] = s.qd[i];
        v.ref[i] = s.ref[i];
        v.err_arcsec[i] = s.err_arcsec[i];
      }
      v.on_target = s.on_target;
      v.fault = s.fault;
      v.parked = s.parked;
      v.estop = s.estop;
      v.offset_arcsec[0] = s.offset_arcsec[0];
      v.offset_arcsec[1] = s.offset_arcsec[1];
      v.steps = s.steps;
      v.switches = s.switches;
      status = std::move(v);
      ++n;
    });
    if (n > 0) {
      status_rx_ns = Clock::monotonic_ns();
      if (first_status_rx_ns == 0) first_status_rx_ns = status_rx_ns;
      status_count += n;
    }
    axis_reader_.take_each([&](const lmt_AxisState& s) {
      if (s.mount_id == nullptr || id != s.mount_id) return;
      AxisView v;
      v.t_ns = s.t_ns;
      v.seq = s.seq;
      for (int i = 0; i < 2; ++i) {
        v.q[i] = s.q[i];
        v.qd[i] = s.qd[i];
      }
      v.braked = s.braked;
      v.fault = s.fault;
      v.fault_reason = str_or_empty(s.fault_reason);
      v.commands_received = s.commands_received;
      v.deadline_misses = s.deadline_misses;
      v.latency_us_p50 = s.latency_us_p50;
      v.latency_us_p99 = s.latency_us_p99;
      axis = std::move(v);  // samples come oldest first: the last one is the latest
    });
    clock_reader_.take_each([&](const lmt_SimClock& s) {
      if (s.mount_id == nullptr || id != s.mount_id) return;
      clock = ClockView{s.t_ns, s.step, s.step_s};
    });
    mirror_reader_.take_each([&](const lmt_MirrorStatus& s) {
      if (s.mount_id == nullptr || id != s.mount_id) return;
      mirror = MirrorView{static_cast<int>(s.state), s.omega_rad_s,        s.omega_ref_rad_s,
                          s.focal_length_m,        s.focal_length_target_m, s.focal_error_um,
                          s.depth_of_focus_um,     s.ready,                 s.fault,
                          str_or_empty(s.fault_reason)};
    });
    return n;
  }

  /// Waits for the first ControllerStatus until `deadline`; then gives the plant's AxisState and
  /// SimClock up to 1 s more (never past the deadline). False: no status (or interrupted).
  bool wait_first(std::int64_t deadline) {
    poll();
    while (!status && !ctx_.stopped() && Clock::monotonic_ns() < deadline) {
      waiter_.wait(deadline, std::chrono::milliseconds(100));
      poll();
    }
    if (!status) return false;
    const std::int64_t extra = std::min(deadline, Clock::monotonic_ns() + 1000 * kMs);
    while ((!axis || !clock) && !ctx_.stopped() && Clock::monotonic_ns() < extra) {
      waiter_.wait(extra, std::chrono::milliseconds(10));
      poll();
    }
    return true;
  }

  /// Sleeps until `deadline` (monotonic ns) or a signal, taking what arrives.
  void sleep_until(std::int64_t deadline) {
    while (!ctx_.stopped() && Clock::monotonic_ns() < deadline) {
      waiter_.wait(deadline, std::chrono::milliseconds(200));
      poll();
    }
  }
  /// Waits for new ControllerStatus samples (at most `max`, never past `deadline`).
  void wait_status(std::int64_t deadline, std::chrono::nanoseconds max) {
    waiter_.wait(deadline, max);
    poll();
  }

  double status_age_s() const { return static_cast<double>(Clock::monotonic_ns() - status_rx_ns) / 1e9; }

  std::optional<StatusView> status;
  std::optional<AxisView> axis;
  std::optional<ClockView> clock;
  std::optional<MirrorView> mirror;
  std::int64_t status_rx_ns = 0, first_status_rx_ns = 0;
  std::size_t status_count = 0;

 private:
  Context& ctx_;
  dds::Reader<lmt_ControllerStatus> status_reader_;
  dds::Reader<lmt_AxisState> axis_reader_;
  dds::Reader<lmt_SimClock> clock_reader_;
  dds::Reader<lmt_MirrorStatus> mirror_reader_;
  dds::ReadCondition status_ready_;
  Waiter waiter_;
};

/// One status print as JSON. q and qd come from the latest AxisState (the instant of t_s and utc)
/// when the plant's state arrived, else from ControllerStatus; ref and err from ControllerStatus.
/// fault is the controller's or the plant's (fault_reason says whose).
OJson status_json(const StatusMonitor& m, const std::string& mount_id) {
  const StatusView& s = *m.status;
  const AxisView* a = m.axis ? &*m.axis : nullptr;
  const double* q = a ? a->q : s.q;
  const double* qd = a ? a->qd : s.qd;
  OJson j;
  j["mount_id"] = mount_id;
  j["t_s"] = a && m.clock ? OJson(static_cast<double>(a->seq) * m.clock->step_s) : OJson(nullptr);
  j["utc"] = a ? OJson(format_utc_iso8601(a->t_ns, 3)) : OJson(nullptr);
  j["mode"] = mode_name(s.mode);
  j["controller"] = s.controller;
  j["target"] = s.target;
  j["q_deg"] = {q[0] * kRadToDeg, q[1] * kRadToDeg};
  j["qd_deg_s"] = {qd[0] * kRadToDeg, qd[1] * kRadToDeg};
  j["ref_deg"] = {wrap360(s.ref[0] * kRadToDeg), s.ref[1] * kRadToDeg};
  j["err_arcsec"] = {s.err_arcsec[0], s.err_arcsec[1]};
  j["on_target"] = s.on_target;
  j["parked"] = s.parked;
  j["estop"] = s.estop;
  j["offset_arcsec"] = {s.offset_arcsec[0], s.offset_arcsec[1]};
  const bool plant_fault = a && a->fault;
  j["fault"] = s.fault || plant_fault;
  j["fault_reason"] = s.fault ? s.fault_reason : plant_fault ? "plant: " + a->fault_reason : std::string();
  if (a)
    j["loop"] = {{"steps", a->seq},
                 {"deadline_misses", a->deadline_misses},
                 {"latency_us_p50", a->latency_us_p50},
                 {"latency_us_p99", a->latency_us_p99},
                 {"commands_received", a->commands_received}};
  else
    j["loop"] = nullptr;
  j["braked"] = a ? OJson(a->braked) : OJson(nullptr);
  j["controller_steps"] = s.steps;
  j["switches"] = s.switches;
  j["status_utc"] = format_utc_iso8601(s.t_ns, 3);
  j["status_age_s"] = std::round(m.status_age_s() * 1000) / 1000;
  if (m.mirror) {
    const MirrorView& v = *m.mirror;
    j["mirror"] = {{"state", mirror_state_name(v.state)},
                   {"omega_rad_s", v.omega},
                   {"omega_ref_rad_s", v.omega_ref},
                   {"focal_length_m", v.focal_length},
                   {"focal_length_target_m", v.focal_target},
                   {"focal_error_um", v.focal_error_um},
                   {"depth_of_focus_um", v.dof_um},
                   {"ready", v.ready},
                   {"fault", v.fault},
                   {"fault_reason", v.fault_reason}};
  } else {
    j["mirror"] = nullptr;
  }
  return j;
}

void print_status_human(const StatusMonitor& m, const std::string& mount_id) {
  const StatusView& s = *m.status;
  const AxisView* a = m.axis ? &*m.axis : nullptr;
  const double* q = a ? a->q : s.q;
  const double* qd = a ? a->qd : s.qd;
  std::printf("mount %s", mount_id.c_str());
  if (a) {
    std::printf("  %s", format_utc_iso8601(a->t_ns, 3).c_str());
    if (m.clock) std::printf("  t = %.3f s", static_cast<double>(a->seq) * m.clock->step_s);
  } else {
    std::printf("  (no AxisState from the plant; status of %s)", format_utc_iso8601(s.t_ns, 3).c_str());
  }
  std::printf("\n  mode %s  law %s  target %s  on target: %s\n", mode_name(s.mode),
              s.controller.empty() ? "-" : s.controller.c_str(), s.target.empty() ? "-" : s.target.c_str(),
              s.on_target ? "yes" : "no");
  std::printf("  %-9s %14s %14s %14s %12s\n", "axis", "q [deg]", "qd [deg/s]", "ref [deg]", "err [\"]");
  const char* names[2] = {"azimuth", "altitude"};
  for (int i = 0; i < 2; ++i)
    std::printf("  %-9s %14.6f %14.6f %14.6f %12.3f\n", names[i], q[i] * kRadToDeg, qd[i] * kRadToDeg,
                i == 0 ? wrap360(s.ref[0] * kRadToDeg) : s.ref[1] * kRadToDeg, s.err_arcsec[i]);
  if (a)
    std::printf("  loop: %llu steps, %llu deadline misses, latency p50 %.1f us, p99 %.1f us%s\n",
                static_cast<unsigned long long>(a->seq), static_cast<unsigned long long>(a->deadline_misses),
                a->latency_us_p50, a->latency_us_p99, a->braked ? ", braked" : "");
  if (s.estop) std::printf("  EMERGENCY STOP latched: axes braked until 'reset'\n");
  if (s.parked) std::printf("  parked: motion commands refused until 'unpark'\n");
  if (s.offset_arcsec[0] != 0 || s.offset_arcsec[1] != 0)
    std::printf("  pointing offset: az %.3f\", alt %.3f\"\n", s.offset_arcsec[0], s.offset_arcsec[1]);
  if (s.fault) std::printf("  FAULT (controller): %s\n", s.fault_reason.c_str());
  if (a && a->fault) std::printf("  FAULT (plant): %s\n", a->fault_reason.c_str());
  if (!s.fault && !(a && a->fault)) std::printf("  fault: none\n");
  if (m.mirror) {
    const MirrorView& v = *m.mirror;
    std::printf("  mirror: %s  rate %.6f rad/s (ref %.6f)  focal length %.6f m (target %.6f, error %.2f um, "
                "depth of focus +-%.2f um)%s\n",
                mirror_state_name(v.state), v.omega, v.omega_ref, v.focal_length,
                v.focal_target, v.focal_error_um, v.dof_um, v.fault ? ("  FAULT: " + v.fault_reason).c_str() : "");
  }
  if (m.status_age_s() > 2.0) std::printf("  (stale: last ControllerStatus %.1f s ago)\n", m.status_age_s());
}

void print_status(const StatusMonitor& m, const Options& o) {
  if (o.json) std::printf("%s\n", status_json(m, o.mount_id).dump().c_str());
  else print_status_human(m, o.mount_id);
  std::fflush(stdout);
}

void no_status_message(const Context& ctx) {
  std::fprintf(stderr,
               "lmtctl: no ControllerStatus from mount '%s' on %s within %s s (is lmt-axis-controller running?)\n",
               ctx.opts.mount_id.c_str(), ctx.domain_text().c_str(), num(ctx.opts.timeout_s).c_str());
}

int run_status(Context& ctx, bool watch) {
  StatusMonitor m(ctx);
  if (!m.wait_first(Clock::monotonic_ns() + ctx.timeout_ns())) {
    if (ctx.stopped()) return watch ? kExitOk : kExitInterrupted;
    no_status_message(ctx);
    return kExitNothing;
  }
  if (ctx.stopped()) return watch ? kExitOk : kExitInterrupted;
  print_status(m, ctx.opts);
  if (!watch) return kExitOk;
  std::int64_t next = Clock::monotonic_ns();
  for (;;) {
    next += 1000 * kMs;
    m.sleep_until(next);
    if (ctx.stopped()) return kExitOk;
    if (!ctx.opts.json) std::printf("\n");
    print_status(m, ctx.opts);
  }
}

/// wait on-target. The first sample may be the controller's last one from before a command just
/// sent (transient-local history): its on_target counts once a newer sample confirms it or after
/// 0.5 s without one.
int run_wait_on_target(Context& ctx) {
  StatusMonitor m(ctx);
  const std::int64_t deadline = Clock::monotonic_ns() + ctx.timeout_ns();
  if (!m.wait_first(deadline)) {
    if (ctx.stopped()) return kExitInterrupted;
    no_status_message(ctx);
    return kExitNothing;
  }
  const std::int64_t confirm_ns = std::min<std::int64_t>(500 * kMs, ctx.timeout_ns() / 2);
  for (;;) {
    if (ctx.stopped()) return kExitInterrupted;
    const auto now = Clock::monotonic_ns();
    if (m.status->on_target && (m.status_count >= 2 || now - m.first_status_rx_ns >= confirm_ns)) {
      if (ctx.opts.json) {
        std::printf("%s\n", status_json(m, ctx.opts.mount_id).dump().c_str());
      } else {
        std::printf("mount %s on target (%s, err %.3f\", %.3f\")\n", ctx.opts.mount_id.c_str(),
                    mode_name(m.status->mode), m.status->err_arcsec[0], m.status->err_arcsec[1]);
      }
      std::fflush(stdout);
      return kExitOk;
    }
    if (now >= deadline) {
      std::fprintf(stderr, "lmtctl: mount '%s' not on target within %s s (mode %s, err %.3f\", %.3f\"%s%s)\n",
                   ctx.opts.mount_id.c_str(), num(ctx.opts.timeout_s).c_str(), mode_name(m.status->mode),
                   m.status->err_arcsec[0], m.status->err_arcsec[1], m.status->fault ? ", fault: " : "",
                   m.status->fault ? m.status->fault_reason.c_str() : "");
      return kExitNothing;
    }
    m.wait_status(deadline, std::chrono::milliseconds(50));
  }
}

// ------------------------------------------------------------------------------------------------
// Events

const char* severity_name(int s) {
  static const char* names[] = {"INFO", "WARNING", "ERROR"};
  return s >= 0 && s <= 2 ? names[s] : "?";
}

/// Prints the mount's events: the recent ones every daemon keeps (transient-local, 100 each),
/// received within 1 s (they arrive with discovery; --timeout if shorter); --watch: then every
/// new one until stopped.
int run_events(Context& ctx, bool watch) {
  dds::Reader<lmt_Event> reader(ctx.bus.participant, ctx.bus.event, dds::qos::events());
  dds::ReadCondition ready(reader);
  Waiter w(ctx);
  w.attach(ready, 1);
  const double window_s = std::min(1.0, ctx.opts.timeout_s);
  const std::int64_t until = Clock::monotonic_ns() + seconds_to_ns(window_s);
  std::size_t n = 0;
  for (;;) {
    reader.take_each([&](const lmt_Event& e) {
      if (e.mount_id == nullptr || ctx.opts.mount_id != e.mount_id) return;
      ++n;
      if (ctx.opts.json) {
        OJson j{{"t_ns", e.t_ns},          {"utc", e.t_ns > 0 ? format_utc_iso8601(e.t_ns, 3) : ""},
                {"source", str_or_empty(e.source)}, {"severity", severity_name(e.severity)},
                {"code", str_or_empty(e.code)},     {"text", str_or_empty(e.text)}};
        std::printf("%s\n", j.dump().c_str());
      } else {
        std::printf("%s %-7s %-19s %-16s %s\n", e.t_ns > 0 ? format_utc_iso8601(e.t_ns, 3).c_str() : "-",
                    severity_name(e.severity), str_or_empty(e.source).c_str(), str_or_empty(e.code).c_str(),
                    str_or_empty(e.text).c_str());
      }
      std::fflush(stdout);
    });
    if (ctx.stopped()) return watch ? kExitOk : kExitInterrupted;
    if (!watch && Clock::monotonic_ns() >= until) break;
    w.wait(watch ? Clock::monotonic_ns() + seconds_to_ns(1) : until, std::chrono::milliseconds(200));
  }
  if (n == 0 && !ctx.opts.json) std::printf("no events from mount '%s' on %s\n", ctx.opts.mount_id.c_str(),
                                            ctx.domain_text().c_str());
  return kExitOk;
}

// ------------------------------------------------------------------------------------------------
// Commands

std::string make_command_id() {
  static std::atomic<unsigned> counter{0};
  char host[256] = {0};
  if (gethostname(host, sizeof host - 1) != 0 || host[0] == '\0') std::snprintf(host, sizeof host, "host");
  return std::string(host) + "-" + std::to_string(getpid()) + "-" + std::to_string(Clock::monotonic_ns()) + "-" +
         std::to_string(++counter);
}

int run_command(Context& ctx, const Plan& plan) {
  const Options& o = ctx.opts;
  const std::string& name = plan.command;
  // The ack reader before the command writer: discovered first, so the owner knows it when it answers.
  dds::Reader<lmt_CommandAck> ack_reader(ctx.bus.participant, ctx.bus.command_ack, dds::qos::command());
  dds::Writer<lmt_OperatorCommand> writer(ctx.bus.participant, ctx.bus.operator_command, dds::qos::command());
  dds::ReadCondition ack_ready(ack_reader);
  Waiter sleeper(ctx);  // the stop guard only: for polling the matched status
  Waiter acks(ctx);
  acks.attach(ack_ready, 1);

  // 1. Someone listens: our writer matched an OperatorCommand reader.
  const std::int64_t match_deadline = Clock::monotonic_ns() + ctx.timeout_ns();
  while (writer.matched() == 0 && !ctx.stopped() && Clock::monotonic_ns() < match_deadline)
    sleeper.wait(match_deadline, std::chrono::milliseconds(5));
  if (ctx.stopped()) return kExitInterrupted;
  if (writer.matched() == 0) {
    std::fprintf(stderr, "lmtctl: no owner for '%s' on %s (no OperatorCommand reader within %s s; is %s running?)\n",
                 name.c_str(), ctx.domain_text().c_str(), num(o.timeout_s).c_str(), owner_hint(name).c_str());
    return kExitNothing;
  }
  // 2. Every daemon reads OperatorCommand, and the first one matched need not be the owner. The
  //    command and its acks are volatile: a command written before the owner's reader matched
  //    never reaches it. Discovery of the other daemons follows within milliseconds, so wait until
  //    the matches (writer and ack reader) have not changed for kSettleNs, at most kSettleMaxNs.
  constexpr std::int64_t kSettleNs = 250 * kMs, kSettleMaxNs = 2000 * kMs;
  const std::int64_t first_match = Clock::monotonic_ns();
  std::int64_t last_change = first_match;
  auto counts = std::make_pair(writer.matched(), ack_reader.matched());
  for (;;) {
    const std::int64_t now = Clock::monotonic_ns();
    if (ctx.stopped()) return kExitInterrupted;
    if (now - last_change >= kSettleNs && counts.second > 0) break;
    if (now - first_match >= kSettleMaxNs) break;
    sleeper.wait(first_match + kSettleMaxNs, std::chrono::milliseconds(5));
    const auto c = std::make_pair(writer.matched(), ack_reader.matched());
    if (c != counts) {
      counts = c;
      last_change = Clock::monotonic_ns();
    }
  }
  spdlog::debug("{} OperatorCommand reader(s), {} CommandAck writer(s) matched after {:.1f} ms", counts.first,
                counts.second, static_cast<double>(Clock::monotonic_ns() - first_match) / 1e6);
  if (counts.second == 0) spdlog::warn("no CommandAck writer matched; sending anyway");

  // 3. Send.
  const std::string id = o.command_id.value_or(make_command_id());
  const std::string args = plan.args.dump();
  lmt_OperatorCommand cmd{};
  cmd.mount_id = service::c_str(o.mount_id);
  cmd.command_id = service::c_str(id);
  cmd.t_ns = Clock::wall_now();
  cmd.name = service::c_str(name);
  cmd.args = service::c_str(args);
  writer.write(cmd);
  spdlog::info("sent {} {} {} to mount '{}' on domain {}", name, id, args, o.mount_id, o.domain);

  // 4. The acks of this command id. An expected duration extends the wait by that much.
  std::int64_t deadline = Clock::monotonic_ns() + ctx.timeout_ns();
  for (;;) {
    std::optional<int> final_state;
    std::string owner, reason;
    ack_reader.take_each([&](const lmt_CommandAck& a) {
      if (final_state || a.mount_id == nullptr || o.mount_id != a.mount_id || a.command_id == nullptr ||
          id != a.command_id)
        return;
      const int st = static_cast<int>(a.state);
      if (st == lmt_ACK_ACCEPTED || st == lmt_ACK_IN_PROGRESS) {
        if (a.expected_duration_s > 0 && std::isfinite(a.expected_duration_s))
          deadline = std::max(deadline, Clock::monotonic_ns() + seconds_to_ns(a.expected_duration_s) +
                                            ctx.timeout_ns());
        if (!o.json) {
          std::printf("%s %s: %s by %s", name.c_str(), id.c_str(), ack_name(st), str_or_empty(a.owner).c_str());
          if (a.expected_duration_s > 0) std::printf(" (expected %s s)", num(a.expected_duration_s).c_str());
          if (a.reason && *a.reason) std::printf(": %s", a.reason);
          std::printf("\n");
          std::fflush(stdout);
        }
        return;
      }
      final_state = st;
      owner = str_or_empty(a.owner);
      reason = str_or_empty(a.reason);
    });
    if (final_state) {
      const int st = *final_state;
      if (o.json) {
        OJson j;
        j["command_id"] = id;
        j["command"] = name;
        j["state"] = ack_name(st);
        j["owner"] = owner;
        j["reason"] = reason;
        std::printf("%s\n", j.dump().c_str());
      } else if (st == lmt_ACK_COMPLETE) {
        std::printf("%s %s: COMPLETE by %s\n", name.c_str(), id.c_str(), owner.c_str());
      }
      std::fflush(stdout);
      if (st == lmt_ACK_COMPLETE) return kExitOk;
      std::fprintf(stderr, "lmtctl: %s %s: %s by %s: %s\n", name.c_str(), id.c_str(), ack_name(st), owner.c_str(),
                   reason.empty() ? "(no reason given)" : reason.c_str());
      return st == lmt_ACK_TIMEOUT ? kExitNothing : kExitUsage;
    }
    if (ctx.stopped()) {
      std::fprintf(stderr, "lmtctl: interrupted; '%s' (%s) was sent, its outcome is unknown\n", name.c_str(),
                   id.c_str());
      return kExitInterrupted;
    }
    if (Clock::monotonic_ns() >= deadline) {
      std::fprintf(stderr, "lmtctl: no answer from the owner of '%s' within %s s (command id %s)\n", name.c_str(),
                   num(o.timeout_s).c_str(), id.c_str());
      return kExitNothing;
    }
    acks.wait(deadline, std::chrono::milliseconds(200));
  }
}

int execute(const Plan& plan, const Options& o, service::ShutdownSignal& shutdown) {
  Context ctx(o, shutdown);
  if (plan.command == "status") return run_status(ctx, plan.watch);
  if (plan.command == "wait") return run_wait_on_target(ctx);
  if (plan.command == "events") return run_events(ctx, plan.watch);
  return run_command(ctx, plan);
}

}  // namespace

int main(int argc, char** argv) {
  service::ShutdownSignal shutdown;  // first: blocks SIGINT/SIGTERM for every later thread
  shutdown.on_signal([] {
    if (const dds_entity_t h = g_stop_guard.load(); h > 0) dds_set_guardcondition(h, true);
  });
  CommandLine cli("lmtctl", "The LMT operator client.", all_flags());
  Options opts;
  Plan plan;
  try {
    cli.parse(argc, argv);
    if (cli.help_requested()) {
      std::fputs(kUsage, stdout);
      return kExitOk;
    }
    opts = read_options(cli);
    plan = make_plan(cli);
    setup_logging("lmtctl", opts.log_level);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "lmtctl: %s\n%s", e.what(), kUsage);
    return kExitUsage;
  }
  try {
    return execute(plan, opts, shutdown);
  } catch (const ConfigError& e) {
    std::fprintf(stderr, "lmtctl: %s\n", e.what());
    return kExitUsage;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "lmtctl: %s\n", e.what());
    return 1;
  }
}
