#include "util/config.hpp"

#include <cmath>
#include <cstdlib>
#include <fstream>
#include <sstream>

namespace lmt {

Json load_json_file(const std::filesystem::path& path) {
  std::ifstream in(path);
  if (!in) throw ConfigError("cannot open config file '" + path.string() + "'");
  try {
    return Json::parse(in, nullptr, true, /*ignore_comments=*/false);
  } catch (const Json::exception& e) {  // a syntax error, or a number too large for a double (fuzz finding)
    throw ConfigError("config file '" + path.string() + "' is not valid JSON: " + e.what());
  }
}

Json parse_json_text(std::string_view text, std::string_view what) {
  try {
    return Json::parse(text);
  } catch (const Json::exception& e) {  // a syntax error, or a number too large for a double (fuzz finding)
    throw ConfigError(std::string(what) + " is not valid JSON: " + e.what());
  }
}

std::filesystem::path default_deploy_dir() {
  if (const char* env = std::getenv("LMT_DEPLOY_DIR"); env != nullptr && *env != '\0') return env;
  return LMT_DEPLOY_DIR;
}

std::string format_number(double x, int digits) {
  std::ostringstream s;
  s.precision(digits);
  s << x;
  return s.str();
}

bool Range::contains(double v) const {
  if (!std::isfinite(v)) return false;
  if (lo_open ? !(v > lo) : !(v >= lo)) return false;
  if (hi_open ? !(v < hi) : !(v <= hi)) return false;
  return true;
}

std::string Range::describe() const {
  auto fmt = [](double x) { return std::isinf(x) ? std::string(x > 0 ? "inf" : "-inf") : format_number(x); };
  return std::string(lo_open || std::isinf(lo) ? "(" : "[") + fmt(lo) + ", " + fmt(hi) +
         (hi_open || std::isinf(hi) ? ")" : "]") + " (finite)";
}

ObjectReader::ObjectReader(const Json& object, std::string context) : object_(object), context_(std::move(context)) {
  if (!object_.is_object()) throw ConfigError(context_ + ": expected a JSON object, got " + object_.type_name());
}

bool ObjectReader::has(std::string_view key) const { return object_.contains(key); }

const Json& ObjectReader::get(std::string_view key) const {
  auto it = object_.find(key);
  if (it == object_.end()) throw ConfigError(field(key) + ": required field is missing");
  read_.emplace(key);
  return *it;
}

double ObjectReader::check_number(const Json& v, const std::string& name, Range range) const {
  if (!v.is_number()) throw ConfigError(name + ": expected a number, got " + v.type_name());
  const double x = v.get<double>();
  if (!range.contains(x)) {
    std::ostringstream s;
    s << name << ": " << x << " is outside the allowed range " << range.describe();
    throw ConfigError(s.str());
  }
  return x;
}

double ObjectReader::number(std::string_view key, Range range) const {
  return check_number(get(key), field(key), range);
}

double ObjectReader::number_or(std::string_view key, Range range, double fallback) const {
  return has(key) ? number(key, range) : fallback;
}

std::vector<double> ObjectReader::numbers(std::string_view key, std::size_t count, Range range) const {
  const Json& v = get(key);
  if (!v.is_array() || v.size() != count)
    throw ConfigError(field(key) + ": expected an array of " + std::to_string(count) + " numbers");
  std::vector<double> out;
  out.reserve(count);
  for (std::size_t i = 0; i < count; ++i)
    out.push_back(check_number(v[i], field(key) + "[" + std::to_string(i) + "]", range));
  return out;
}

std::vector<double> ObjectReader::numbers_or(std::string_view key, std::size_t count, Range range,
                                             std::vector<double> fallback) const {
  return has(key) ? numbers(key, count, range) : fallback;
}

std::int64_t ObjectReader::integer(std::string_view key, std::int64_t lo, std::int64_t hi) const {
  const Json& v = get(key);
  if (!v.is_number_integer())
    throw ConfigError(field(key) + ": expected an integer, got " + std::string(v.type_name()));
  if (v.is_number_unsigned() && v.get<std::uint64_t>() > static_cast<std::uint64_t>(INT64_MAX))
    throw ConfigError(field(key) + ": " + v.dump() + " is outside the allowed range [" + std::to_string(lo) + ", " +
                      std::to_string(hi) + "]");
  const auto x = v.get<std::int64_t>();
  if (x < lo || x > hi)
    throw ConfigError(field(key) + ": " + std::to_string(x) + " is outside the allowed range [" +
                      std::to_string(lo) + ", " + std::to_string(hi) + "]");
  return x;
}

std::int64_t ObjectReader::integer_or(std::string_view key, std::int64_t lo, std::int64_t hi,
                                      std::int64_t fallback) const {
  return has(key) ? integer(key, lo, hi) : fallback;
}

bool ObjectReader::boolean_or(std::string_view key, bool fallback) const {
  if (!has(key)) return fallback;
  const Json& v = get(key);
  if (!v.is_boolean()) throw ConfigError(field(key) + ": expected true or false, got " + v.type_name());
  return v.get<bool>();
}

std::string ObjectReader::string(std::string_view key) const {
  const Json& v = get(key);
  if (!v.is_string()) throw ConfigError(field(key) + ": expected a string, got " + v.type_name());
  return v.get<std::string>();
}

std::string ObjectReader::string_or(std::string_view key, std::string fallback) const {
  return has(key) ? string(key) : fallback;
}

std::string ObjectReader::one_of(std::string_view key, const std::vector<std::string>& allowed) const {
  std::string v = string(key);
  for (const auto& a : allowed)
    if (a == v) return v;
  std::string list;
  for (const auto& a : allowed) list += (list.empty() ? "" : ", ") + a;
  throw ConfigError(field(key) + ": '" + v + "' is not one of: " + list);
}

std::string ObjectReader::one_of_or(std::string_view key, const std::vector<std::string>& allowed,
                                    std::string fallback) const {
  return has(key) ? one_of(key, allowed) : fallback;
}

const Json& ObjectReader::object(std::string_view key) const {
  const Json& v = get(key);
  if (!v.is_object()) throw ConfigError(field(key) + ": expected an object, got " + v.type_name());
  return v;
}

ObjectReader ObjectReader::child(std::string_view key) const { return ObjectReader(object(key), field(key)); }

const Json& ObjectReader::raw(std::string_view key) const { return get(key); }

void ObjectReader::finish() const {
  std::string unknown;
  for (const auto& [k, v] : object_.items()) {
    if (!k.empty() && k[0] == '_') continue;
    if (read_.find(k) == read_.end()) unknown += (unknown.empty() ? "" : ", ") + k;
  }
  if (!unknown.empty()) throw ConfigError(context_ + ": unknown field(s): " + unknown);
}

std::string save_json_file_atomically(const std::filesystem::path& path, const Json& j) {
  const auto tmp = std::filesystem::path(path.string() + ".tmp");
  {
    std::ofstream out(tmp);
    out << j.dump(2) << "\n";
    if (!out.flush()) return "cannot write " + tmp.string();
  }
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  if (ec) return "cannot rename " + tmp.string() + " to " + path.string() + ": " + ec.message();
  return "";
}

}  // namespace lmt
