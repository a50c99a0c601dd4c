#include "plant/interlock.hpp"

#include <spdlog/spdlog.h>

#include <numbers>

namespace lmt::plant {

using supervisor::FaultCode;

std::optional<InterlockEvent> Interlock::apply(const DriveCommand& c) {
  if (c.estop && fault_.code != FaultCode::estop) {  // latched here, so that it outlives the controller
    brake();
    fault_ = {FaultCode::estop, "emergency stop (latched in the plant until 'reset')"};
    return InterlockEvent{"estop", "emergency stop: axes braked; latched until the operator's 'reset'"};
  }
  if (!c.enable) {  // the controller asks for nothing: brakes on
    brake();
    return std::nullopt;
  }
  if (fault_.latched()) {
    if (!c.clear_fault || c.estop) return std::nullopt;  // a latched fault needs a re-armed controller
    spdlog::info("fault '{}' cleared by a re-armed controller", fault_.reason);
    fault_ = {};
  }
  if (braked_) spdlog::info("brake released");
  braked_ = false;
  u_ = c.tau;
  return std::nullopt;
}

std::optional<InterlockEvent> Interlock::check_end_stops(const Eigen::Vector2d& q, const Eigen::Vector2d& qd) {
  if (!stops_ || braked_) return std::nullopt;
  const auto& [lo, hi] = *stops_;
  for (int i = 0; i < 2; ++i) {
    const bool low = q[i] <= lo[i] && qd[i] < 0, high = q[i] >= hi[i] && qd[i] > 0;
    if (!low && !high) continue;
    brake();
    constexpr double kDeg = 180 / std::numbers::pi;
    fault_ = {FaultCode::end_stop,
              fmt::format("end-stop: {} axis at {:.4f} deg reached its hard end-stop {:.4f} deg; axes braked",
                          i == 0 ? "azimuth" : "altitude", q[i] * kDeg, (low ? lo[i] : hi[i]) * kDeg)};
    return InterlockEvent{"end_stop", fault_.reason + "; a re-armed controller clears it, and the axis may then only "
                                                      "drive back inwards"};
  }
  return std::nullopt;
}

InterlockEvent Interlock::watchdog(const std::string& why) {
  brake();
  fault_ = {FaultCode::watchdog, "watchdog: " + why + "; axes braked"};
  return InterlockEvent{"watchdog", fault_.reason};
}

std::optional<InterlockEvent> Interlock::controller_stopped() {
  const bool was_braked = braked_;
  brake();
  if (was_braked && fault_.latched()) return std::nullopt;
  return InterlockEvent{"controller_stopped",
                        "the axis controller stopped in order (its command instance disposed): axes braked, no fault",
                        false};
}

}  // namespace lmt::plant
