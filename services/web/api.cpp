#include "web/api.hpp"

#include "astro/bodies.hpp"

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>
#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <numbers>
#include <sstream>

#include <spdlog/fmt/fmt.h>

#include "client/command.hpp"
#include "util/config.hpp"
#include "util/log.hpp"

namespace lmt::web {

namespace {
constexpr double kRadToDeg = 180.0 / std::numbers::pi;

std::string allowed_names() {
  std::string s;
  for (const auto& n : client::operator_command_names()) s += (s.empty() ? "" : ", ") + n;
  return s;
}

std::string_view trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t' || s.front() == '\r' || s.front() == '\n'))
    s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t' || s.back() == '\r' || s.back() == '\n'))
    s.remove_suffix(1);
  return s;
}

/// A whole word as a finite double.
std::optional<double> number(std::string_view s) {
  if (!s.empty() && s.front() == '+') s.remove_prefix(1);
  double x = 0;
  const auto [p, ec] = std::from_chars(s.data(), s.data() + s.size(), x);
  if (s.empty() || ec != std::errc() || p != s.data() + s.size() || !std::isfinite(x)) return std::nullopt;
  return x;
}
}  // namespace

OJson error_json(const ApiError& e) { return OJson{{"error", e.what()}, {"field", e.field()}, {"status", e.status()}}; }

std::string check_mount_id(const std::string& id) {
  if (id.empty() || id.size() > 64) throw ApiError(400, "mount", "mount: 1 to 64 characters, got " + std::to_string(id.size()));
  for (const unsigned char c : id)
    if (c < 0x21 || c > 0x7e) throw ApiError(400, "mount", "mount: printable ASCII without spaces only");
  return id;
}

std::string refusal_field(const std::string& name, const std::string& reason) {
  const std::string prefix = name + ".";
  const auto colon = reason.find(':');
  if (reason.compare(0, prefix.size(), prefix) != 0 || colon == std::string::npos || colon <= prefix.size())
    return "args";
  const std::string f = reason.substr(prefix.size(), colon - prefix.size());
  const bool word = std::all_of(f.begin(), f.end(), [](char c) {
    return std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '.';
  });
  return word ? "args." + f : "args";
}

CommandRequest parse_command_request(std::string_view body, const std::string& default_mount) {
  OJson j;
  try {
    j = OJson::parse(body.begin(), body.end());
  } catch (const OJson::exception& e) {
    throw ApiError(400, "body", std::string("body: not JSON: ") + e.what());
  }
  if (!j.is_object())
    throw ApiError(400, "body",
                   std::string("body: must be a JSON object {\"mount\", \"name\", \"args\"}, not ") + j.type_name());
  for (const auto& [key, value] : j.items())
    if (key != "mount" && key != "name" && key != "args")
      throw ApiError(400, key.empty() ? "body" : key, "body: unknown field '" + key + "' (allowed: mount, name, args)");
  CommandRequest r;
  if (const auto m = j.find("mount"); m != j.end()) {
    if (!m->is_string()) throw ApiError(400, "mount", std::string("mount: must be a string, not ") + m->type_name());
    r.mount = check_mount_id(m->get<std::string>());
  } else {
    r.mount = default_mount;
  }
  const auto n = j.find("name");
  if (n == j.end()) throw ApiError(400, "name", "name: missing (one of: " + allowed_names() + ")");
  if (!n->is_string()) throw ApiError(400, "name", std::string("name: must be a string, not ") + n->type_name());
  r.name = n->get<std::string>();
  const auto& names = client::operator_command_names();
  if (std::find(names.begin(), names.end(), r.name) == names.end())
    throw ApiError(400, "name", "name: unknown command '" + r.name + "' (one of: " + allowed_names() + ")");
  if (const auto a = j.find("args"); a != j.end()) {
    if (!a->is_object()) throw ApiError(400, "args", std::string("args: must be a JSON object, not ") + a->type_name());
    r.args = *a;
  }
  return r;
}

std::optional<std::string> bearer_token(std::string_view header) {
  constexpr std::string_view kScheme = "Bearer ";
  if (header.size() <= kScheme.size() || header.substr(0, kScheme.size()) != kScheme) return std::nullopt;
  const std::string_view t = trim(header.substr(kScheme.size()));
  if (t.empty()) return std::nullopt;
  return std::string(t);
}

