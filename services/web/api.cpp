#include "web/api.hpp"

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>
#include <fstream>
#include <numbers>

#include "util/config.hpp"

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
      throw ApiError(400, key, "body: unknown field '" + key + "' (allowed: mount, name, args)");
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

std::string load_token(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw ConfigError("--token-file: cannot read '" + path + "'");
  std::string line;
  std::getline(in, line);
  const std::string token(trim(line));
  if (token.size() < 16) throw ConfigError("--token-file: the token in '" + path + "' must be at least 16 characters");
  return token;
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
