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
//     fault latches; driving back inwards from beyond a stop is allowed;
//   * the drive's envelope (set_envelope), whatever the command says: the torque applied is
//     clamped to |tau_i| <= u_max,i; an axis faster than v_max (1 + kOverspeedMargin) trips
//     OVERSPEED, one whose acceleration averaged over kAccelWindow_s (20 ms) exceeds
//     kAccelFactor x a_max trips OVERACCEL: braked, latched with the reason, cleared only by a
//     re-armed controller. A drive has these trips of its own: they hold when the controller is
//     wrong, or when a command comes from somewhere it should not.
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "model/params.hpp"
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

/// The drive's physical envelope (rad, rad/s, rad/s^2, N m per axis).
struct Envelope {
  static constexpr double kOverspeedMargin = 0.2;  ///< the trip lies 20 % above v_max
  static constexpr double kAccelFactor = 4.0;      ///< ... and 4 x a_max, averaged over kAccelWindow_s
  static constexpr double kAccelWindow_s = 0.02;   ///< (from kAccelMinWindow_s after a brake release)
  static constexpr double kAccelMinWindow_s = 0.002;
  Eigen::Vector2d u_max = Eigen::Vector2d::Zero();
  Eigen::Vector2d v_trip = Eigen::Vector2d::Zero();
  Eigen::Vector2d a_trip = Eigen::Vector2d::Zero();
  double step_s = 0.001;
  /// From telescope.json's limits (u_max; v_max and a_max in degrees) at the plant's step.
  static Envelope from_limits(const model::MountLimits& limits, double step_s);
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
  /// The drive's envelope (without one -- a scenario with "limits": false, the paper's
  /// experiment -- torque, speed and acceleration are the controller's alone).
  void set_envelope(const Envelope& e);

  /// A command that passed validation (finite, |tau| <= u_max).
  std::optional<InterlockEvent> apply(const DriveCommand& c);
  /// After a step on the true state: the hard end-stops.
  std::optional<InterlockEvent> check_end_stops(const Eigen::Vector2d& q, const Eigen::Vector2d& qd);
  /// After a step on the true velocity: the overspeed and acceleration trips.
  std::optional<InterlockEvent> check_envelope(const Eigen::Vector2d& qd);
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
    qd_count_ = 0;
  }
  InterlockEvent trip(supervisor::FaultCode code, std::string reason);

  bool braked_;
  Eigen::Vector2d u_ = Eigen::Vector2d::Zero();
  Fault fault_;
  std::optional<std::pair<Eigen::Vector2d, Eigen::Vector2d>> stops_;
  std::optional<Envelope> envelope_;
  std::vector<Eigen::Vector2d> qd_ring_;  ///< the last window's velocities (allocated once)
  std::size_t qd_count_ = 0;              ///< velocities seen since the brake was released
};

}  // namespace lmt::plant
