#include "service/colocation.hpp"

#include "util/config.hpp"

namespace lmt::service {

std::optional<std::string> flag_value(const std::vector<std::string>& args, const std::string& flag) {
  for (std::size_t i = 0; i + 1 < args.size(); ++i)
    if (args[i] == flag && args[i + 1].rfind("--", 0) != 0) return args[i + 1];
  return std::nullopt;
}

namespace {
/// "lmt-plant: X, lmt-axis-controller: (none)": what each part gives for one flag.
std::string each(const std::vector<ColocatedPart>& parts, const std::vector<std::optional<std::string>>& values) {
  std::string s;
  for (std::size_t i = 0; i < parts.size(); ++i)
    s += (i ? ", " : "") + parts[i].program + ": " + (values[i] ? "'" + *values[i] + "'" : std::string("(none)"));
  return s;
}
}  // namespace

std::optional<std::string> colocated_identity(const std::vector<ColocatedPart>& parts, const std::string& env_keystore,
                                              const std::string& env_identity) {
  std::vector<std::optional<std::string>> keystores, identities;
  for (const auto& p : parts) {
    auto ks = flag_value(p.args, "--keystore");
    if (!ks && !env_keystore.empty()) ks = env_keystore;
    keystores.push_back(ks);
    auto id = flag_value(p.args, "--identity");
    if (!id && !env_identity.empty()) id = env_identity;
    identities.push_back(id);
  }
  bool any = false, all = true;
  for (const auto& k : keystores) {
    any = any || k.has_value();
    all = all && k.has_value();
  }
  if (!any) {
    for (std::size_t i = 0; i < parts.size(); ++i)
      if (identities[i] && flag_value(parts[i].args, "--identity"))
        throw ConfigError("--identity: needs --keystore DIR (or LMT_KEYSTORE); " + each(parts, identities));
    return std::nullopt;
  }
  const auto differ = [](const std::vector<std::optional<std::string>>& v) {
    for (const auto& x : v)
      if (x && *x != *v.front()) return true;
    return false;
  };
  if (!all || differ(keystores))
    throw ConfigError("--keystore: the parts of one process share one keystore (DDS Security is configured per process); " +
                      each(parts, keystores));
  std::optional<std::string> id;
  for (const auto& x : identities)
    if (x) {
      if (id && *id != *x)
        throw ConfigError("--identity: the parts of one process authenticate as one identity (e.g. drive); " +
                          each(parts, identities));
      id = x;
    }
  if (id) return id;
  // Parts of one kind (a fleet's ephemerides in one process) are that daemon's identity.
  bool one_kind = true;
  for (const auto& p : parts) one_kind = one_kind && p.program == parts.front().program;
  const std::string& program = parts.front().program;
  if (one_kind) return program.rfind("lmt-", 0) == 0 ? program.substr(4) : program;
  return std::string("drive");
}

}  // namespace lmt::service
