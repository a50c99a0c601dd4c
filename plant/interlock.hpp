#pragma once
// The drive's interlock: what the plant does with each valid torque command, before the axes
// move. lmt-plant runs it on the AxisCommands it receives; lmt-sim runs it on the supervisor's
// answers, so that brakes, latched faults and their Events are the same in both.
//   * estop: brake and latch the emergency stop (it outlives the controller) until a command
//     with estop false and clear_fault true;
//   * enable false: brake (the controller asks for nothing);
//   * a latched fault (watchdog, end-stop, estop) holds the brake until a re-armed command
//     (clear_fault) clears it;
//   * the hard end-stops: an axis at or beyond one and still moving outwards is braked and the
//     fault latches; driving back inwards from beyond a stop is allowed.
#include <optional>
#include <string>

#include <Eigen/Core>

#include "supervisor/fault.hpp"

namespace lmt::plant {

struct Fault {
  supervisor::FaultCode code = supervisor::FaultCode::none;
  std::string reason;
  bool latched() const { return code != supervisor::FaultCode::none; }
};

/// What the interlock did that an operator must hear of (an Event of lmt-plant).
struct InterlockEvent {
  std::string code;  ///< estop, end_stop, watchdog, controller_stopped
  std::string text;
  bool error = true;  ///< else INFO
};

struct DriveCommand {
  Eigen::Vector2d tau = Eigen::Vector2d::Zero();
  bool enable = false, clear_fault = false, estop = false;
};

class Interlock {
 public:
  /// `braked`: the brakes at start. Without end-stops (a scenario with "limits": false) only
  /// the commands are interlocked.
  explicit Interlock(bool braked) : braked_(braked) {}
  void set_end_stops(const Eigen::Vector2d& lo, const Eigen::Vector2d& hi) { stops_ = {{lo, hi}}; }

  /// A command that passed validation (finite, |tau| <= u_max).
  std::optional<InterlockEvent> apply(const DriveCommand& c);
  /// After a step on the true state: the hard end-stops.
  std::optional<InterlockEvent> check_end_stops(const Eigen::Vector2d& q, const Eigen::Vector2d& qd);
  /// No valid command for too long: brake and latch.
  InterlockEvent watchdog(const std::string& why);
  /// The controller stopped in order (it disposed its command instance): brake, no fault.
  std::optional<InterlockEvent> controller_stopped();

  bool braked() const { return braked_; }
  const Eigen::Vector2d& torque() const { return u_; }
  const Fault& fault() const { return fault_; }

 private:
  void brake() {
    braked_ = true;
    u_.setZero();
  }

  bool braked_;
  Eigen::Vector2d u_ = Eigen::Vector2d::Zero();
  Fault fault_;
  std::optional<std::pair<Eigen::Vector2d, Eigen::Vector2d>> stops_;
};

}  // namespace lmt::plant
