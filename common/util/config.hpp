#pragma once
// Configuration through nlohmann-json, validated field by field. Every error names the file or
// object, the field and the allowed range, and is thrown before anything is changed.
#include <filesystem>
#include <limits>
#include <set>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>

namespace lmt {

using Json = nlohmann::json;

/// A configuration or command input that was rejected. `what()` is meant for a person.
class ConfigError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// A number as a person writes it in a message: 5, 0.5, 1e-06 (`digits` significant digits).
std::string format_number(double x, int digits = 6);

/// Reads a JSON file; a missing file or a syntax error becomes a ConfigError naming the file.
Json load_json_file(const std::filesystem::path& path);

/// Writes `j` to `path` atomically (to path.tmp, flushed, then renamed over it): a reader, or
/// the daemon restarting after a crash, sees the old file or the new one, never a part. Returns
/// an empty string, or what failed (for the caller to log: a state file must not stop a daemon).
std::string save_json_file_atomically(const std::filesystem::path& path, const Json& j);

/// Parses JSON text (e.g. an operator's gains); syntax errors become ConfigError naming `what`.
Json parse_json_text(std::string_view text, std::string_view what);

/// The deploy/ directory baked in at build time (LMT_DEPLOY_DIR), overridable by $LMT_DEPLOY_DIR.
std::filesystem::path default_deploy_dir();

/// An inclusive numeric range for validation messages ("allowed [lo, hi]").
struct Range {
  double lo = -std::numeric_limits<double>::infinity();
  double hi = std::numeric_limits<double>::infinity();
  bool lo_open = false;  ///< true: lo itself is not allowed
  bool hi_open = false;

  static Range positive() { return {0.0, std::numeric_limits<double>::infinity(), true, false}; }
  static Range non_negative() { return {0.0, std::numeric_limits<double>::infinity(), false, false}; }
  static Range closed(double lo, double hi) { return {lo, hi, false, false}; }
  static Range any() { return {}; }
  bool contains(double v) const;
  std::string describe() const;
};

/// Validating reader over one JSON object. `context` prefixes every message ("telescope.json").
/// Keys starting with '_' are comments. finish() rejects keys nobody read (typos).
class ObjectReader {
 public:
  ObjectReader(const Json& object, std::string context);
  ObjectReader(Json&&, std::string) = delete;  // it keeps a reference: no temporaries

  double number(std::string_view key, Range range) const;
  double number_or(std::string_view key, Range range, double fallback) const;
  std::vector<double> numbers(std::string_view key, std::size_t count, Range range) const;
  std::vector<double> numbers_or(std::string_view key, std::size_t count, Range range,
                                 std::vector<double> fallback) const;
  std::int64_t integer(std::string_view key, std::int64_t lo, std::int64_t hi) const;
  std::int64_t integer_or(std::string_view key, std::int64_t lo, std::int64_t hi, std::int64_t fallback) const;
  bool boolean_or(std::string_view key, bool fallback) const;
  std::string string(std::string_view key) const;
  std::string string_or(std::string_view key, std::string fallback) const;
  std::string one_of(std::string_view key, const std::vector<std::string>& allowed) const;
  std::string one_of_or(std::string_view key, const std::vector<std::string>& allowed, std::string fallback) const;
  bool has(std::string_view key) const;
  const Json& object(std::string_view key) const;  ///< required sub-object
  ObjectReader child(std::string_view key) const;   ///< required sub-object as a reader
  const Json& raw(std::string_view key) const;      ///< any value, required
  const std::string& context() const { return context_; }
  std::string field(std::string_view key) const { return context_ + "." + std::string(key); }

  /// Throws ConfigError listing every key that was never read and does not start with '_'.
  void finish() const;

 private:
  const Json& get(std::string_view key) const;
  double check_number(const Json& v, const std::string& name, Range range) const;

  const Json& object_;
  std::string context_;
  mutable std::set<std::string, std::less<>> read_;
};

}  // namespace lmt
