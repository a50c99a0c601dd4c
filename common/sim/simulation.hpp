#pragma once
// The closed loop in one process: plant -> (measured state) -> controller bank on the reference
// -> (torque, held for one step) -> plant. The distributed system runs the same pieces, with
// DDS carrying the state and the torque (docs/ARCHITECTURE.md §1).
#include <cmath>
#include <filesystem>
#include <functional>
#include <map>
#include <string>
#include <vector>

#include "motion/limits.hpp"
#include "plant/interlock.hpp"
#include "config/assembly.hpp"
#include "config/scenario.hpp"
#include "sim/metrics.hpp"
#include "supervisor/axis_supervisor.hpp"
#include "tracking/track_manager.hpp"

namespace lmt::sim {

/// The mirror's figures of a run: when the focus came inside the depth of focus for good, and
/// the fluid's rate and focal errors from then on.
struct MirrorMetrics {
  std::optional<double> spinup_time_s;  ///< empty: never inside the depth of focus for good
  double speed_rms_ppm = 0;             ///< RMS of (w_f - w_target) / w_target after spin-up
  double focal_error_rms_um = 0;        ///< RMS of f(w_f) - f_target after spin-up
  double focal_error_max_um = 0;
  double depth_of_focus_um = 0;
  double max_abs_voltage_v = 0;
};

/// The liquid mirror's loop in the batch: the drive (plant) and the spin law, stepped with the mount.
class MirrorLoop {
 public:
  MirrorLoop(const mirror::MirrorConfig& config, double focal_length_m);
  void step(double t, double h);
  MirrorMetrics result() const;
  const mirror::MirrorDrive& drive() const { return drive_; }
  const mirror::SpinController& law() const { return law_; }
  /// What the sensors reported to the spin law at the last step.
  const mirror::MirrorMeasurement& last_measurement() const { return measured_; }

 private:
  mirror::MirrorDrive drive_;
  mirror::MirrorMeasurement measured_;
  mirror::SpinController law_;
  double w_target_, f_target_, dof_;
  double last_out_t_ = -1, h_ = 0;
  double sum_ppm2_ = 0, sum_um2_ = 0, max_um_ = 0, max_v_ = 0;
  long n_ = 0;
  bool out_at_end_ = true;
};

/// A law switch scheduled at sim time t_s (takes effect at the first control step at or after it).
struct ScheduledSwitch {
  double t_s = 0;
  std::string controller;
};

class ClosedLoop;

/// An acknowledgement or an Event of a run, as the daemons publish them.
struct AckRecord {
  double t_s = 0;
  std::string command_id, name;
  supervisor::AckState state = supervisor::AckState::accepted;
  std::string reason;
  double expected_s = 0;  ///< CommandAck.expected_duration_s
};
struct EventRecord {
  double t_s = 0;
  std::string source;  ///< lmt-axis-controller, lmt-plant
  supervisor::Severity severity = supervisor::Severity::info;
  std::string code, text;
};

/// Sees every control step of one run (lmt-sim --db records them as the daemons publish them).
class StepObserver {
 public:
  virtual ~StepObserver() = default;
  /// Step k, at t = k h, has been taken: `measured` is what the law saw, `reference` what it
  /// tracked, `u` the torque it computed, held over [t, t + h]. `loop` is already at step k + 1.
  virtual void step(long k, double t, const model::AxisState& measured, const control::Reference& reference,
                    const Eigen::Vector2d& u, const ClosedLoop& loop) = 0;
  /// After the last step: the state at t = n h as measured.
  virtual void end(long n, double t, const model::AxisState& measured, const ClosedLoop& loop) = 0;
};

struct RunOptions {
  std::filesystem::path csv_path;  ///< empty: no CSV
  long csv_every = 100;            ///< one CSV row every N steps
  std::vector<ScheduledSwitch> switches;
  /// Called with the fraction done, about every 10 % of a run.
  std::function<void(std::string_view controller, double fraction)> progress;
  /// Sees every step (not owned). One run at a time: run_all copies it into every law's run.
  StepObserver* observer = nullptr;
};

struct RunResult {
  std::string controller;
  double wall_time_s = 0;
  long steps = 0;
  std::array<AxisMetrics, 2> axes{};
  OnSkyMetrics on_sky;  ///< at the optics (tube side), t >= steady_from_s
  bool has_disturbance = false;
  model::AxisState final_state;
  Eigen::Vector2d final_error = Eigen::Vector2d::Zero();  ///< reference - q at the end, rad
  int switches = 0;
  std::optional<MirrorMetrics> mirror;
  /// When the soft limits braked the mount ("limits": true): when, and why.
  std::optional<std::pair<double, std::string>> limit_trip;
  std::vector<AckRecord> acks;  ///< a timeline's commands, acknowledged
  std::vector<EventRecord> events;
};


/// One law, the plant and the reference wired together through the mount's supervisor, as the
/// daemons are (docs/ARCHITECTURE.md §1): step() is one control period: measure -> supervisor (reference,
/// control law, soft limits) -> the plant's interlock -> integrate with the torque held. A
/// scenario without a timeline tracks `reference` from t = 0 (the paper's experiment); with one,
/// its commands reach the supervisor at the step where their t_s falls.
class ClosedLoop {
 public:
  ClosedLoop(const config::Scenario& scenario, const config::Environment& env, const astro::ReferenceTrajectory& reference,
             std::string_view controller);
  ClosedLoop(const ClosedLoop&) = delete;
  ClosedLoop& operator=(const ClosedLoop&) = delete;
  /// Advances one step; returns the torque applied over it.
  const Eigen::Vector2d& step();
  double t() const { return plant_.t(); }
  long k() const { return plant_.steps(); }
  const control::Reference& last_reference() const { return supervisor_.last_reference(); }
  /// The supervisor's status after the last step (ControllerStatus's fields: mode, target, ...).
  const supervisor::Status& status() { return supervisor_.status(); }
  /// What the encoders reported to the law at the last step (the true state when they are ideal).
  const model::AxisState& last_measured() const { return measured_.x; }
  /// The tube side (optics) at the last measurement: AxisState.q_tube (q without a structural mode).
  const Eigen::Vector2d& last_tube() const { return tube_; }
  control::ControllerBank& bank() { return supervisor_.bank(); }
  const control::ControllerBank& bank() const { return supervisor_.bank(); }
  supervisor::AxisSupervisor& supervisor() { return supervisor_; }
  const plant::MountPlant& plant() const { return plant_; }
  const TrackingMetrics& metrics() const { return metrics_; }
  const std::optional<MirrorLoop>& mirror() const { return mirror_; }
  /// As the axis controller: with the scenario's "limits", a state the soft limits refuse
  /// brakes the mount (t and the reason); without a timeline, for the rest of the run.
  const std::optional<std::pair<double, std::string>>& limit_trip() const { return limit_trip_; }
  /// Injects a stall of the axis controller from this step on (the host held it: overload,
  /// SIGSTOP): for `seconds` it gives no answer, commands and samples wait for it, the plant holds
  /// the last torque (zero-order hold) and its watchdog brakes the axes after kWatchdog_s
  /// without a valid command, as lmt-plant's does.
  void stall(double seconds) { stall_steps_ = std::lround(seconds / h_); }
  static constexpr double kWatchdog_s = 0.05;
  /// With a structural mode: the static-flexure term of the pointing model (TPOINT's tube
  /// flexure, Wallace 2002), g(q) / k: the encoder reads the motor side, which must stand this
  /// far from the sky position for the tube to point at it. Fitted exactly here (the paper's
  /// track feeds q* + flexure(q*) to the laws; the metrics compare the tube with q*). Zero
  /// without a mode.
  Eigen::Vector2d flexure(const Eigen::Vector2d& q) const;
  /// The sky position whose encoder reference is q_encoder (inverse of q + flexure(q)).
  Eigen::Vector2d sky(const Eigen::Vector2d& q_encoder) const;
  /// lmt-ephemeris's default horizon: samples are fed this far ahead of now.
  static constexpr double kHorizon_s = 20.0;
  /// Every acknowledgement and Event so far, in order.
  const std::vector<AckRecord>& acks() const { return log_.acks; }
  const std::vector<EventRecord>& events() const { return log_.events; }