bool token_equal(std::string_view a, std::string_view b) {
  // Every byte of the longer one is looked at, whatever differs first.
  const std::size_t n = std::max(a.size(), b.size());
  unsigned diff = a.size() == b.size() ? 0u : 1u;
  for (std::size_t i = 0; i < n; ++i) {
    const unsigned char x = i < a.size() ? static_cast<unsigned char>(a[i]) : 0;
    const unsigned char y = i < b.size() ? static_cast<unsigned char>(b[i]) : 0;
    diff |= static_cast<unsigned>(x ^ y);
  }
  return diff == 0;
}

namespace {
constexpr std::size_t kMaxFileBytes = 64 * 1024;  ///< 64 operators' lines are far less
}  // namespace

std::vector<WebOperator> load_operators(const std::string& path) {
  // Opened first, then checked through the descriptor: the mode is the mode of what is read.
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC | O_NOCTTY);
  if (fd < 0) throw ConfigError("--token-file: cannot read '" + path + "': " + std::strerror(errno));
  struct stat st {};
  const bool stat_ok = ::fstat(fd, &st) == 0;
  std::string content;
  if (stat_ok && S_ISREG(st.st_mode) && (st.st_mode & 077) == 0) {
    char buf[4096];
    ssize_t n = 0;
    while (content.size() <= kMaxFileBytes && (n = ::read(fd, buf, sizeof buf)) > 0)
      content.append(buf, static_cast<std::size_t>(n));
  }
  ::close(fd);
  if (!stat_ok || !S_ISREG(st.st_mode)) throw ConfigError("--token-file: '" + path + "' is not a regular file");
  if ((st.st_mode & 077) != 0) {
    char mode[8];
    std::snprintf(mode, sizeof mode, "%04o", static_cast<unsigned>(st.st_mode & 07777));
    throw ConfigError("--token-file: '" + path + "' has mode " + mode +
                      ": group or others may read or change it, and the operator token must be private (as ssh requires of a "
                      "key); fix it with: chmod 600 '" + path + "' (and make new ones under umask 077)");
  }
  if (content.size() > kMaxFileBytes)
    throw ConfigError(fmt::format("--token-file: '{}' is larger than {} bytes", path, kMaxFileBytes));
  return parse_operators(content, path);
}

std::vector<WebOperator> parse_operators(const std::string& content, const std::string& path) {
  const auto at = [&](std::size_t line) { return fmt::format("--token-file: '{}' line {}: ", path, line); };
  std::vector<std::pair<std::size_t, std::vector<std::string>>> lines;  // (line number, its words)
  std::size_t number = 0;
  for (std::size_t pos = 0; pos <= content.size();) {
    const std::size_t end = std::min(content.find('\n', pos), content.size());
    const std::string_view line = trim(std::string_view(content).substr(pos, end - pos));
    ++number;
    pos = end + 1;
    if (line.empty() || line.front() == '#') continue;
    std::vector<std::string> words;
    std::istringstream in{std::string(line)};
    for (std::string w; in >> w;) words.push_back(w);
    lines.emplace_back(number, std::move(words));
  }
  const auto check_token = [&](std::size_t line, const std::string& token) {
    if (token.size() < 16)
      throw ConfigError(at(line) + "the token must be at least 16 characters (it has " + std::to_string(token.size()) +
                        ")");
  };
  std::vector<WebOperator> ops;
  if (lines.size() == 1 && lines.front().second.size() == 1) {  // the one shared token of old
    check_token(lines.front().first, lines.front().second.front());
    ops.push_back({"operator", true, lines.front().second.front()});
    return ops;
  }
  if (lines.empty()) throw ConfigError("--token-file: '" + path + "' names no operator (lines: NAME ROLE TOKEN)");
  for (const auto& [line, words] : lines) {
    if (words.size() != 3)
      throw ConfigError(at(line) + fmt::format("{} words; each line is NAME ROLE TOKEN (ROLE operator or observer)",
                                               words.size()));
    // A line's values are never said: a line with its columns swapped would show a token.
    try {
      client::check_operator_name(words[0], "NAME");
    } catch (const ConfigError&) {
      throw ConfigError(at(line) + "NAME is not an operator's name: 1 to 64 characters of A-Z a-z 0-9 . _ @ -");
    }
    if (words[1] != "operator" && words[1] != "observer")
      throw ConfigError(at(line) + "ROLE is neither operator nor observer (NAME ROLE TOKEN)");
    check_token(line, words[2]);
    for (const auto& o : ops) {
      if (o.name == words[0]) throw ConfigError(at(line) + "NAME is an earlier line's too; each person once");
      if (o.token == words[2]) throw ConfigError(at(line) + "this token is also " + o.name + "'s; each needs its own");
    }
    if (ops.size() == kMaxOperators)
      throw ConfigError(fmt::format("--token-file: '{}': more than {} operators", path, kMaxOperators));
    ops.push_back({words[0], words[1] == "operator", words[2]});
  }
  return ops;
}

