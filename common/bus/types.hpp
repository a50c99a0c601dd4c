#pragma once
// The domain types of the topics the clients read (lmtctl, lmt-web, the INDI driver, the
// ephemeris's recorder watch): plain values, copied out of the DDS loans by bus/codec.hpp, one
// per IDL struct, with the IDL's names. No DDS here: client/format.hpp prints them and its unit
// tests build them by hand.
#include <cstdint>
#include <string>

#include "util/time.hpp"

namespace lmt::bus {

// The IDL's enums by value (idl/lmt.idl; bus/codec.cpp checks them against lmt.h).
constexpr int kModeIdle = 0, kModeSlewing = 1, kModeTracking = 2, kModeHolding = 3, kModeFault = 4;
constexpr int kAckAccepted = 0, kAckInProgress = 1, kAckComplete = 2, kAckRejected = 3, kAckFailed = 4,
              kAckTimeout = 5, kAckSuperseded = 6;
constexpr int kRecorderRecording = 0, kRecorderDegraded = 1, kRecorderStopped = 2;
constexpr int kEventInfo = 0, kEventWarning = 1, kEventError = 2;

/// ControllerStatus.
struct ControllerStatus {
  std::string mount_id;
  TimeNs t_ns = 0;
  int mode = kModeIdle;
  std::string controller, target, fault_reason;
  double q[2] = {0, 0}, qd[2] = {0, 0}, ref[2] = {0, 0}, err_arcsec[2] = {0, 0};
  bool on_target = false, fault = false, parked = false, estop = false;
  int fault_code = 0;  ///< idl FaultCode: in FAULT mode what latched it, else the plant's
  double offset_arcsec[2] = {0, 0};
  std::uint64_t steps = 0, switches = 0;
  double eta_s = -1;           ///< the planned motion's remaining time (-1: none)
  std::string motion_command;  ///< the slew / park command it answers
  std::uint64_t track_id = 0;
  std::int64_t pointing_model_id = 0;  ///< the PointingModelState the axis controller slews with
  std::string pointing_model;          ///< its name
  double guide_arcsec[2] = {0, 0};     ///< the guiding on the sky: east, north
};

/// The plant's AxisState (what a client shows of it).
struct AxisState {
  std::string mount_id;
  TimeNs t_ns = 0;
  std::uint64_t seq = 0;
  double q[2] = {0, 0}, qd[2] = {0, 0};
  double tau[2] = {0, 0};  ///< N m applied over the previous step (tau_applied)
  bool braked = false, fault = false;
  std::string fault_reason;
  std::uint64_t commands_received = 0, deadline_misses = 0;
  double latency_us_p50 = 0, latency_us_p99 = 0, latency_us_p999 = 0, latency_us_max = 0;
  std::uint64_t overruns = 0;
  int fault_code = 0;
};

/// MirrorStatus.
struct MirrorStatus {
  std::string mount_id;
  int state = 0;
  double omega = 0, omega_ref = 0, focal_length = 0, focal_target = 0, focal_error_um = 0, dof_um = 0;
  bool ready = false, fault = false;
  std::string fault_reason;
  double eta_s = -1;     ///< until READY (-1: no focal length being reached)
  std::string command;   ///< the mirror-focal-length command being reached
};

/// SimClock.
struct SimClock {
  std::string mount_id;
  TimeNs t_ns = 0;
  std::uint64_t step = 0;
  double step_s = 0;
};

/// RecorderHealth of one recorder (lmt-telemetry); age_s is the reader's: how long ago it arrived.
struct RecorderHealth {
  std::string name;  ///< idl `recorder`
  TimeNs t_ns = 0;
  int state = kRecorderRecording;
  std::string reason, text;
  double rows_per_s = 0, lag_s = -1;
  std::uint64_t rows_total = 0, rows_pending = 0, gaps = 0, rows_missing = 0;
  std::uint64_t disk_free_bytes = 0, min_free_bytes = 0, file_bytes = 0, retained_bytes = 0, files_deleted = 0;
  std::string file;
  std::uint32_t files = 0;
  double age_s = 0;  ///< since it arrived (set by the reader; not on the bus)
};

/// Weather of one station (lmt-weather; common/weather says how it is read and checked).
struct Weather {
  std::string station;
  TimeNs t_ns = 0;  ///< when it was measured (UTC)
  std::uint64_t seq = 0;
  double pressure_hpa = 0, temperature_c = 0, relative_humidity = 0, wind_speed_m_s = 0;
  std::string source;  ///< site, file:PATH, pipe:PATH
};

/// Where a mount points on the sky and where its target is (lmt-ephemeris; common/astro/sky.hpp).
struct SkyReadout {
  std::string mount_id;
  TimeNs t_ns = 0;
  double az_deg = 0, alt_deg = 0, ra_icrs_deg = 0, dec_icrs_deg = 0, ra_app_deg = 0, dec_app_deg = 0;
  double ha_deg = 0, lst_deg = 0, airmass = -1, parallactic_deg = 0;
  bool has_target = false;
  std::string target;
  double target_az_deg = 0, target_alt_deg = 0, target_ra_icrs_deg = 0, target_dec_icrs_deg = 0;
  double target_ra_app_deg = 0, target_dec_app_deg = 0;
  double on_sky_error_arcsec = -1;
  std::string pointing_model, atmosphere;
  double q_axis_deg[2] = {0, 0};  ///< the axis angles it was computed from
};

/// The mount's pointing model in force (lmt-ephemeris; astro/pointing_model.hpp).
struct PointingModelState {
  std::string mount_id;
  TimeNs t_ns = 0;
  std::int64_t id = 0;
  std::string name;   ///< "none" without a model
  std::string model;  ///< MODEL.json, compact ("": none)
  std::string source;
};

/// An Event, or an EventMark (the first or the latest Event of a code: `last` says which).
struct Event {
  std::string mount_id;
  TimeNs t_ns = 0;
  std::string source, code, text;
  int severity = kEventInfo;
};

/// One CommandAck.
struct CommandAck {
  std::string mount_id, command_id;
  TimeNs t_ns = 0;
  int state = kAckAccepted;
  std::string owner, reason;
  double expected_duration_s = 0;
  std::string sender;  ///< the GUID of the OperatorCommand writer the command came on
  std::string operator_name;  ///< who the command named as its operator ("" : not named)
};

/// One alarm of a mount's list (AlarmState; supervisor/alarms.hpp).
struct Alarm {
  std::string mount_id, source, code;
  TimeNs t_ns = 0;
  int severity = kEventWarning;
  bool active = true, acknowledged = false;
  std::string acknowledged_by;
  TimeNs acknowledged_t_ns = 0, raised_t_ns = 0;
  std::uint32_t count = 0;
  std::string text, cleared_by;
};

/// idl PlanRunState, in the same order.
enum class PlanRunState { running, complete, stopped, aborted };
/// RUNNING, COMPLETE, STOPPED, ABORTED.
inline const char* plan_run_state_name(PlanRunState s) {
  switch (s) {
    case PlanRunState::running: return "RUNNING";
    case PlanRunState::complete: return "COMPLETE";
    case PlanRunState::stopped: return "STOPPED";
    case PlanRunState::aborted: return "ABORTED";
  }
  return "?";
}

/// A night plan run by lmtctl plan (client/plan.hpp), as lmt-web shows it.
struct PlanState {
  std::string mount_id;
  TimeNs t_ns = 0;
  std::string run_id, plan, operator_name;
  PlanRunState state = PlanRunState::running;
  std::uint32_t step = 0, steps = 0;
  std::string step_text, step_ack;
  double eta_s = -1;  ///< s until the plan's expected end; < 0: not known
  std::string reason;
};

}  // namespace lmt::bus
