#include "util/histogram.hpp"

#include <algorithm>
#include <cmath>

namespace lmt {

LatencyHistogram::Snapshot LatencyHistogram::snapshot() const {
  Snapshot s;
  for (std::size_t b = 0; b < counts_.size(); ++b) s.counts[b] = counts_[b].load(std::memory_order_relaxed);
  s.total = 0;
  for (auto c : s.counts) s.total += c;  // consistent with the counts read (total_ may be one ahead)
  s.max_ns = max_ns_.load(std::memory_order_relaxed);
  return s;
}

double LatencyHistogram::Snapshot::percentile_us(double p) const {
  if (total == 0) return 0;
  p = std::clamp(p, 0.0, 1.0);
  const auto rank = static_cast<std::uint64_t>(std::max(1.0, std::ceil(p * static_cast<double>(total))));
  std::uint64_t cum = 0;
  for (int b = 0; b < kBuckets; ++b) {
    cum += counts[static_cast<std::size_t>(b)];
    if (cum >= rank) {
      if (b == kBuckets - 1) return static_cast<double>(max_ns) / 1e3;  // overflow: the exact maximum
      return static_cast<double>(upper_us(b));
    }
  }
  return max_bucket_us();
}

double LatencyHistogram::Snapshot::max_bucket_us() const {
  for (int b = kBuckets - 1; b >= 0; --b)
    if (counts[static_cast<std::size_t>(b)] > 0)
      return b == kBuckets - 1 ? static_cast<double>(max_ns) / 1e3 : static_cast<double>(upper_us(b));
  return 0;
}

LatencyHistogram::Snapshot LatencyHistogram::Snapshot::since(const Snapshot& earlier) const {
  Snapshot d;
  for (std::size_t b = 0; b < counts.size(); ++b)
    d.counts[b] = counts[b] >= earlier.counts[b] ? counts[b] - earlier.counts[b] : 0;
  d.total = 0;
  for (auto c : d.counts) d.total += c;
  d.max_ns = max_ns;
  return d;
}

std::uint64_t LatencyHistogram::Snapshot::at_or_above_us(std::int64_t us) const {
  std::uint64_t n = 0;
  for (int b = 0; b < kBuckets; ++b)
    if (upper_us(b) > us) n += counts[static_cast<std::size_t>(b)];
  return n;
}

}  // namespace lmt
