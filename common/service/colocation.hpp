#pragma once
// Several daemons in one process (lmt-drive, issue 26): what their command lines must agree on.
#include <optional>
#include <string>
#include <vector>

namespace lmt::service {

/// One daemon's command line inside a co-located process: its program name and its arguments
/// (without argv[0]).
struct ColocatedPart {
  std::string program;
  std::vector<std::string> args;
};

/// The one DDS Security identity of a process that runs several daemons. Cyclone configures DDS
/// Security per domain, and every participant of a process on one domain must authenticate
/// alike, so the parts share one keystore and one identity: every part's --keystore (else
/// $LMT_KEYSTORE) is the same directory, and every --identity given (else $LMT_IDENTITY) is the
/// same name, by default `drive` (deploy/pki.sh grants it exactly the union of the plant's and
/// the two controllers' topics), or, when every part is the same daemon, that daemon's own. Returns the identity to run as, or nullopt when no part is
/// secured; throws ConfigError naming the flag and the parts that differ. `env_keystore` and
/// `env_identity` are the environment's values (empty: unset).
std::optional<std::string> colocated_identity(const std::vector<ColocatedPart>& parts, const std::string& env_keystore,
                                              const std::string& env_identity);

/// The value after `--flag` in `args`, if given (a daemon's CommandLine takes values as the next
/// word only, and refuses a value that starts with "--").
std::optional<std::string> flag_value(const std::vector<std::string>& args, const std::string& flag);

}  // namespace lmt::service