 private:
  struct Log : supervisor::Outputs {
    double t_s = 0;  ///< of the step in progress
    std::vector<AckRecord> acks;
    std::vector<EventRecord> events;
    void event(TimeNs, supervisor::Severity severity, const std::string& code, const std::string& text) override;
    void status(const supervisor::Status& s) override {
      if (track_acks) track_acks->status(supervisor::track_progress(s));
    }
    supervisor::TrackAcks* track_acks = nullptr;  ///< the timeline's track commands, answered from the status
    void plant_event(const std::optional<plant::InterlockEvent>& e);
  };
  void feed_timeline();
  double do_track(const std::string& id, const Json& args);
  void feed_track_samples();

  const config::Scenario& scenario_;
  const config::Environment& env_;
  Log log_;
  Clock clock_{Clock::Source::sim};  ///< the run's sim time, for the desk (set before each timeline command)
  supervisor::CommandDesk desk_;
  supervisor::TrackAcks track_acks_{desk_};
  model::MountModel controller_model_;
  supervisor::AxisSupervisor supervisor_;
  plant::MountPlant plant_;
  plant::Interlock interlock_;
  std::optional<std::pair<double, std::string>> limit_trip_;
  TrackingMetrics metrics_;
  supervisor::Measured measured_;
  Eigen::Vector2d tube_ = Eigen::Vector2d::Zero();
  Eigen::Vector2d u_ = Eigen::Vector2d::Zero();
  std::optional<MirrorLoop> mirror_;
  std::size_t next_command_ = 0;
  /// With a timeline: lmt-ephemeris's track manager, which owns "track".
  std::optional<tracking::TrackManager> tracks_;
  double h_;
  long stall_steps_ = 0, stalled_steps_ = 0;  ///< stall(): steps left, steps without an answer
};


/// Runs one law (its gains from env.controllers) through the whole scenario.
RunResult run_closed_loop(const config::Scenario& scenario, const config::Environment& env, const astro::ReferenceTrajectory& reference,
                          std::string_view controller, const RunOptions& options);

/// Runs several laws, each on its own thread, at most `threads` at a time.
std::vector<RunResult> run_all(const config::Scenario& scenario, const config::Environment& env,
                               const astro::ReferenceTrajectory& reference, const std::vector<std::string>& controllers,
                               const RunOptions& options, const std::filesystem::path& out_dir, unsigned threads);

/// summary.json of the schema (plus rms_error_arcsec and the literal from-settling RMS).
Json summary_json(const config::Scenario& scenario, const std::vector<RunResult>& results);

/// The paper's Table 2 per law: [axis][0] RMS steady-state error (deg), [axis][1] settling time
/// 1 % (s). For comparison columns only.
const std::map<std::string, std::array<std::array<double, 2>, 2>>& paper_table2();

/// A table like the paper's Table 2, for a terminal.
std::string format_table(const config::Scenario& scenario, const std::vector<RunResult>& results);

}  // namespace lmt::sim
