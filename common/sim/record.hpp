#pragma once
// A run's telemetry record, both ways. lmt-sim --db writes one law's batch run in the format
// lmt-telemetry records from the daemons (common/telemetry/database.hpp), with the same
// semantics per topic; lmt-report reads either kind back, step by step, reconstructs the
// reference the controller tracked exactly as lmt-axis-controller builds it from TrackReference,
// and computes the Table 2 metrics with lmt-sim's own TrackingMetrics and summary_json.
//
// What a step is, read back: state k (AxisState seq k: the measured q, q̇ the law saw at
// t_k = k h), the reference at t_k, and the torque that acted over [t_k, t_k+1]: tau_applied of
// AxisState k + 1 (the plant's word; in a batch or lockstep run it equals AxisCommand k's tau,
// in realtime it is the previous one after a deadline miss). A step is counted while the
// selected track's reference covers it and the controller reports TRACKING.
#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "sim/simulation.hpp"

namespace lmt::telemetry {
class Recorder;
class Database;
}  // namespace lmt::telemetry

namespace lmt::sim {

// ---- writing: lmt-sim --db ----------------------------------------------------------------------

/// Records one law's batch run as the daemons would publish it:
///  * AxisState every step k = 0..n (seq k, t_ns = start + k h, the measured state, tau_applied
///    = the torque of step k - 1; the last one is the state after the run);
///  * AxisCommand every step k < n (the torque computed from state k, held over step k);
///  * TrackReference: every sample of the reference (track_id = the scenario's start in ns);
///  * ControllerStatus at step 0, every 100 steps and when the law changes (mode TRACKING);
///  * with a mirror: MirrorState every step, MirrorStatus as ControllerStatus. lmt-sim knows the
///    fluid, so MirrorStatus carries the fluid's true focal length and error (the daemon's come
///    from its fluid model, averaged over 1 s).
/// One run at a time (it is not thread-safe): lmt-sim records one law.
class RunRecorder final : public StepObserver {
 public:
  /// Creates `file` and writes _meta (source "lmt-sim", scenario, controller, complete = false)
  /// and the TrackReference samples. The file must not exist: a record is never appended to
  /// (ConfigError); a directory that does not exist is a TelemetryError naming it.
  RunRecorder(const std::filesystem::path& file, const config::Scenario& scenario, const Json& scenario_json,
              const astro::ReferenceTrajectory& reference, std::string target, std::string controller,
              std::string mount_id = "lmt1");
  ~RunRecorder() override;
  RunRecorder(const RunRecorder&) = delete;
  RunRecorder& operator=(const RunRecorder&) = delete;

  void step(long k, double t, const model::AxisState& measured, const control::Reference& reference,
            const Eigen::Vector2d& u, const ClosedLoop& loop) override;
  void end(long n, double t, const model::AxisState& measured, const ClosedLoop& loop) override;
  /// Commits every row and marks the record complete in _meta (with the run's wall time). A
  /// record without it is a run that stopped early.
  void finish(double wall_time_s);

  const std::filesystem::path& file() const { return file_; }

 private:
  void write_state(long k, double t, const model::AxisState& measured, const Eigen::Vector2d& tube);
  void write_status(long k, TimeNs t_ns, const model::AxisState& measured, const control::Reference& reference,
                    const ClosedLoop& loop);
  void write_mirror(long k, TimeNs t_ns, const MirrorLoop& m, const mirror::MirrorMeasurement& measured, bool status);

