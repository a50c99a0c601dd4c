#pragma once
// A scenario file (deploy/scenarios/*.json) and the configuration it runs with.
#include <filesystem>
#include <optional>
#include <string>

#include "astro/catalogue.hpp"
#include "astro/observer.hpp"
#include "astro/reference.hpp"
#include "control/bank.hpp"
#include "mirror/spin_control.hpp"
#include "model/params.hpp"
#include "plant/plant.hpp"
#include "config/metrics_config.hpp"
#include "util/time.hpp"

namespace lmt::config {

/// What to track: a catalogue star by name, a body, or RA/Dec given directly ("ra"/"dec" as
/// astronomers write them or in degrees, or "ra_deg"/"dec_deg"; astro/coordinates.hpp), in ICRS
/// or, with "frame": "apparent", apparent at start_utc (converted to ICRS when read).
struct Target {
  std::optional<std::string> star;
  std::optional<std::string> body;  ///< moon, mercury, ... neptune (astro/bodies.hpp)
  double ra_deg = 0;   ///< ICRS
  double dec_deg = 0;  ///< ICRS
  Json to_json() const;
};

/// An operator command of a scenario's timeline: the name and JSON arguments lmtctl sends,
/// given to its owner at the first control step at or after t_s.
struct TimelineCommand {
  double t_s = 0;
  std::string id;    ///< the command id (default "timeline-<index>-<name>")
  std::string name;  ///< one of timeline_command_names()
  Json args = Json::object();
};
/// track, slew, stop, estop, reset, park, unpark, offset, controller, gains.
const std::vector<std::string>& timeline_command_names();

struct Scenario {
  std::string name;
  TimeNs start = 0;          ///< UTC instant of t = 0
  double duration_s = 0;
  double step_s = 0.001;     ///< RK4 step and control period
  Target target;  ///< the paper's experiment's star; may be absent with a timeline
  astro::EphemerisModel ephemeris = astro::EphemerisModel::erfa;
  std::optional<bool> refraction;   ///< overrides site.json when given
  model::AxisState x0;              ///< mount state at t = 0
  /// "start_on_track": true: x0 is the reference at t = 0 (tracking from the start, no slew).
  bool start_on_track = false;
  plant::PlantConfig plant;
  MetricsConfig metrics;
  std::optional<std::string> controller;  ///< the law to run, when the scenario fixes one
  std::optional<double> mirror_focal_length_m;  ///< "mirror": {"focal_length_m"}: spin the mirror up to it
  /// "limits": false runs without the controller's soft limits and the plant's end-stops: the
  /// seed's experiment, which drives the laws from rest straight onto the star (up to 33 deg/s)
  /// and, in the disturbance run, lets the unresisted 5 N m push the altitude far past the zenith.
  bool limits = true;
  /// "gain_design": {"bandwidth_hz": [f1, f2], "altitude_deg": A}: every law's gains from one
  /// position-loop bandwidth per axis (control::bandwidth_gains at altitude A, default 60 deg),
  /// replacing controllers.json's for this run.
  std::optional<Eigen::Vector2d> bandwidth_hz;
  double design_altitude_deg = 60.0;
  /// "load_twist_compensation": {"filter_hz": [f1, f2], "max_arcsec": X}: with a structural mode,
  /// the laws' motor-side reference leads the track by the twist the tube's load leaves
  /// (control::LoadTwist; config::load_twist_config). Empty: off.
  struct LoadTwistSpec {
    Eigen::Vector2d filter_hz = Eigen::Vector2d::Zero();
    double max_arcsec = 0;
  };
  std::optional<LoadTwistSpec> load_twist;
  /// "commands": an operator timeline. Without one the scenario is the paper's experiment: the
  /// law tracks `target` from t = 0, driven straight onto it. With one, the mount starts idle
  /// and does what the timeline commands.
  std::vector<TimelineCommand> commands;
  bool direct_track() const { return commands.empty(); }

  long steps() const;
  static Scenario load(const std::filesystem::path& path);
  static Scenario from_json(const Json& j, const std::string& context);
};

/// The configuration files a run uses (deploy/config/), loaded and validated.
struct Environment {
  model::TelescopeConfig telescope;
  control::ControllersConfig controllers;
  astro::Site site;
  astro::Catalogue catalogue;
  mirror::MirrorConfig mirror;
  /// telescope.json, controllers.json, site.json, mirror.json from `config_dir`; catalogue from
  /// `deploy_dir`.
  static Environment load(const std::filesystem::path& config_dir, const std::filesystem::path& deploy_dir);
};

/// env.controllers with the scenario's gain design (if any) applied; ConfigError names the field.
control::ControllersConfig controllers_for(const Scenario& scenario, const Environment& env);

/// The star the scenario names, resolved against the catalogue.
astro::Star resolve_target(const Target& target, const astro::Catalogue& catalogue);

/// The 10 Hz reference of the whole run. Throws ConfigError for an unknown star or a target
/// below the altitude limit at any instant of the run.
astro::ReferenceTrajectory make_reference(const Scenario& scenario, const Environment& env);

/// The mount's state at t = 0: the scenario's x0 or, with "start_on_track" and no timeline, the
/// reference's position and rate at t = 0 (the axes at rest nowhere: already on the track).
/// lmt-sim's ClosedLoop and lmt-plant start from it alike.
model::AxisState initial_state(const Scenario& scenario, const astro::ReferenceTrajectory& reference);
/// The same, computing the reference only when the scenario starts on the track.
model::AxisState initial_state(const Scenario& scenario, const Environment& env);

}  // namespace lmt::config
