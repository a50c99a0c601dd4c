#pragma once
// lmtctl's command building: its command line, checked and turned into what to do (a command name
// and its JSON arguments, as OperatorCommand carries them), before any DDS entity exists. No DDS:
// services/lmtctl sends what this builds; tests/unit/test_lmtctl checks it. lmtctl checks syntax
// only; the owner validates ranges and says why (but --ra and --dec are parsed here, whole, by
// astro/coordinates: the forms and their ranges are one grammar).
#include <optional>
#include <string>
#include <vector>

#include "astro/coordinates.hpp"
#include "util/cli.hpp"
#include "util/config.hpp"

namespace lmt::client {

using OJson = nlohmann::ordered_json;  // output keeps the documented field order

// Exit status: 0 done; 1 internal error; 2 bad usage, or the owner rejected / failed the command;
// 3 nothing within --timeout (no status, no owner, no answer, not on target, owner TIMEOUT);
// 130 interrupted by SIGINT/SIGTERM while a command or a wait was pending (status --watch: 0).
constexpr int kExitOk = 0;
constexpr int kExitInternal = 1;
constexpr int kExitUsage = 2;  // also: rejected / failed by the owner
constexpr int kExitNothing = 3;
constexpr int kExitInterrupted = 130;

extern const char* const kUsage;

/// The global flags.
struct Options {
  int domain = 0;
  std::string mount_id = "lmt1";
  bool json = false;
  double timeout_s = 5;
  bool timeout_given = false;  ///< --timeout on the command line (wait on-target: it wins over the ETA)
  bool no_wait = false;        ///< --no-wait: a long command returns at its first IN_PROGRESS
  std::optional<std::string> command_id;
  std::string log_level = "warn";
  std::optional<std::string> keystore;  ///< DDS Security (else LMT_KEYSTORE; neither: plain DDS)
  std::optional<std::string> identity;  ///< in the keystore (else LMT_IDENTITY)
  std::string operator_name;  ///< --operator, else the login name: OperatorCommand.operator_name
};

/// An operator's name (lmtctl --operator, a web token's name): 1 to 64 characters of A-Z a-z 0-9
/// . _ @ -; else ConfigError naming `field` and the form.
void check_operator_name(const std::string& name, const std::string& field);
/// The login name of the effective user (getpwuid, else $LOGNAME, $USER; else "uid<N>").
std::string login_name();

/// What to do, fully checked.
struct Plan {
  std::string command;  ///< status | wait | events | an OperatorCommand name
  OJson args = OJson::object();
  bool watch = false;
  bool all = false;  ///< status --all: every mount seen on the domain
};

/// Typed builders of the operator commands (lmtctl's command line, the INDI driver and lmt-web
/// build through them): the command's name and its JSON arguments as the owners parse them
/// (service/operator_args). A number that is not finite is refused here (ConfigError naming the
/// argument); ranges are the owner's to check, and it says why.
namespace build {
Plan track_star(const std::string& star, std::optional<double> duration_s = {});
Plan track_body(const std::string& body, std::optional<double> duration_s = {});
/// Right ascension and declination, degrees, in `frame`: ICRS (the args carry none, as before)
/// or apparent ("frame": "apparent"; the owner turns it into ICRS at its clock, astro::to_icrs).
Plan track_radec(double ra_deg, double dec_deg, std::optional<double> duration_s = {},
                 astro::Frame frame = astro::Frame::icrs);
/// `pointing-sync`: the mount points at these coordinates now (as track_radec's).
Plan pointing_sync(double ra_deg, double dec_deg, astro::Frame frame = astro::Frame::icrs);
/// `guide` or `jog` (`name`): north, south, east or west on the sky for duration_ms at `rate`
/// times the sidereal rate (the owner's default without one).
Plan guide(const std::string& name, const std::string& direction, double duration_ms,
           std::optional<double> rate = std::nullopt);
Plan slew(double az_deg, double alt_deg);
Plan offset(double daz_arcsec, double dalt_arcsec);
Plan mirror_focal_length(double focal_length_m);
Plan controller(const std::string& law);
/// `ack_alarm`: an operator acknowledges the alarm (source, code) of the mount's list.
Plan ack_alarm(const std::string& source, const std::string& code);
/// stop, estop, reset, park, unpark, mirror-stop: no arguments.
Plan bare(const std::string& command);
}  // namespace build

/// Every flag lmtctl knows (global and per command).
std::vector<CommandLine::Flag> all_flags();
/// The global flags of a parsed command line; ConfigError naming the flag.
Options read_options(const CommandLine& cli);
/// Checks the command, its words and flags, and builds its JSON arguments; ConfigError otherwise.
Plan make_plan(const CommandLine& cli);

/// The whole command line: argv as main() gets it. help: --help was given (nothing else is read).
struct Invocation {
  Options options;
  Plan plan;
  bool help = false;
};
Invocation parse_invocation(int argc, char** argv);
/// The same, from words (without the program name): for tests.
Invocation parse_invocation(const std::vector<std::string>& words);

/// Every OperatorCommand name an owner answers (what make_plan builds; lmt-web accepts these).
const std::vector<std::string>& operator_command_names();

/// The daemon expected to own each command (only for messages; the bus decides who answers).
std::string owner_hint(const std::string& command);
/// The DDS Security identities that may own `command`: owner_hint's daemon, and `drive` (lmt-drive,
/// the plant and both controllers in one process) for the controllers' commands.
std::vector<std::string> owner_identities(const std::string& command);

}  // namespace lmt::client
