#pragma once
// lmtctl's output: what it prints, as text for a person or one JSON object per print (--json),
// from the domain types of the samples it received (bus/types.hpp, decoded by bus/codec.hpp).
// No DDS, no I/O: each function returns the text; tests/unit/test_lmtctl checks it.
#include <cstdint>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "bus/types.hpp"
#include "client/command.hpp"
#include "util/time.hpp"

namespace lmt::client {

const char* mode_name(int mode);
const char* ack_name(int state);
const char* mirror_state_name(int state);
const char* severity_name(int severity);
/// An azimuth in [0, 360) deg.
double wrap360(double deg);
/// idl FaultCode by its short name (the IDL's reflection: NONE, WATCHDOG, ESTOP, ...), UNKNOWN for
/// a value it does not name. mode_name, ack_name likewise; mirror_state_name, severity_name "?".
const char* fault_code_name(int code);

/// A recorder publishes its health about 1 Hz: older than this, it is SILENT (dead or stalled).
constexpr double kRecorderSilentAfter_s = 3.0;
/// RECORDING, DEGRADED, STOPPED, or SILENT when its health is older than kRecorderSilentAfter_s
/// (a recorder whose last word was STOPPED stays STOPPED).
const char* recorder_state_name(const bus::RecorderHealth& r);
/// The domain's recording as one word: NONE (no recorder heard), else the worst of the recorders
/// (RECORDING < DEGRADED < SILENT < STOPPED).
std::string recording_summary(const std::vector<bus::RecorderHealth>& rs);
/// One recorder's health as JSON: every RecorderHealth member under its IDL name, from the IDL's
/// reflection (telemetry/sample_json.hpp), its "state" as recorder_state_name says it (SILENT
/// included), and "age_s", how long ago it was heard.
OJson recorder_json(const bus::RecorderHealth& r);
/// One line for a person ("  recorder: ...\n"); with no recorder, says that nothing is recorded.
std::string recorders_text(const std::vector<bus::RecorderHealth>& rs);

/// What one status print shows.
struct Snapshot {
  std::optional<bus::ControllerStatus> status;  ///< required by the status functions below
  std::optional<bus::AxisState> axis;
  std::optional<bus::SimClock> clock;
  std::optional<bus::MirrorStatus> mirror;
  double status_age_s = 0;  ///< since the last ControllerStatus arrived
  std::vector<bus::RecorderHealth> recorders;  ///< every recorder heard on the domain (not per mount)
  /// Since the last MirrorStatus arrived; without one, for how long none has been heard.
  double mirror_age_s = 0;
  std::uint64_t recorders_evicted = 0;  ///< names the client's bounded board let go (a flood of names)
  std::optional<bus::SkyReadout> sky;  ///< lmt-ephemeris's sky readout of the mount, when heard
  double sky_age_s = 0;                ///< since it arrived
  std::vector<bus::Alarm> alarms;      ///< the mount's alarm list (AlarmState), newest first
};

/// One alarm as status_json's "alarms" lists it: every AlarmState member under its IDL name (the
/// IDL's reflection, severity by name), then "state" (ACTIVE or CLEARED) and acknowledged_utc,
/// raised_utc and utc ("" for none).
OJson alarm_json(const bus::Alarm& a);

/// The sky readout (SkyReadout, lmt-ephemeris) as status_json's "sky": every SkyReadout member
/// under its IDL name (the IDL's reflection), but airmass null below the horizon,
/// on_sky_error_arcsec null without a target and "target" the target's name and place as one
/// object (null without one); then utc and age_s.
OJson sky_json(const bus::SkyReadout& v, double age_s);
/// The same for a person; says so when none was heard (`v` null).
std::string sky_text(const bus::SkyReadout* v, double age_s);
/// One status print as JSON. q and qd come from the latest AxisState (the instant of t_s and utc)
/// when the plant's state arrived, else from ControllerStatus; ref and err from ControllerStatus.
/// fault is the controller's or the plant's (fault_reason says whose). "recording" is
/// recording_summary() and "recorders" each recorder's recorder_json().
OJson status_json(const Snapshot& m, const std::string& mount_id);
/// The same for a person (several lines, each ending in a newline).
std::string status_text(const Snapshot& m, const std::string& mount_id);
/// One print of `status`: JSON on one line, or the text.
std::string status_print(const Snapshot& m, const Options& o);

/// status --all: every mount seen on the domain, in mount-id order (each Snapshot has a status).
using Fleet = std::vector<std::pair<std::string, Snapshot>>;
/// {"mounts": [status_json of each mount], "count": N}.
OJson fleet_json(const Fleet& f);
/// A table for a person: a header and one row per mount (mode, law, target, q, error, on target,
/// fault, the plant's steps and deadline misses).
std::string fleet_text(const Fleet& f);
/// One print of `status --all`: JSON on one line, or the table.
std::string fleet_print(const Fleet& f, bool json);

/// wait on-target: the success line, and the message (stderr) when the timeout ran out.
std::string on_target_text(const bus::ControllerStatus& s, const std::string& mount_id);
/// `waited_s`: how long it waited (< 0: --timeout).
std::string not_on_target_message(const bus::ControllerStatus& s, const Options& o, double waited_s = -1);
/// wait on-target without --timeout waits until the ETA of the motion under way (the status's
/// eta_s, from its plan) plus this margin and kEtaMarginFraction of the ETA, at least the default
/// timeout: the margin covers the settle onto the target after the planned motion and the
/// status's delivery.
constexpr double kEtaMargin_s = 5.0, kEtaMarginFraction = 0.1;
/// The latest instant (s on the caller's clock) wait on-target waits for, seen a status at now_s:
/// with --timeout, start_s + timeout (it wins); otherwise the later of `deadline_s` and
/// now_s + eta + the margin.
double wait_deadline_s(const bus::ControllerStatus& s, const Options& o, double start_s, double now_s, double deadline_s);
/// No status within --timeout: from the mount, or (all) from any mount on the domain.
std::string no_status_message(const Options& o, bool all = false);

std::string event_line(const bus::Event& e, bool json);
/// The history a late joiner has: the daemons' recent Events and their EventMarks (the first and
/// the latest of each code), one list in time order (stable for equal times), each Event once.
std::vector<bus::Event> event_history(std::vector<bus::Event> recent_and_marks);
/// One Event as `events --json` prints it: every Event member under its IDL name (the IDL's
/// reflection, severity by name), then its utc ("" before any clock).
OJson event_json(const bus::Event& e);
std::string no_events_text(const Options& o);

/// What an ETA means for a command, as "<what> in ~12.8 s" ("on target", "parked", "mirror READY").
std::string eta_text(const std::string& command, double eta_s);
/// A night plan's state as lmt-web serves it (GET /api/plan, the status stream's "plan"):
/// every PlanState member under its IDL name (the IDL's reflection: plan, run_id, operator_name,
/// state, step, steps, step_text, step_ack, eta_s (null: not known), reason, ...), then utc,
/// heard_s_ago and "lost": RUNNING but not heard for over kPlanLost_s (its lmtctl is gone: the
/// plan runs no more).
OJson plan_json(const bus::PlanState& p, double heard_s_ago);
inline constexpr double kPlanLost_s = 5.0;
/// ACCEPTED / IN_PROGRESS, as text (nothing with --json): "track X: IN_PROGRESS by lmt-ephemeris,
/// on target in ~12.8 s".
std::string progress_line(const std::string& name, const std::string& id, const bus::CommandAck& a);
/// The final ack: what goes to stdout, to stderr, and the exit status.
struct Outcome {
  std::string out, err;
  int exit = kExitOk;
};
Outcome final_outcome(const std::string& name, const std::string& id, const bus::CommandAck& a, bool json);

}  // namespace lmt::client
