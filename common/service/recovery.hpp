#pragma once
// supervisor::RecoveryBudget on the wall clock (monotonic): how often a daemon may recover by
// itself from the same kind of fault.
#include "supervisor/fault.hpp"
#include "util/clock.hpp"

namespace lmt::service {

class RecoveryBudget : public supervisor::RecoveryBudget {
 public:
  using supervisor::RecoveryBudget::RecoveryBudget;
  /// Takes one recovery if the budget has one left now.
  bool take() { return supervisor::RecoveryBudget::take(Clock::monotonic_ns()); }
};

}  // namespace lmt::service
