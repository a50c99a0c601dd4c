#pragma once
// How the configuration (config/scenario.hpp) makes the components it configures: the
// supervisor's configuration, the drive's interlock armed, the operator's commands as the drive
// sees them, the structural mode's static flexure and the load-twist compensation. The daemons
// (lmt-plant, lmt-axis-controller, lmt-mirror-controller) and lmt-sim's ClosedLoop use the same
// functions, so what runs is configured alike in both; none of it knows the batch simulator.
#include <optional>
#include <string>

#include <Eigen/Core>

#include "config/scenario.hpp"
#include "control/load_twist.hpp"
#include "plant/interlock.hpp"
#include "plant/plant.hpp"
#include "supervisor/axis_supervisor.hpp"

namespace lmt::config {

/// The pointing model's static-flexure term of a plant with a structural mode (TPOINT's tube
/// flexure, Wallace 2002): g(q) / k, the tube's static sag under gravity, by which the motor side
/// (the encoder) must stand off the sky position for the tube to point at it. Zero without a mode.
/// lmt-sim's ClosedLoop and lmt-axis-controller add it to the track's samples alike.
Eigen::Vector2d static_flexure(const plant::MountPlant& plant, const Eigen::Vector2d& q);

/// The scenario's "load_twist_compensation" for this plant (control::LoadTwist): the mode's
/// stiffness, the filter, the clamp, and the friction model the plant's friction ("friction" and
/// LuGre's steady sliding, -(g(v) sign v + sigma2 v)) at the reference's velocity, as the
/// pointing model would have it fitted. Empty when the scenario has none. The filter must keep
/// the loop it closes small, (f_c / f_mode)^2 / (r (1 - r)) <= 0.25 (common/control/README.md):
/// ConfigError naming the key otherwise. Used by supervisor_config, so lmt-sim's ClosedLoop and
/// lmt-axis-controller run it alike.
std::optional<control::LoadTwistConfig> load_twist_config(const plant::MountPlant& plant, const Scenario& scenario);

/// The drive's interlock as lmt-plant and lmt-sim arm it: with the scenario's "limits", the
/// hard end-stops, the soft limits (where inward-only ends) and the envelope at `step_s`.
void arm_interlock(plant::Interlock& interlock, const Environment& env, bool limits, double step_s);

/// What an operator's command means to the plant's drive (plant::operator_action), once it
/// passes the checks its owner makes of it (the command desk's bounds, service::parse_*): a
/// command its owner would refuse stops and re-arms nothing. `why` says what was wrong (empty:
/// valid, or none of the drive's business).
plant::OperatorAction drive_action(const std::string& name, const std::string& args, const Environment& env,
                                   std::string& why);
/// How the plant's Events name an operator's command.
std::string operator_label(const std::string& name, const std::string& id, const std::string& sender);

/// The supervisor's configuration for a run: telescope.json, controllers.json and, when given,
/// the scenario's law, step, limits and whether it drives the law straight onto its target.
supervisor::SupervisorConfig supervisor_config(const Environment& env, const Scenario* scenario);

}  // namespace lmt::config
