#pragma once
// The controller manager: holds all three laws, switches between two control steps, seeds the
// new law from the measured state and the last torque (after the brakes: the torque that holds the
// measured state, see brake()), and saturates every output last.
#include <array>
#include <memory>
#include <optional>
#include <string>

#include "control/controller.hpp"

namespace lmt::control {

/// controllers.json: {"initial": NAME, "switch_blend_s": S, "tida-pbc": {gains}, "idc": {gains},
/// "nbc-stsm": {gains}} and, optionally (their defaults otherwise), "tida-pbc-i", "idc-i",
/// "nbc-stsm-d".
struct ControllersConfig {
  std::string initial = "tida-pbc";
  double switch_blend_s = 0.05;  ///< cross-fade from the old law's torque to the new one's; 0: none
  Json gains = Json::object();  ///< per law name
  static ControllersConfig load(const std::filesystem::path& path);
  static ControllersConfig from_json(const Json& j, const std::string& context);
};

class ControllerBank {
 public:
  ControllerBank(const model::MountModel& model, const ControllersConfig& config, const Vec2& u_max);

  /// Requests a switch; it takes effect at the start of the next update(), or at once while the
  /// brakes hold the mount (brake()). Unknown name: ConfigError.
  void request_switch(std::string_view name);
  /// Reconfigures one law (active or not); nothing changes on ConfigError.
  void configure(std::string_view name, const Json& gains);
  Json gains(std::string_view name) const;

  /// One control step: pending switch, the active law (cross-faded with the previous one for
  /// switch_blend_s after a switch, both laws running), then saturation |u_i| <= u_max,i.
  Vec2 update(double t, const AxisState& x, const Reference& r);

  /// The brakes hold the mount at this state (idle, estop, a latched fault, a watchdog trip): no
  /// law's torque reached the axes since the last update(), if any. The next update() is a brake
  /// release and is bumpless from the hold: a pending switch is taken without a cross-fade (the
  /// old law applied nothing), and the active law is activated afresh (Controller::activate) on
  /// the measured state with `last_u` = the torque that holds it, inverse dynamics at zero
  /// acceleration (gravity at rest) -- what the brakes were supplying -- instead of the torque
  /// last commanded before the brakes. Every law, present or future, is seeded through its own
  /// activate(): integrals, super-twisting terms and observers start from the hold.
  void brake() { braked_ = true; }
  /// The torque that holds state x still (no acceleration): D(q) 0 + C(q, qd) qd + g(q).
  Vec2 holding_torque(const AxisState& x) const;

  std::string_view active() const { return laws_[active_]->name(); }
  std::optional<std::string> pending() const;
  const Vec2& last_u() const { return last_u_; }
  const Vec2& u_max() const { return u_max_; }
  /// True on an axis whose last law output exceeded its limit.
  const std::array<bool, 2>& saturated() const { return saturated_; }
  /// Number of switches performed: while braked, each request that changes the law (A -> B -> A
  /// counts two); otherwise each that the next update() takes.
  int switches() const { return switches_; }

 private:
  std::size_t index_of(std::string_view name) const;

  const model::MountModel& model_;
  std::array<std::unique_ptr<Controller>, 6> laws_;  ///< controller_names(), in order
  std::size_t active_ = 0;
  std::optional<std::size_t> pending_;
  std::optional<std::size_t> fading_;  ///< the previous law, while its torque is faded out
  double blend_s_ = 0, blend_t0_ = 0;
  bool activated_ = false;
  bool braked_ = false;  ///< brake(): the next update() is a release
  Vec2 u_max_;
  Vec2 last_u_ = Vec2::Zero();
  std::array<bool, 2> saturated_{false, false};
  int switches_ = 0;
};

}  // namespace lmt::control
