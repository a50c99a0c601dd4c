#pragma once
// A full latency histogram for a realtime loop: one writer (the loop) records without
// allocating, locking or branching on a slow path; any other thread takes a snapshot (the
// counts, each read atomically) and computes percentiles from it. Snapshots are cumulative, so
// the difference of two is the histogram of the interval between them.
//
// Buckets: 1 us wide below 128 us, then 64 per octave (each within 1/64 = 1.6 % of its value)
// up to 2^27 us (134 s); larger values land in the last bucket. A percentile is the upper edge
// of the bucket it falls in (never optimistic); the maximum is kept exactly, in ns.
#include <array>
#include <atomic>
#include <bit>
#include <cstdint>
#include <vector>

namespace lmt {

class LatencyHistogram {
 public:
  static constexpr int kLinear = 128;        ///< 1 us buckets for [0, 128) us
  static constexpr int kPerOctave = 64;      ///< sub-buckets per power of two above that
  static constexpr int kOctaves = 27 - 7;    ///< 2^7 .. 2^27 us
  static constexpr int kBuckets = kLinear + kOctaves * kPerOctave + 1;  ///< + overflow

  /// The bucket of a value in us (negative: 0).
  static int bucket(std::int64_t us) {
    if (us < kLinear) return us < 0 ? 0 : static_cast<int>(us);
    const int e = std::bit_width(static_cast<std::uint64_t>(us)) - 1;  // 2^e <= us < 2^(e+1), e >= 7
    if (e >= 7 + kOctaves) return kBuckets - 1;
    const int sub = static_cast<int>((us >> (e - 6)) - kPerOctave);  // 0..63
    return kLinear + (e - 7) * kPerOctave + sub;
  }
  /// The bucket's values in us: [lower, upper).
  static std::int64_t lower_us(int b) {
    if (b < kLinear) return b;
    if (b >= kBuckets - 1) return std::int64_t{1} << (7 + kOctaves);
    const int e = 7 + (b - kLinear) / kPerOctave, sub = (b - kLinear) % kPerOctave;
    return (std::int64_t{kPerOctave} + sub) << (e - 6);
  }
  static std::int64_t upper_us(int b) { return b >= kBuckets - 1 ? INT64_MAX : lower_us(b + 1); }

  /// The loop's thread only (one writer): no allocation, no lock, no syscall.
  void record_ns(std::int64_t ns) {
    auto& c = counts_[static_cast<std::size_t>(bucket(ns / 1000))];
    c.store(c.load(std::memory_order_relaxed) + 1, std::memory_order_relaxed);
    total_.store(total_.load(std::memory_order_relaxed) + 1, std::memory_order_relaxed);
    if (ns > max_ns_.load(std::memory_order_relaxed)) max_ns_.store(ns, std::memory_order_relaxed);
  }

  /// Counts of every bucket, the total and the maximum, as of now (any thread).
  struct Snapshot {
    std::vector<std::uint64_t> counts = std::vector<std::uint64_t>(kBuckets, 0);
    std::uint64_t total = 0;
    std::int64_t max_ns = 0;  ///< over the whole run (a difference keeps the later one's)

    /// The smallest value (bucket upper edge, us) at or below which a fraction p of the samples
    /// lie; 0 with no samples. p in [0, 1]; p = 1 gives the last non-empty bucket's upper edge.
    double percentile_us(double p) const;
    /// The highest non-empty bucket's upper edge in us (the interval's maximum, to 1.6 %).
    double max_bucket_us() const;
    /// this - earlier: the histogram of the samples recorded between the two snapshots.
    Snapshot since(const Snapshot& earlier) const;
    /// The number of samples at or above `us` (counting a bucket that straddles it as above).
    std::uint64_t at_or_above_us(std::int64_t us) const;
  };
  Snapshot snapshot() const;

 private:
  std::array<std::atomic<std::uint64_t>, kBuckets> counts_{};
  std::atomic<std::uint64_t> total_{0};
  std::atomic<std::int64_t> max_ns_{0};
};

}  // namespace lmt
