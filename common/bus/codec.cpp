#include "bus/codec.hpp"

namespace lmt::bus {

// bus/types.hpp names the IDL's enums by value: they must be lmt.h's.
static_assert(kModeIdle == lmt_MODE_IDLE && kModeSlewing == lmt_MODE_SLEWING && kModeTracking == lmt_MODE_TRACKING &&
              kModeHolding == lmt_MODE_HOLDING && kModeFault == lmt_MODE_FAULT);
static_assert(kAckAccepted == lmt_ACK_ACCEPTED && kAckInProgress == lmt_ACK_IN_PROGRESS &&
              kAckComplete == lmt_ACK_COMPLETE && kAckRejected == lmt_ACK_REJECTED && kAckFailed == lmt_ACK_FAILED &&
              kAckTimeout == lmt_ACK_TIMEOUT && kAckSuperseded == lmt_ACK_SUPERSEDED);
static_assert(kRecorderRecording == lmt_RECORDER_RECORDING && kRecorderDegraded == lmt_RECORDER_DEGRADED &&
              kRecorderStopped == lmt_RECORDER_STOPPED);
static_assert(kEventInfo == lmt_EVENT_INFO && kEventWarning == lmt_EVENT_WARNING && kEventError == lmt_EVENT_ERROR);
static_assert(lmt_MIRROR_STOPPED == 0 && lmt_MIRROR_FAULT == 5);

ControllerStatus decode(const lmt_ControllerStatus& s) {
  ControllerStatus v;
  v.mount_id = str_or_empty(s.mount_id);
  v.t_ns = s.t_ns;
  v.mode = static_cast<int>(s.mode);
  v.controller = str_or_empty(s.controller);
  v.target = str_or_empty(s.target);
  v.fault_reason = str_or_empty(s.fault_reason);
  for (int i = 0; i < 2; ++i) {
    v.q[i] = s.q[i];
    v.qd[i] = s.qd[i];
    v.ref[i] = s.ref[i];
    v.err_arcsec[i] = s.err_arcsec[i];
    v.offset_arcsec[i] = s.offset_arcsec[i];
  }
  v.on_target = s.on_target;
  v.fault = s.fault;
  v.fault_code = static_cast<int>(s.fault_code);
  v.parked = s.parked;
  v.estop = s.estop;
  v.steps = s.steps;
  v.switches = s.switches;
  v.eta_s = s.eta_s;
  v.motion_command = str_or_empty(s.motion_command);
  v.track_id = s.track_id;
  v.pointing_model_id = s.pointing_model_id;
  v.pointing_model = str_or_empty(s.pointing_model);
  v.guide_arcsec[0] = s.guide_arcsec[0];
  v.guide_arcsec[1] = s.guide_arcsec[1];
  return v;
}

AxisState decode(const lmt_AxisState& s) {
  AxisState v;
  v.mount_id = str_or_empty(s.mount_id);
  v.t_ns = s.t_ns;
  v.seq = s.seq;
  for (int i = 0; i < 2; ++i) {
    v.q[i] = s.q[i];
    v.qd[i] = s.qd[i];
    v.tau[i] = s.tau_applied[i];
  }
  v.braked = s.braked;
  v.fault = s.fault;
  v.fault_reason = str_or_empty(s.fault_reason);
  v.commands_received = s.commands_received;
  v.deadline_misses = s.deadline_misses;
  v.latency_us_p50 = s.latency_us_p50;
  v.latency_us_p99 = s.latency_us_p99;
  v.latency_us_p999 = s.latency_us_p999;
  v.latency_us_max = s.latency_us_max;
  v.overruns = s.overruns;
  v.fault_code = static_cast<int>(s.fault_code);
  return v;
}

MirrorStatus decode(const lmt_MirrorStatus& s) {
  MirrorStatus v;
  v.mount_id = str_or_empty(s.mount_id);
  v.state = static_cast<int>(s.state);
  v.omega = s.omega_rad_s;
  v.omega_ref = s.omega_ref_rad_s;
  v.focal_length = s.focal_length_m;
  v.focal_target = s.focal_length_target_m;
  v.focal_error_um = s.focal_error_um;
  v.dof_um = s.depth_of_focus_um;
  v.ready = s.ready;
  v.fault = s.fault;
  v.fault_reason = str_or_empty(s.fault_reason);
  v.eta_s = s.eta_s;
  v.command = str_or_empty(s.command);
  return v;
}

SimClock decode(const lmt_SimClock& s) { return SimClock{str_or_empty(s.mount_id), s.t_ns, s.step, s.step_s}; }

RecorderHealth decode(const lmt_RecorderHealth& h) {
  RecorderHealth v;
  v.name = str_or_empty(h.recorder);
  v.t_ns = h.t_ns;
  v.state = static_cast<int>(h.state);
  v.reason = str_or_empty(h.reason);
  v.text = str_or_empty(h.text);
  v.rows_per_s = h.rows_per_s;
  v.lag_s = h.lag_s;
  v.rows_total = h.rows_total;
  v.rows_pending = h.rows_pending;
  v.gaps = h.gaps;
  v.rows_missing = h.rows_missing;
  v.disk_free_bytes = h.disk_free_bytes;
  v.min_free_bytes = h.min_free_bytes;
  v.file = str_or_empty(h.file);
  v.file_bytes = h.file_bytes;
  v.files = h.files;
  v.retained_bytes = h.retained_bytes;
  v.files_deleted = h.files_deleted;
  return v;
}

void encode(const RecorderHealth& h, lmt_RecorderHealth& s) {
  s = lmt_RecorderHealth{};
  put(s.recorder, h.name, "RecorderHealth.recorder", Oversize::truncate);
  s.t_ns = h.t_ns;
  s.state = static_cast<lmt_RecorderState>(h.state);
  put(s.reason, h.reason, "RecorderHealth.reason", Oversize::truncate);
  put(s.text, h.text, "RecorderHealth.text", Oversize::truncate);
  s.rows_per_s = h.rows_per_s;
  s.rows_total = h.rows_total;
  s.rows_pending = h.rows_pending;
  s.lag_s = h.lag_s;
  s.gaps = h.gaps;
  s.rows_missing = h.rows_missing;
  s.disk_free_bytes = h.disk_free_bytes;
  s.min_free_bytes = h.min_free_bytes;
  put(s.file, h.file, "RecorderHealth.file", Oversize::truncate);
  s.file_bytes = h.file_bytes;
  s.files = h.files;
  s.retained_bytes = h.retained_bytes;
  s.files_deleted = h.files_deleted;
}

Weather decode(const lmt_Weather& w) {
  return Weather{str_or_empty(w.station), w.t_ns,          w.seq, w.pressure_hpa, w.temperature_c, w.relative_humidity,
                 w.wind_speed_m_s,        str_or_empty(w.source)};
}

void encode(const Weather& w, lmt_Weather& s) {
  s = lmt_Weather{};
  put(s.station, w.station, "Weather.station", Oversize::truncate);
  s.t_ns = w.t_ns;
  s.seq = w.seq;
  s.pressure_hpa = w.pressure_hpa;
  s.temperature_c = w.temperature_c;
  s.relative_humidity = w.relative_humidity;
  s.wind_speed_m_s = w.wind_speed_m_s;
  put(s.source, w.source, "Weather.source", Oversize::truncate);
}

SkyReadout decode(const lmt_SkyReadout& s) {
  SkyReadout v;
  v.mount_id = str_or_empty(s.mount_id);
  v.t_ns = s.t_ns;
  v.az_deg = s.az_deg;
  v.alt_deg = s.alt_deg;
  v.ra_icrs_deg = s.ra_icrs_deg;
  v.dec_icrs_deg = s.dec_icrs_deg;
  v.ra_app_deg = s.ra_app_deg;
  v.dec_app_deg = s.dec_app_deg;
  v.ha_deg = s.ha_deg;
  v.lst_deg = s.lst_deg;
  v.airmass = s.airmass;
  v.parallactic_deg = s.parallactic_deg;
  v.has_target = s.has_target;
  v.target = str_or_empty(s.target);
  v.target_az_deg = s.target_az_deg;
  v.target_alt_deg = s.target_alt_deg;
  v.target_ra_icrs_deg = s.target_ra_icrs_deg;
  v.target_dec_icrs_deg = s.target_dec_icrs_deg;
  v.target_ra_app_deg = s.target_ra_app_deg;
  v.target_dec_app_deg = s.target_dec_app_deg;
  v.on_sky_error_arcsec = s.on_sky_error_arcsec;
  v.pointing_model = str_or_empty(s.pointing_model);
  v.atmosphere = str_or_empty(s.atmosphere);
  v.q_axis_deg[0] = s.q_axis_deg[0];
  v.q_axis_deg[1] = s.q_axis_deg[1];
  return v;
}

void encode(const SkyReadout& v, lmt_SkyReadout& s) {
  s = lmt_SkyReadout{};
  put(s.mount_id, v.mount_id, "SkyReadout.mount_id", Oversize::truncate);
  s.t_ns = v.t_ns;
  s.az_deg = v.az_deg;
  s.alt_deg = v.alt_deg;
  s.ra_icrs_deg = v.ra_icrs_deg;
  s.dec_icrs_deg = v.dec_icrs_deg;
  s.ra_app_deg = v.ra_app_deg;
  s.dec_app_deg = v.dec_app_deg;
  s.ha_deg = v.ha_deg;
  s.lst_deg = v.lst_deg;
  s.airmass = v.airmass;
  s.parallactic_deg = v.parallactic_deg;
  s.has_target = v.has_target;
  put(s.target, v.target, "SkyReadout.target", Oversize::truncate);
  s.target_az_deg = v.target_az_deg;
  s.target_alt_deg = v.target_alt_deg;
  s.target_ra_icrs_deg = v.target_ra_icrs_deg;
  s.target_dec_icrs_deg = v.target_dec_icrs_deg;
  s.target_ra_app_deg = v.target_ra_app_deg;
  s.target_dec_app_deg = v.target_dec_app_deg;
  s.on_sky_error_arcsec = v.on_sky_error_arcsec;
  put(s.pointing_model, v.pointing_model, "SkyReadout.pointing_model", Oversize::truncate);
  put(s.atmosphere, v.atmosphere, "SkyReadout.atmosphere", Oversize::truncate);
  s.q_axis_deg[0] = v.q_axis_deg[0];
  s.q_axis_deg[1] = v.q_axis_deg[1];
}

PointingModelState decode(const lmt_PointingModelState& s) {
  return PointingModelState{str_or_empty(s.mount_id), s.t_ns,           s.id, str_or_empty(s.name),
                            str_or_empty(s.model),    str_or_empty(s.source)};
}

void encode(const PointingModelState& v, lmt_PointingModelState& s) {
  s = lmt_PointingModelState{};
  put(s.mount_id, v.mount_id, "PointingModelState.mount_id", Oversize::truncate);
  s.t_ns = v.t_ns;
  s.id = v.id;
  put(s.name, v.name, "PointingModelState.name");
  put(s.model, v.model, "PointingModelState.model");  // a model too large is refused, never cut
  put(s.source, v.source, "PointingModelState.source", Oversize::truncate);
}

Event decode(const lmt_Event& e) {
  return Event{str_or_empty(e.mount_id), e.t_ns, str_or_empty(e.source), str_or_empty(e.code), str_or_empty(e.text),
               static_cast<int>(e.severity)};
}

void encode(const Event& v, lmt_Event& e) {
  e = lmt_Event{};
  put(e.mount_id, v.mount_id, "Event.mount_id", Oversize::truncate);
  e.t_ns = v.t_ns;
  put(e.source, v.source, "Event.source", Oversize::truncate);
  e.severity = static_cast<lmt_EventSeverity>(v.severity);
  put(e.code, v.code, "Event.code", Oversize::truncate);
  put(e.text, v.text, "Event.text", Oversize::truncate);
}

Event decode(const lmt_EventMark& m) {
  return Event{str_or_empty(m.mount_id), m.t_ns, str_or_empty(m.source), str_or_empty(m.code), str_or_empty(m.text),
               static_cast<int>(m.severity)};
}

CommandAck decode(const lmt_CommandAck& a) {
  return CommandAck{str_or_empty(a.mount_id), str_or_empty(a.command_id), a.t_ns,
                    static_cast<int>(a.state), str_or_empty(a.owner),      str_or_empty(a.reason),
                    a.expected_duration_s,     str_or_empty(a.sender),       str_or_empty(a.operator_name)};
}

static_assert(static_cast<int>(PlanRunState::aborted) == lmt_PLAN_ABORTED, "bus::PlanRunState follows idl");

Alarm decode(const lmt_AlarmState& a) {
  Alarm v;
  v.mount_id = str_or_empty(a.mount_id);
  v.source = str_or_empty(a.source);
  v.code = str_or_empty(a.code);
  v.t_ns = a.t_ns;
  v.severity = static_cast<int>(a.severity);
  v.active = a.active;
  v.acknowledged = a.acknowledged;
  v.acknowledged_by = str_or_empty(a.acknowledged_by);
  v.acknowledged_t_ns = a.acknowledged_t_ns;
  v.raised_t_ns = a.raised_t_ns;
  v.count = a.count;
  v.text = str_or_empty(a.text);
  v.cleared_by = str_or_empty(a.cleared_by);
  return v;
}

void encode(const Alarm& v, lmt_AlarmState& a) {
  a = lmt_AlarmState{};
  put(a.mount_id, v.mount_id, "AlarmState.mount_id", Oversize::truncate);
  put(a.source, v.source, "AlarmState.source", Oversize::truncate);
  put(a.code, v.code, "AlarmState.code", Oversize::truncate);
  a.t_ns = v.t_ns;
  a.severity = static_cast<lmt_EventSeverity>(v.severity);
  a.active = v.active;
  a.acknowledged = v.acknowledged;
  put(a.acknowledged_by, v.acknowledged_by, "AlarmState.acknowledged_by", Oversize::truncate);
  a.acknowledged_t_ns = v.acknowledged_t_ns;
  a.raised_t_ns = v.raised_t_ns;
  a.count = v.count;
  put(a.text, v.text, "AlarmState.text", Oversize::truncate);
  put(a.cleared_by, v.cleared_by, "AlarmState.cleared_by", Oversize::truncate);
}

PlanState decode(const lmt_PlanState& p) {
  PlanState v;
  v.mount_id = str_or_empty(p.mount_id);
  v.t_ns = p.t_ns;
  v.run_id = str_or_empty(p.run_id);
  v.plan = str_or_empty(p.plan);
  v.operator_name = str_or_empty(p.operator_name);
  const int st = static_cast<int>(p.state);
  v.state = st >= 0 && st <= lmt_PLAN_ABORTED ? static_cast<PlanRunState>(st) : PlanRunState::stopped;
  v.step = p.step;
  v.steps = p.steps;
  v.step_text = str_or_empty(p.step_text);
  v.step_ack = str_or_empty(p.step_ack);
  v.eta_s = p.eta_s;
  v.reason = str_or_empty(p.reason);
  return v;
}

void encode(const PlanState& v, lmt_PlanState& p) {
  p = lmt_PlanState{};
  put(p.mount_id, v.mount_id, "PlanState.mount_id", Oversize::truncate);
  p.t_ns = v.t_ns;
  put(p.run_id, v.run_id, "PlanState.run_id", Oversize::truncate);
  put(p.plan, v.plan, "PlanState.plan", Oversize::truncate);
  put(p.operator_name, v.operator_name, "PlanState.operator_name", Oversize::truncate);
  p.state = static_cast<lmt_PlanRunState>(v.state);
  p.step = v.step;
  p.steps = v.steps;
  put(p.step_text, v.step_text, "PlanState.step_text", Oversize::truncate);
  put(p.step_ack, v.step_ack, "PlanState.step_ack", Oversize::truncate);
  p.eta_s = v.eta_s;
  put(p.reason, v.reason, "PlanState.reason", Oversize::truncate);
}

}  // namespace lmt::bus