  std::filesystem::path file_;
  std::unique_ptr<telemetry::Recorder> recorder_;
  TimeNs start_;
  std::string mount_id_, target_;
  std::string law_;         ///< the active law at the last status
  std::string status_law_;  ///< buffer the status's controller field points into
  Eigen::Vector2d prev_u_ = Eigen::Vector2d::Zero();
  double prev_voltage_ = 0;
  int mirror_mode_ = -1;
};

// ---- reading: lmt-report ----------------------------------------------------------------------

struct RecordOptions {
  /// Replaces the record's _meta "scenario" for the metrics' configuration (settling band,
  /// steady part, disturbance window). The reference is reconstructed as the run made it either way.
  std::optional<Json> scenario;
  std::string scenario_context = "--scenario";
  std::optional<double> steady_from_s;    ///< replaces the scenario's metrics.steady_from_s
  std::optional<std::string> mount_id;    ///< default: the only mount in AxisState
  std::optional<std::uint64_t> track_id;  ///< default: the track with the most samples
  /// Or the track of this target (case-insensitive; of several, the longest) ...
  std::optional<std::string> track_target;
  /// ... or the track under way at this instant (its start to its last sample).
  std::optional<TimeNs> track_utc;
};

/// One track of the night as the mount followed it, from ControllerStatus: when it was on target
/// first, how much of the time after that it stayed there, and the error on the sky.
struct TrackSummary {
  std::uint64_t id = 0;
  std::string target;
  TimeNs t0_ns = 0, end_ns = 0;  ///< its start and its last sample
  std::size_t samples = 0;
  bool ended = false;
  /// Seconds from its start to the first ControllerStatus on target on it (none: never on target).
  std::optional<double> acquire_s;
  long statuses = 0;         ///< ControllerStatus rows on it after the acquisition
  long on_target = 0;        ///< of those, on target
  double on_sky_rms_arcsec = 0, on_sky_max_arcsec = 0;  ///< sqrt((e_az cos alt)^2 + e_alt^2) over those
  Json to_json() const;
};

/// One track of TrackReference samples, as lmt-axis-controller appends them.
struct RecordedTrack {
  std::uint64_t id = 0;
  std::string target;
  TimeNs t0_ns = 0;  ///< its first sample's t_ns - seq x 0.1 s: the track's start
  astro::ReferenceTrajectory reference =
      astro::ReferenceTrajectory::empty(astro::ReferenceTrajectory::kDefaultPeriod_s);
  bool ended = false;       ///< its last sample (flag `last`) is in the record
  std::size_t ignored = 0;  ///< samples after a missing one: the controller cannot append them either
};

/// A change of the active law, from ControllerStatus.controller.
struct LawSwitch {
  TimeNs t_ns = 0;
  std::string from, to;
};

/// One ControllerStatus row (the fields the report uses).
struct StatusRow {
  TimeNs t_ns = 0;
  int mode = 0;  ///< lmt_ControllerMode
  std::string controller;
};

/// One Event row: what a daemon did by itself.
struct EventRow {
  TimeNs t_ns = 0;
  std::string source;
  int severity = 0;  ///< lmt_EventSeverity
  std::string code, text;
};

/// One MirrorStatus row.
struct MirrorStatusRow {
  TimeNs t_ns = 0;
  int state = 0;  ///< lmt_MirrorMode
  double omega_rad_s = 0, omega_ref_rad_s = 0, omega_target_rad_s = 0;
  double focal_length_m = 0, focal_length_target_m = 0, focal_error_um = 0, depth_of_focus_um = 0;
};

/// One MirrorState row.
struct MirrorStateRow {
  std::uint64_t seq = 0;
  TimeNs t_ns = 0;
  double omega_rad_s = 0, current_a = 0, voltage_applied = 0;
};

/// One control step read back (see the file comment).
struct RecordedStep {
  std::uint64_t seq = 0;
  TimeNs t_ns = 0;
  double t_s = 0;  ///< on the track's time axis, as the controller computes it: the metrics' t
  model::AxisState measured;
  /// AxisState.q_tube: the optics (tube side of a structural mode; q without one, and in records
  /// made before the column existed).
  Eigen::Vector2d tube = Eigen::Vector2d::Zero();
  control::Reference reference;
  Eigen::Vector2d tau_applied = Eigen::Vector2d::Zero();  ///< over [t_k, t_k+1]
  std::optional<Eigen::Vector2d> tau_commanded;           ///< AxisCommand seq k, if recorded
  bool braked = false;
};

/// What one pass over the steps found.
struct StepScan {
  long states = 0;                ///< AxisState rows of the mount
  long counted = 0;               ///< steps inside the track while TRACKING
  long outside_track = 0;         ///< steps before, after or beside the selected track
  long without_successor = 0;     ///< states not followed by state k + 1 (end of the record, lost rows)
  long without_command = 0;       ///< counted steps no AxisCommand answered (realtime deadline misses)
  long torque_not_commanded = 0;  ///< counted steps whose applied torque is not their own command's
  /// The state after the last counted step with its reference (the last counted one when the state
  /// after it lies outside the track): the run's final error.
  std::optional<RecordedStep> final_state;
};

class Record {
 public:
  /// Opens the record read-only and reads its metadata, tracks, ControllerStatus and MirrorStatus.
  /// TelemetryError / ConfigError naming the file and what is wrong: not an SQLite file, not a
  /// telemetry record (no _meta format), a topic table missing, no AxisState or TrackReference rows.
  explicit Record(const std::filesystem::path& db, RecordOptions options = {});
  ~Record();
  Record(const Record&) = delete;
  Record& operator=(const Record&) = delete;

