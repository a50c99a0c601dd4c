#include "config/assembly.hpp"

#include <fmt/format.h>

#include <cmath>
#include <memory>
#include <numbers>

#include "motion/limits.hpp"
#include "service/operator_args.hpp"
#include "supervisor/command_desk.hpp"
#include "util/log.hpp"

namespace lmt::config {

supervisor::SupervisorConfig supervisor_config(const Environment& env, const Scenario* scenario) {
  supervisor::SupervisorConfig c;
  c.telescope = env.telescope;
  c.controllers = scenario ? controllers_for(*scenario, env) : env.controllers;  // a scenario's gain design
  c.pointing_model = env.site.pointing_model;  // slews given on the sky go through it
  c.latitude_deg = env.site.latitude_deg;      // guide / jog: RA/Dec to az/alt
  if (scenario) {
    if (scenario->controller) c.controllers.initial = *scenario->controller;
    c.step_s = scenario->step_s;
    c.direct_track = scenario->direct_track();
    c.limits = scenario->limits;
    if (scenario->load_twist)
      c.load_twist = load_twist_config(plant::MountPlant(env.telescope.params, scenario->plant, model::AxisState{}),
                                       *scenario);
  }
  return c;
}

void arm_interlock(plant::Interlock& interlock, const Environment& env, bool limits, double step_s) {
  if (!limits) return;
  const motion::SoftLimits soft(env.telescope.limits);
  interlock.set_end_stops(soft.end_stop_lo(), soft.end_stop_hi());
  interlock.set_soft_limits(soft.lo(), soft.hi());
  interlock.set_envelope(plant::Envelope::from_limits(env.telescope.limits, step_s));
}

plant::OperatorAction drive_action(const std::string& name, const std::string& args, const Environment& env,
                                   std::string& why) {
  why.clear();
  const plant::OperatorAction a = plant::operator_action(name);
  if (a == plant::OperatorAction::none) return a;
  try {
    if (args.size() > supervisor::CommandDesk::kMaxArgsBytes)
      throw ConfigError(fmt::format("{} arguments: {} bytes; allowed at most {}", name, args.size(),
                                    supervisor::CommandDesk::kMaxArgsBytes));
    const Json j = args.empty() ? Json::object() : parse_json_text(args, name + " arguments");
    if (!j.is_object()) throw ConfigError(name + " arguments: expected a JSON object");
    if (name == "slew") service::parse_slew(j, env.telescope.limits);
    else if (name == "track") service::check_track(j, env.catalogue);
    else service::parse_no_args(j, name);
  } catch (const ConfigError& e) {
    why = e.what();
    return plant::OperatorAction::none;
  }
  return a;
}

std::string operator_label(const std::string& name, const std::string& id, const std::string& sender) {
  return fmt::format("the operator's '{}' (command {} from {})", name, bounded(id, 64), bounded(sender, 64));
}

Eigen::Vector2d static_flexure(const plant::MountPlant& plant, const Eigen::Vector2d& q) {
  const Eigen::Vector2d& k = plant.structure_stiffness();
  if (!k.any()) return Eigen::Vector2d::Zero();
  return plant.model().gravity(q).cwiseQuotient(k);  // the tube's static sag under gravity
}

std::optional<control::LoadTwistConfig> load_twist_config(const plant::MountPlant& plant, const Scenario& scenario) {
  if (!scenario.load_twist) return std::nullopt;
  const plant::Structure& st = scenario.plant.structure;
  control::LoadTwistConfig c;
  c.stiffness_nm_per_rad = plant.structure_stiffness();
  c.filter_hz = scenario.load_twist->filter_hz;
  c.max_rad = scenario.load_twist->max_arcsec * std::numbers::pi / (180.0 * 3600.0);
  for (int i = 0; i < 2; ++i) {
    if (st.frequency_hz[i] <= 0) continue;
    const double r = st.motor_inertia_fraction[i];
    const double f_max = st.frequency_hz[i] * std::sqrt(0.25 * r * (1.0 - r));
    if (c.filter_hz[i] > f_max)
      throw ConfigError(fmt::format("{}: load_twist_compensation.filter_hz[{}] = {} Hz: allowed at most {:.3g} Hz with "
                                    "the {} Hz mode (motor inertia fraction {}): (f_c / f_mode)^2 / (r (1 - r)) <= 0.25",
                                    scenario.name, i, c.filter_hz[i], f_max, st.frequency_hz[i], r));
  }
  if (scenario.plant.friction.enabled()) {
    auto p = std::make_shared<const plant::MountPlant>(plant);
    c.friction = [p](const Eigen::Vector2d& qd) { return p->friction(qd); };
  }
  c.lugre = scenario.plant.lugre;
  return c;
}

}  // namespace lmt::config
