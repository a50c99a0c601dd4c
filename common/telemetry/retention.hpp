#pragma once
// The recorder's duty beyond writing rows: the names of its rotated files, which of them
// retention deletes, when the disk is too full, and the limits' flags. Plain values and the file
// system, no DDS: lmt-telemetry (services/telemetry) publishes what these decide.
//
// Retention policy (common/telemetry/README.md): once a file is rotated out it is a "rotated
// file". The rotated files of the record (the --db FILE family or the lmt-*.db files of the --dir
// directory, earlier runs included) are kept while they total at most keep_bytes; beyond that the
// oldest are deleted, one whole file at a time, until the rest fit. The file being written is
// never deleted nor counted, and neither is a file with a -wal beside it (open by a recorder, or
// left by a crash and not yet recovered).
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

namespace lmt::telemetry {

/// Part `index` of the --db FILE family: FILE itself for 0, else <stem>-<index><ext>
/// (run.db, run-1.db, run-2.db, ...).
std::filesystem::path part_path(const std::filesystem::path& file, int index);
/// The part index of `candidate` in FILE's family (0 for FILE itself), or nullopt.
std::optional<int> part_index(const std::filesystem::path& file, const std::filesystem::path& candidate);
/// The file `index` of a run in a --dir directory: lmt-<stamp>-<pid>-<NNN>.db (NNN zero-padded to 3).
std::filesystem::path run_path(const std::filesystem::path& dir, const std::string& stamp, long pid, int index);

/// A record file on disk, as retention sees it.
struct RecordFile {
  std::filesystem::path path;
  std::uint64_t bytes = 0;  ///< the file's size (with its -wal and -shm, if any)
  bool in_use = false;      ///< a -wal beside it: never deleted nor counted
};

/// The record's files on disk, oldest first: for a --db FILE (dir empty) its parts in index order;
/// for a --dir DIR every lmt-<stamp>-<pid>-<NNN>.db in it, by (stamp, pid, NNN).
std::vector<RecordFile> record_files(const std::filesystem::path& file, const std::filesystem::path& dir);

/// Which of `files` (oldest first) retention deletes so that the rotated files left total at most
/// keep_bytes: the oldest ones, and only as many as needed. `current` (the file being written)
/// and files in use are never chosen nor counted. keep_bytes 0: no limit, nothing chosen.
std::vector<std::filesystem::path> retention_victims(const std::vector<RecordFile>& files,
                                                     const std::filesystem::path& current, std::uint64_t keep_bytes);

/// The bytes the rotated files of `files` hold (not `current`, not the files in use).
std::uint64_t retained_bytes(const std::vector<RecordFile>& files, const std::filesystem::path& current);

/// Deletes a record file with its -wal and -shm; false (and the reason in `why`) if it could not.
bool remove_record_file(const std::filesystem::path& p, std::string& why);

/// The disk-free alarm: low once the free space falls below min_bytes, and well again only once it
/// is back above min_bytes + hysteresis (a tenth of min_bytes, at least 1 MiB), so that a disk
/// hovering at the threshold raises one alarm, not one per check. min_bytes 0: never low.
class DiskThreshold {
 public:
  enum class Change { none, became_low, recovered };
  explicit DiskThreshold(std::uint64_t min_bytes) : min_(min_bytes) {}
  Change update(std::uint64_t free_bytes);
  bool low() const { return low_; }
  std::uint64_t min_bytes() const { return min_; }
  std::uint64_t recover_bytes() const;

 private:
  std::uint64_t min_;
  bool low_ = false;
};

/// lmt-telemetry's recording limits, from its flags (MiB and GiB as given, fractions allowed).
struct RecordingLimits {
  std::uint64_t rotate_bytes = 0;     ///< --rotate-mb: 0 never rotates
  std::uint64_t keep_bytes = 0;       ///< --keep-gib: 0 keeps every rotated file
  std::uint64_t min_free_bytes = 0;   ///< --min-free-mb: 0 never checks
};
inline constexpr double kDefaultMinFreeMb = 1024;  ///< --min-free-mb's default: 1 GiB
inline constexpr double kMaxRotateMb = 1e6, kMaxKeepGib = 1e6, kMaxMinFreeMb = 1e8;
/// Checks the flags' values together; ConfigError naming the flag and its allowed range:
/// each within [0, max]; --keep-gib only with --rotate-mb > 0 (nothing else is ever rotated), and
/// at least one rotated file's worth (keep_gib * 1024 >= rotate_mb), else every rotated file
/// would be deleted as it is made.
RecordingLimits recording_limits(double rotate_mb, double keep_gib, double min_free_mb);

}  // namespace lmt::telemetry
