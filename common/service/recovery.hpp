#pragma once
// How often a daemon may recover by itself from the same kind of fault: at most `count` times
// in any `window_s` of wall time (monotonic). Beyond that the fault is the operator's.
#include <cstddef>
#include <cstdint>
#include <deque>

#include "util/clock.hpp"
#include "util/time.hpp"

namespace lmt::service {

class RecoveryBudget {
 public:
  RecoveryBudget(std::size_t count, double window_s) : count_(count), window_ns_(seconds_to_ns(window_s)) {}
  /// Takes one recovery if the budget has one left now; false (nothing taken) otherwise.
  bool take() { return take(Clock::monotonic_ns()); }
  /// The same at `now` (monotonic ns), for a caller that keeps no clock of its own.
  bool take(std::int64_t now) {
    while (!taken_.empty() && now - taken_.front() > window_ns_) taken_.pop_front();
    if (taken_.size() >= count_) return false;
    taken_.push_back(now);
    return true;
  }
  /// Recoveries taken within the window (as of the last take()).
  std::size_t used() const { return taken_.size(); }
  std::size_t count() const { return count_; }
  double window_s() const { return static_cast<double>(window_ns_) * 1e-9; }

 private:
  std::size_t count_;
  std::int64_t window_ns_;
  std::deque<std::int64_t> taken_;
};

}  // namespace lmt::service
