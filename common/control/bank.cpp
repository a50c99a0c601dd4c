#include "control/bank.hpp"

namespace lmt::control {

ControllersConfig ControllersConfig::from_json(const Json& j, const std::string& context) {
  ObjectReader r(j, context);
  ControllersConfig c;
  c.initial = r.one_of("initial", controller_names());
  c.switch_blend_s = r.number_or("switch_blend_s", Range::closed(0.0, 5.0), c.switch_blend_s);
  for (const auto& name : controller_names())
    if (name == "tida-pbc" || name == "idc" || name == "nbc-stsm" || r.has(name)) c.gains[name] = r.object(name);
  r.finish();
  return c;
}

ControllersConfig ControllersConfig::load(const std::filesystem::path& path) {
  return from_json(load_json_file(path), path.filename().string());
}

ControllerBank::ControllerBank(const model::MountModel& model, const ControllersConfig& config, const Vec2& u_max)
    : model_(model), blend_s_(config.switch_blend_s), u_max_(u_max) {
  for (std::size_t i = 0; i < laws_.size(); ++i) {
    laws_[i] = make_controller(controller_names()[i], model);
    if (config.gains.contains(controller_names()[i])) laws_[i]->configure(config.gains.at(controller_names()[i]));
    laws_[i]->set_torque_limit(u_max_);
  }
  active_ = index_of(config.initial);
}

std::size_t ControllerBank::index_of(std::string_view name) const {
  for (std::size_t i = 0; i < laws_.size(); ++i)
    if (laws_[i]->name() == name) return i;
  throw ConfigError("controller '" + std::string(name) + "' is not one of: " + controller_names_text());
}

void ControllerBank::request_switch(std::string_view name) {
  const std::size_t i = index_of(name);
  if (braked_) {
    // No law's torque reaches the axes: the switch is taken now, as the release would take it
    // (update(): no cross-fade, the law activated afresh from the hold), and shown at once.
    if (i != active_) ++switches_;
    active_ = i;
    pending_.reset();
    return;
  }
  pending_ = i;
}

void ControllerBank::configure(std::string_view name, const Json& gains) { laws_[index_of(name)]->configure(gains); }

Json ControllerBank::gains(std::string_view name) const { return laws_[index_of(name)]->gains(); }

std::optional<std::string> ControllerBank::pending() const {
  if (!pending_) return std::nullopt;
  return std::string(laws_[*pending_]->name());
}

Vec2 ControllerBank::holding_torque(const AxisState& x) const {
  return model_.inverse_dynamics(x.q, x.qd, Vec2::Zero());
}

Vec2 ControllerBank::update(double t, const AxisState& x, const Reference& r) {
  if (braked_) {
    // A brake release: what held the mount was the brake, not the last law's torque. The law
    // that will run (a switch requested meanwhile included) starts from the hold, without a
    // cross-fade from a law whose torque never reached the axes.
    braked_ = false;
    if (pending_) {
      if (*pending_ != active_) ++switches_;
      active_ = *pending_;
      pending_.reset();
    }
    fading_.reset();
    last_u_ = saturate(holding_torque(x), u_max_);
    laws_[active_]->activate(t, x, r, last_u_);
    activated_ = true;
  }
  if (!activated_) {
    laws_[active_]->activate(t, x, r, std::nullopt);
    activated_ = true;
  }
  if (pending_) {
    if (*pending_ != active_) {
      laws_[*pending_]->activate(t, x, r, last_u_);  // seeded between two control steps
      if (blend_s_ > 0) {
        fading_ = active_;
        blend_t0_ = t;
      }
      active_ = *pending_;
      ++switches_;
    }
    pending_.reset();
  }
  Vec2 u = laws_[active_]->update(t, x, r);
  if (fading_) {
    const double beta = (t - blend_t0_) / blend_s_;
    if (beta >= 1.0 || *fading_ == active_) {
      fading_.reset();
    } else {
      const Vec2 u_old = laws_[*fading_]->update(t, x, r);
      u = (1.0 - beta) * u_old + beta * u;
    }
  }
  const Vec2 u_sat = saturate(u, u_max_);  // limits last, after any law
  for (int i = 0; i < 2; ++i) saturated_[static_cast<std::size_t>(i)] = !(u[i] == u_sat[i]);
  last_u_ = u_sat.allFinite() ? u_sat : Vec2::Zero();
  return last_u_;
}

}  // namespace lmt::control