  const std::filesystem::path& path() const { return path_; }
  /// _meta as one object (values that are JSON text parsed).
  const Json& meta() const { return meta_; }
  /// The metrics' configuration: --scenario, else _meta's, else one made from the record.
  const config::Scenario& scenario() const { return scenario_; }
  /// Where scenario() came from: "--scenario FILE", "_meta", or "none (defaults)".
  const std::string& scenario_source() const { return scenario_source_; }
  /// The daemons ran a scenario (_meta has one): the controller's scenario time arithmetic applies.
  bool scenario_run() const { return meta_scenario_.has_value(); }
  const std::string& mount_id() const { return mount_id_; }
  double step_s() const { return h_; }
  TimeNs run_start_ns() const { return run_start_ns_; }
  /// The record says its run completed (lmt-sim's finish(); lmt-telemetry records carry no flag).
  std::optional<bool> complete() const;
  const std::vector<RecordedTrack>& tracks() const { return tracks_; }
  const RecordedTrack& track() const { return tracks_[selected_]; }
  /// Every track, "id N 'target' from UTC for S s", one per line: what --track may name.
  std::string describe_tracks() const;
  /// Every track of the record, in order of its start (ControllerStatus rows naming its
  /// track_id; a batch record's, which name none, by time).
  std::vector<TrackSummary> track_summaries() const;
  const std::vector<StatusRow>& statuses() const { return statuses_; }
  /// Law switches over the whole record.
  const std::vector<LawSwitch>& switches() const { return switches_; }
  /// The active law at instant t_ns (from ControllerStatus; _meta "controller" before the first).
  std::string law_at(TimeNs t_ns) const;
  const std::vector<MirrorStatusRow>& mirror_statuses() const { return mirror_statuses_; }
  bool has_mirror() const;

  /// The first and last AxisState instants of the record (every mount: from the t_ns index).
  std::pair<TimeNs, TimeNs> state_span() const;
  /// Streams every counted step in order. Memory O(1): a 4-hour run at 1 ms is 14.4 M steps.
  StepScan for_each_step(const std::function<void(const RecordedStep&)>& each) const;
  /// Streams the mount's MirrorState rows in order.
  void for_each_mirror_state(const std::function<void(const MirrorStateRow&)>& each) const;
  /// The mount's Events in the order recorded (none in a record without the Event table).
  std::vector<EventRow> events() const;

  /// Seconds on the selected track's time axis (the plots' and metrics' t) of instant t_ns.
  double track_time(TimeNs t_ns) const;

 private:
  void read_meta();
  void read_tracks(const RecordOptions& o);
  void read_statuses();
  /// t of state (seq, t_ns) on the track's axis, as lmt-axis-controller's reference() computes it.
  double track_time(std::uint64_t seq, TimeNs t_ns) const;

  std::filesystem::path path_;
  std::unique_ptr<telemetry::Database> db_;
  Json meta_ = Json::object();
  std::optional<config::Scenario> meta_scenario_;
  config::Scenario scenario_;
  std::string scenario_source_;
  std::string mount_id_;
  double h_ = 0.001;
  TimeNs run_start_ns_ = 0;
  std::vector<RecordedTrack> tracks_;
  std::size_t selected_ = 0;
  std::vector<StatusRow> statuses_;
  std::vector<LawSwitch> switches_;
  std::vector<MirrorStatusRow> mirror_statuses_;
};

/// The record's run as lmt-sim reports it: TrackingMetrics over every counted step (t, reference,
/// measured q, applied torque), the final error, the law switches and, with a mirror, its figures
/// from MirrorStatus (see mirror_metrics). `each` (optional) sees every counted step too.
struct RecordAnalysis {
  RunResult result;
  StepScan scan;
};
RecordAnalysis analyse(const Record& record, const std::function<void(const RecordedStep&)>& each = {});

/// The mirror's figures from the record: spin-up time, rate and focal error after it from
/// MirrorStatus (the fluid's focal length; its sampling rate, 10 Hz, bounds their resolution),
/// largest |voltage| from MirrorState (exact). Empty without MirrorStatus rows that have a target.
std::optional<MirrorMetrics> mirror_metrics(const Record& record);

/// metrics.json: the entry summary_json writes for this law in lmt-sim's summary.json (the same
/// code), with the wall time of the run from _meta (null when the record has none).
Json metrics_json(const Record& record, const RunResult& result);

}  // namespace lmt::sim