const WebOperator* find_operator(const std::vector<WebOperator>& operators, std::string_view token) {
  const WebOperator* found = nullptr;
  for (const auto& o : operators)  // no early exit
    if (token_equal(token, o.token)) found = &o;
  return found;
}

namespace {
std::string lower(std::string s) {
  for (auto& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

/// "NAME" or "NAME:PORT" (NAME may be "[v6]") split; port nullopt when absent, -1 when malformed.
std::pair<std::string, std::optional<int>> split_host_port(std::string_view v) {
  std::string_view name = v;
  std::string_view port;
  bool has_port = false;
  if (!v.empty() && v.front() == '[') {
    const auto close = v.find(']');
    if (close == std::string_view::npos) return {std::string(v), -1};
    name = v.substr(0, close + 1);
    if (close + 1 < v.size()) {
      if (v[close + 1] != ':') return {std::string(v), -1};
      port = v.substr(close + 2);
      has_port = true;
    }
  } else if (const auto colon = v.rfind(':'); colon != std::string_view::npos) {
    name = v.substr(0, colon);
    port = v.substr(colon + 1);
    has_port = true;
  }
  if (!has_port) return {lower(std::string(name)), std::nullopt};
  int p = 0;
  const auto [end, ec] = std::from_chars(port.data(), port.data() + port.size(), p);
  if (port.empty() || ec != std::errc() || end != port.data() + port.size() || p < 1 || p > 65535)
    return {lower(std::string(name)), -1};
  return {lower(std::string(name)), p};
}

bool host_name_ok(std::string_view n) {
  if (n.size() >= 2 && n.front() == '[' && n.back() == ']') {
    const auto in = n.substr(1, n.size() - 2);
    return !in.empty() && in.size() <= 45 && std::all_of(in.begin(), in.end(), [](char c) {
      return std::isxdigit(static_cast<unsigned char>(c)) || c == ':' || c == '.';
    });
  }
  return !n.empty() && n.size() <= 253 && n.front() != '.' && n.front() != '-' &&
         std::all_of(n.begin(), n.end(), [](char c) { return std::isalnum(static_cast<unsigned char>(c)) || c == '.' || c == '-'; });
}
}  // namespace

std::pair<std::string, std::optional<int>> check_allowed_host(const std::string& value) {
  auto hp = split_host_port(value);
  if (!host_name_ok(hp.first) || (hp.second && *hp.second < 0))
    throw ConfigError("--allowed-host: '" + value +
                      "' is not NAME or NAME:PORT (NAME: 1-253 of A-Z a-z 0-9 . - or [IPv6]; PORT in [1, 65535])");
  return hp;
}

HostCheck::HostCheck(const std::string& bind_host, int port, const std::vector<std::string>& names) : port_(port) {
  for (const char* n : {"127.0.0.1", "localhost", "[::1]"}) allowed_.emplace_back(n, port);
  const std::string b = lower(bind_host.find(':') != std::string::npos && bind_host.front() != '[' ? "[" + bind_host + "]" : bind_host);
  if (std::none_of(allowed_.begin(), allowed_.end(), [&](const auto& a) { return a.first == b; }))
    allowed_.emplace_back(b, port);
  for (const auto& n : names) allowed_.push_back(check_allowed_host(n));
}

std::string HostCheck::allowed() const {
  std::string s;
  for (const auto& [name, p] : allowed_) {
    if (!s.empty()) s += ", ";
    s += name;
    s += p ? ":" : "[:";  // a configured NAME without a port: with the bind port or none
    s += std::to_string(p ? *p : port_);
    if (!p) s += "]";
  }
  return s;
}

void HostCheck::check(const std::optional<std::string>& host) const {
  if (!host || host->empty())
    throw ApiError(400, "Host", "Host: missing; this console answers requests for " + allowed() + " only");
  // (Not a structured binding: clang 14, the fuzz tree's compiler, cannot capture one in a lambda.)
  const auto host_port = split_host_port(trim(*host));
  const auto& name = host_port.first;
  const auto& port = host_port.second;
  const bool ok = (!port || *port > 0) && std::any_of(allowed_.begin(), allowed_.end(), [&](const auto& a) {
    if (a.first != name) return false;
    if (a.second) return port == a.second;
    return !port || *port == port_;
  });
  if (!ok)
    throw ApiError(421, "Host",
                   "Host: '" + std::string(trim(host->substr(0, 256))) + "' is not this console (allowed: " + allowed() +
                       "; more names with --allowed-host NAME)");
}

std::vector<std::pair<std::string, std::string>> security_headers(std::string_view csp) {
  std::string merged;
  std::size_t at = 0;
  while (at <= csp.size()) {  // each directive; an existing frame-ancestors is dropped
    const auto semi = std::min(csp.find(';', at), csp.size());
    const auto d = trim(csp.substr(at, semi - at));
    const auto name_end = std::min(d.find_first_of(" \t"), d.size());
    if (!d.empty() && lower(std::string(d.substr(0, name_end))) != "frame-ancestors")
      merged.append(merged.empty() ? "" : "; ").append(d);
    at = semi + 1;
  }
  merged.append(merged.empty() ? "" : "; ").append("frame-ancestors 'none'");
  return {{"Content-Security-Policy", merged}, {"X-Frame-Options", "DENY"}, {"X-Content-Type-Options", "nosniff"}};
}

std::string sse_frame(std::string_view event, std::string_view data) {
  std::string s;
  s.reserve(event.size() + data.size() + 16);
  s.append("event: ").append(event).append("\ndata: ").append(data).append("\n\n");
  return s;
}

OJson catalogue_json(const astro::Catalogue& catalogue) {
  std::vector<const astro::Star*> stars;
  for (const auto& s : catalogue.stars()) stars.push_back(&s);
  std::stable_sort(stars.begin(), stars.end(), [](const auto* a, const auto* b) { return a->vmag < b->vmag; });
  OJson out = OJson::array();
  for (const auto* s : stars)
    out.push_back({{"name", s->name}, {"ra_deg", s->ra_rad * kRadToDeg}, {"dec_deg", s->dec_rad * kRadToDeg},
                   {"vmag", s->vmag}});
  return out;
}

std::optional<astro::Star> target_star(const astro::Catalogue& catalogue, const std::string& target) {
  if (target.empty()) return std::nullopt;
  // "RA 152.0930 Dec +11.9672" (service/operator_args.cpp names coordinates so).
  std::string_view t = target;
  if (t.substr(0, 3) == "RA ") {
    const auto dec_at = t.find(" Dec ");
    if (dec_at == std::string_view::npos) return std::nullopt;
    const auto ra = number(trim(t.substr(3, dec_at - 3)));
    const auto dec = number(trim(t.substr(dec_at + 5)));
    if (!ra || !dec) return std::nullopt;
    try {
      return astro::star_from_radec(*ra, *dec, target);
    } catch (const ConfigError&) {
      return std::nullopt;
    }
  }
  // A body's track is named by the body ("moon", "jupiter", ...; tracking::Track::target).
  for (const auto& b : astro::body_names())
    if (b == target) return astro::body_target(astro::body_from_string(b));
  for (const auto& s : catalogue.stars()) {
    if (s.name.size() != target.size()) continue;
    if (std::equal(s.name.begin(), s.name.end(), target.begin(),
                   [](char a, char b) { return std::tolower(static_cast<unsigned char>(a)) ==
                                               std::tolower(static_cast<unsigned char>(b)); }))
      return s;
  }
  return std::nullopt;
}

}  // namespace lmt::web
