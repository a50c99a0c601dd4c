#include "telemetry/retention.hpp"

#include <algorithm>
#include <cstdio>
#include <tuple>

#include "util/config.hpp"

namespace lmt::telemetry {
namespace fs = std::filesystem;

namespace {

/// The digits of `s` as a non-negative number (nullopt for anything else, or too long).
std::optional<long> digits(const std::string& s) {
  if (s.empty() || s.size() > 18) return std::nullopt;
  for (char c : s)
    if (c < '0' || c > '9') return std::nullopt;
  return std::stol(s);
}

std::uint64_t size_or_zero(const fs::path& p) {
  std::error_code ec;
  const auto n = fs::file_size(p, ec);
  return ec ? 0 : n;
}

fs::path sibling(const fs::path& p, const char* suffix) { return fs::path(p.string() + suffix); }

RecordFile describe_file(const fs::path& p) {
  RecordFile f;
  f.path = p;
  f.bytes = size_or_zero(p) + size_or_zero(sibling(p, "-wal")) + size_or_zero(sibling(p, "-shm"));
  std::error_code ec;
  f.in_use = fs::exists(sibling(p, "-wal"), ec);
  return f;
}

/// (stamp, pid, index) of a --dir run file name lmt-<stamp>-<pid>-<NNN>.db.
std::optional<std::tuple<std::string, long, long>> run_key(const fs::path& p) {
  const std::string name = p.filename().string();
  if (name.size() < 8 || name.rfind("lmt-", 0) != 0 || p.extension() != ".db") return std::nullopt;
  const std::string body = name.substr(4, name.size() - 4 - 3);  // <stamp>-<pid>-<NNN>
  const auto b = body.rfind('-');
  if (b == std::string::npos || b == 0) return std::nullopt;
  const auto a = body.rfind('-', b - 1);
  if (a == std::string::npos || a == 0) return std::nullopt;
  const auto pid = digits(body.substr(a + 1, b - a - 1));
  const auto index = digits(body.substr(b + 1));
  if (!pid || !index) return std::nullopt;
  return std::make_tuple(body.substr(0, a), *pid, *index);
}

}  // namespace

fs::path part_path(const fs::path& file, int index) {
  if (index == 0) return file;
  return file.parent_path() / (file.stem().string() + "-" + std::to_string(index) + file.extension().string());
}

std::optional<int> part_index(const fs::path& file, const fs::path& candidate) {
  if (candidate.filename() == file.filename()) return 0;
  const std::string stem = file.stem().string() + "-", ext = file.extension().string();
  const std::string name = candidate.filename().string();
  if (name.size() <= stem.size() + ext.size() || name.rfind(stem, 0) != 0 ||
      name.compare(name.size() - ext.size(), ext.size(), ext) != 0)
    return std::nullopt;
  const auto n = digits(name.substr(stem.size(), name.size() - stem.size() - ext.size()));
  if (!n || *n == 0 || *n > 1'000'000'000) return std::nullopt;
  return static_cast<int>(*n);
}

fs::path run_path(const fs::path& dir, const std::string& stamp, long pid, int index) {
  char n[16];
  std::snprintf(n, sizeof n, "%03d", index);
  return dir / ("lmt-" + stamp + "-" + std::to_string(pid) + "-" + n + ".db");
}

std::vector<RecordFile> record_files(const fs::path& file, const fs::path& dir) {
  const fs::path where = dir.empty() ? (file.parent_path().empty() ? fs::path(".") : file.parent_path()) : dir;
  std::error_code ec;
  fs::directory_iterator it(where, ec);
  if (ec) return {};
  if (dir.empty()) {
    std::vector<std::pair<int, fs::path>> parts;
    for (const auto& e : it)
      if (e.is_regular_file(ec))
        if (const auto i = part_index(file, e.path())) parts.emplace_back(*i, e.path());
    std::sort(parts.begin(), parts.end());
    std::vector<RecordFile> out;
    for (const auto& [i, p] : parts) out.push_back(describe_file(part_path(file, i)));
    return out;
  }
  std::vector<std::pair<std::tuple<std::string, long, long>, fs::path>> runs;
  for (const auto& e : it)
    if (e.is_regular_file(ec))
      if (const auto k = run_key(e.path())) runs.emplace_back(*k, e.path());
  std::sort(runs.begin(), runs.end());
  std::vector<RecordFile> out;
  for (const auto& [k, p] : runs) out.push_back(describe_file(p));
  return out;
}

std::uint64_t retained_bytes(const std::vector<RecordFile>& files, const fs::path& current) {
  std::uint64_t total = 0;
  for (const auto& f : files)
    if (!f.in_use && f.path != current) total += f.bytes;
  return total;
}

std::vector<fs::path> retention_victims(const std::vector<RecordFile>& files, const fs::path& current,
                                        std::uint64_t keep_bytes) {
  std::vector<fs::path> out;
  if (keep_bytes == 0) return out;
  std::uint64_t total = retained_bytes(files, current);
  for (const auto& f : files) {  // oldest first
    if (total <= keep_bytes) break;
    if (f.in_use || f.path == current) continue;
    out.push_back(f.path);
    total -= f.bytes;
  }
  return out;
}

bool remove_record_file(const fs::path& p, std::string& why) {
  std::error_code ec;
  fs::remove(p, ec);
  if (ec) {
    why = ec.message();
    return false;
  }
  fs::remove(sibling(p, "-wal"), ec);
  fs::remove(sibling(p, "-shm"), ec);
  return true;
}

std::uint64_t DiskThreshold::recover_bytes() const {
  constexpr std::uint64_t kMiB = 1024 * 1024;
  return min_ + std::max<std::uint64_t>(min_ / 10, kMiB);
}

DiskThreshold::Change DiskThreshold::update(std::uint64_t free_bytes) {
  if (min_ == 0) return Change::none;
  if (!low_ && free_bytes < min_) {
    low_ = true;
    return Change::became_low;
  }
  if (low_ && free_bytes >= recover_bytes()) {
    low_ = false;
    return Change::recovered;
  }
  return Change::none;
}

RecordingLimits recording_limits(double rotate_mb, double keep_gib, double min_free_mb) {
  const auto check = [](const char* flag, double v, double max) {
    if (!(v >= 0 && v <= max))
      throw ConfigError(std::string("--") + flag + ": " + format_number(v) + " is outside [0, " + format_number(max) +
                        "]");
  };
  check("rotate-mb", rotate_mb, kMaxRotateMb);
  check("keep-gib", keep_gib, kMaxKeepGib);
  check("min-free-mb", min_free_mb, kMaxMinFreeMb);
  if (keep_gib > 0 && rotate_mb == 0)
    throw ConfigError("--keep-gib: needs --rotate-mb N > 0 (without rotation no file is ever rotated out to retain)");
  if (keep_gib > 0 && keep_gib * 1024 < rotate_mb)
    throw ConfigError("--keep-gib: " + format_number(keep_gib) + " GiB holds less than one rotated file of --rotate-mb " +
                      format_number(rotate_mb) + " MiB; allowed: --keep-gib >= --rotate-mb / 1024 (" +
                      format_number(rotate_mb / 1024) + "), or 0 to keep every file");
  constexpr double kMiB = 1024.0 * 1024.0;
  return {static_cast<std::uint64_t>(rotate_mb * kMiB), static_cast<std::uint64_t>(keep_gib * 1024 * kMiB),
          static_cast<std::uint64_t>(min_free_mb * kMiB)};
}

}  // namespace lmt::telemetry
