#include "client/format.hpp"

#include "astro/coordinates.hpp"
#include "bus/codec.hpp"
#include "telemetry/sample_json.hpp"

#include <algorithm>
#include <cmath>
#include <cstdarg>
#include <cstdio>
#include <numbers>
#include <tuple>
#include <vector>

namespace lmt::client {

namespace {

constexpr double kRadToDeg = 180.0 / std::numbers::pi;

/// printf into a string (the formats are the ones lmtctl has always printed).
__attribute__((format(printf, 2, 3))) void appendf(std::string& out, const char* fmt, ...) {
  va_list ap, aq;
  va_start(ap, fmt);
  va_copy(aq, ap);
  const int n = std::vsnprintf(nullptr, 0, fmt, ap);
  va_end(ap);
  if (n > 0) {
    std::vector<char> buf(static_cast<std::size_t>(n) + 1);
    std::vsnprintf(buf.data(), buf.size(), fmt, aq);
    out.append(buf.data(), static_cast<std::size_t>(n));
  }
  va_end(aq);
}

std::string num(double x) { return format_number(x); }

/// A topic's sample as the IDL's reflection has it (telemetry::sample_json): every member under
/// its IDL name, enums by their short names. `v`, a bus type, back into its IDL sample first.
template <class Sample, class V>
OJson reflected(const char* topic, const V& v) {
  Sample s{};
  bus::encode(v, s);
  return telemetry::sample_json(telemetry::topic(topic), &s);
}

/// An instant as ISO 8601 UTC, "" for none (0: before any clock).
std::string utc_or_empty(std::int64_t t_ns, int digits = 3) { return t_ns > 0 ? format_utc_iso8601(t_ns, digits) : ""; }

}  // namespace

// The IDL's enums by their short names, from its reflection (telemetry/schema.hpp): an
// enumerator added to the IDL is named here without code.
const char* mode_name(int mode) { return telemetry::enum_name("ControllerMode", mode); }
const char* ack_name(int state) { return telemetry::enum_name("AckState", state); }
const char* mirror_state_name(int state) { return telemetry::enum_name("MirrorMode", state, "?"); }
const char* severity_name(int s) { return telemetry::enum_name("EventSeverity", s, "?"); }
const char* fault_code_name(int code) { return telemetry::enum_name("FaultCode", code); }

double wrap360(double deg) {
  double a = std::fmod(deg, 360.0);
  if (a < 0) a += 360.0;
  if (a >= 360.0) a = 0.0;  // fmod of a tiny negative number plus 360 can round to 360
  return a;
}

OJson sky_json(const bus::SkyReadout& v, double age_s) {
  // Every member by its IDL name; where the listener knows better, "not known" as null and the
  // target's place as one object (null without a target), then when it was and how long ago.
  OJson j = reflected<lmt_SkyReadout>("SkyReadout", v);
  j["airmass"] = v.airmass >= 0 ? OJson(v.airmass) : OJson(nullptr);
  j["on_sky_error_arcsec"] = v.has_target ? OJson(v.on_sky_error_arcsec) : OJson(nullptr);
  j["target"] = v.has_target ? OJson{{"name", v.target},
                                     {"az_deg", v.target_az_deg},
                                     {"alt_deg", v.target_alt_deg},
                                     {"ra_icrs_deg", v.target_ra_icrs_deg},
                                     {"dec_icrs_deg", v.target_dec_icrs_deg},
                                     {"ra_app_deg", v.target_ra_app_deg},
                                     {"dec_app_deg", v.target_dec_app_deg}}
                             : OJson(nullptr);
  j["utc"] = format_utc_iso8601(v.t_ns, 3);
  j["age_s"] = std::round(age_s * 1000) / 1000;
  return j;
}

std::string sky_text(const bus::SkyReadout* v, double age_s) {
  if (v == nullptr) return "  sky: no SkyReadout heard (is lmt-ephemeris running?)\n";
  std::string o;
  appendf(o, "  sky: RA %s Dec %s (ICRS), RA %s Dec %s (apparent); az %.4f alt %.4f deg\n",
          astro::format_ra(v->ra_icrs_deg, 2).c_str(), astro::format_dec(v->dec_icrs_deg, 1).c_str(),
          astro::format_ra(v->ra_app_deg, 2).c_str(), astro::format_dec(v->dec_app_deg, 1).c_str(), v->az_deg,
          v->alt_deg);
  if (v->airmass >= 0)
    appendf(o, "  sky: hour angle %+.4f h, LST %.4f h, airmass %.3f, parallactic angle %+.2f deg\n", v->ha_deg / 15,
            v->lst_deg / 15, v->airmass, v->parallactic_deg);
  else
    appendf(o, "  sky: hour angle %+.4f h, LST %.4f h, below the horizon\n", v->ha_deg / 15, v->lst_deg / 15);
  if (v->has_target)
    appendf(o, "  sky: target %s at RA %s Dec %s (ICRS); on-sky error %.3f\"\n", v->target.c_str(),
            astro::format_ra(v->target_ra_icrs_deg, 2).c_str(), astro::format_dec(v->target_dec_icrs_deg, 1).c_str(),
            v->on_sky_error_arcsec);
  appendf(o, "  sky: pointing model %s; refraction %s\n", v->pointing_model.c_str(), v->atmosphere.c_str());
  if (age_s > 2.0) appendf(o, "  (stale: last SkyReadout %.1f s ago)\n", age_s);
  return o;
}

OJson status_json(const Snapshot& m, const std::string& mount_id) {
  const bus::ControllerStatus& s = *m.status;
  const bus::AxisState* a = m.axis ? &*m.axis : nullptr;
  const double* q = a ? a->q : s.q;
  const double* qd = a ? a->qd : s.qd;
  OJson j;
  j["mount_id"] = mount_id;
  j["t_s"] = a && m.clock ? OJson(static_cast<double>(a->seq) * m.clock->step_s) : OJson(nullptr);
  j["utc"] = a ? OJson(format_utc_iso8601(a->t_ns, 3)) : OJson(nullptr);
  j["mode"] = mode_name(s.mode);
  j["controller"] = s.controller;
  j["target"] = s.target;
  j["q_deg"] = {q[0] * kRadToDeg, q[1] * kRadToDeg};
  j["qd_deg_s"] = {qd[0] * kRadToDeg, qd[1] * kRadToDeg};
  j["ref_deg"] = {wrap360(s.ref[0] * kRadToDeg), s.ref[1] * kRadToDeg};
  j["err_arcsec"] = {s.err_arcsec[0], s.err_arcsec[1]};
  j["on_target"] = s.on_target;
  j["parked"] = s.parked;
  j["estop"] = s.estop;
  j["offset_arcsec"] = {s.offset_arcsec[0], s.offset_arcsec[1]};
  j["guide_arcsec"] = {s.guide_arcsec[0], s.guide_arcsec[1]};
  // The planned motion under way: seconds until it is expected done (null: none planned).
  j["eta_s"] = s.eta_s >= 0 ? OJson(std::round(s.eta_s * 10) / 10) : OJson(nullptr);
  j["motion_command"] = s.motion_command;
  j["track_id"] = s.track_id;
  const bool plant_fault = a && a->fault;
  j["fault"] = s.fault || plant_fault;
  j["fault_reason"] = s.fault ? s.fault_reason : plant_fault ? "plant: " + a->fault_reason : std::string();
  j["fault_code"] = fault_code_name(s.fault_code);  // FAULT mode: what latched it; else the plant's
  if (a)
    j["loop"] = {{"steps", a->seq},
                 {"deadline_misses", a->deadline_misses},
                 {"latency_us_p50", a->latency_us_p50},
                 {"latency_us_p99", a->latency_us_p99},
                 {"latency_us_p999", a->latency_us_p999},
                 {"latency_us_max", a->latency_us_max},
                 {"overruns", a->overruns},
                 {"commands_received", a->commands_received}};
  else
    j["loop"] = nullptr;
  j["braked"] = a ? OJson(a->braked) : OJson(nullptr);
  j["controller_steps"] = s.steps;
  j["switches"] = s.switches;
  j["status_utc"] = format_utc_iso8601(s.t_ns, 3);
  j["status_age_s"] = std::round(m.status_age_s * 1000) / 1000;
  j["recording"] = recording_summary(m.recorders);
  j["recorders"] = OJson::array();
  for (const auto& r : m.recorders) j["recorders"].push_back(recorder_json(r));
  j["recorders_evicted"] = m.recorders_evicted;
  if (m.mirror) {
    const bus::MirrorStatus& v = *m.mirror;
    j["mirror"] = {{"state", mirror_state_name(v.state)},
                   {"omega_rad_s", v.omega},
                   {"omega_ref_rad_s", v.omega_ref},
                   {"focal_length_m", v.focal_length},
                   {"focal_length_target_m", v.focal_target},
                   {"focal_error_um", v.focal_error_um},
                   {"depth_of_focus_um", v.dof_um},
                   {"ready", v.ready},
                   {"fault", v.fault},
                   {"fault_reason", v.fault_reason},
                   {"eta_s", v.eta_s >= 0 ? OJson(std::round(v.eta_s * 10) / 10) : OJson(nullptr)},
                   {"command", v.command}};
  } else {
    j["mirror"] = nullptr;
  }
  // With a mirror: the age of its status; without: for how long none has been heard.
  j["mirror_age_s"] = std::round(m.mirror_age_s * 1000) / 1000;
  j["sky"] = m.sky ? sky_json(*m.sky, m.sky_age_s) : OJson(nullptr);
  j["alarms"] = OJson::array();
  for (const auto& a : m.alarms) j["alarms"].push_back(alarm_json(a));
  return j;
}

OJson alarm_json(const bus::Alarm& a) {
  // Every member of AlarmState by its IDL name, then its state in a word and its instants in UTC.
  OJson j = reflected<lmt_AlarmState>("AlarmState", a);
  j["state"] = a.active ? "ACTIVE" : "CLEARED";
  j["acknowledged_utc"] = utc_or_empty(a.acknowledged_t_ns);
  j["raised_utc"] = utc_or_empty(a.raised_t_ns);
  j["utc"] = utc_or_empty(a.t_ns);
  return j;
}

const char* recorder_state_name(const bus::RecorderHealth& r) {
  if (r.age_s > kRecorderSilentAfter_s && r.state != bus::kRecorderStopped) return "SILENT";  // STOPPED stays STOPPED
  return telemetry::enum_name("RecorderState", r.state, "?");
}

std::string recording_summary(const std::vector<bus::RecorderHealth>& rs) {
  if (rs.empty()) return "NONE";
  static const std::vector<std::string> order = {"RECORDING", "DEGRADED", "SILENT", "STOPPED"};
  std::size_t worst = 0;
  for (const auto& r : rs) {
    const auto it = std::find(order.begin(), order.end(), recorder_state_name(r));
    worst = std::max(worst, it == order.end() ? order.size() - 1 : static_cast<std::size_t>(it - order.begin()));
  }
  return order[worst];
}

OJson recorder_json(const bus::RecorderHealth& r) {
  // Every member of RecorderHealth from the IDL's reflection, as the recorder's table has them;
  // then what only the listener knows: SILENT when unheard for a while, and how long ago.
  OJson j = reflected<lmt_RecorderHealth>("RecorderHealth", r);
  j["state"] = recorder_state_name(r);
  j["age_s"] = std::round(r.age_s * 1000) / 1000;
  return j;
}

std::string recorders_text(const std::vector<bus::RecorderHealth>& rs) {
  std::string o;
  if (rs.empty()) appendf(o, "  recorder: NONE heard on the domain: nothing is being recorded\n");
  constexpr double kGiB = 1024.0 * 1024.0 * 1024.0;
  for (const auto& r : rs) {
    const std::string state = recorder_state_name(r);
    appendf(o, "  recorder: %s %s", state.c_str(), r.name.c_str());
    if (state == "SILENT") appendf(o, " (no health for %.0f s: dead or stalled; the last said %s)", r.age_s,
                                   r.state == 2 ? "STOPPED" : r.state == 1 ? "DEGRADED" : "RECORDING");
    appendf(o, "  %.0f rows/s, lag %.2f s, %llu gaps, disk free %.2f GiB, %s (%.2f GiB, %u file%s)", r.rows_per_s,
            r.lag_s, static_cast<unsigned long long>(r.gaps), static_cast<double>(r.disk_free_bytes) / kGiB,
            r.file.c_str(), static_cast<double>(r.file_bytes) / kGiB, r.files, r.files == 1 ? "" : "s");
    if (!r.reason.empty()) appendf(o, "\n    %s: %s", r.reason.c_str(), r.text.c_str());
    appendf(o, "\n");
  }
  return o;
}

std::string status_text(const Snapshot& m, const std::string& mount_id) {
  const bus::ControllerStatus& s = *m.status;
  const bus::AxisState* a = m.axis ? &*m.axis : nullptr;
  const double* q = a ? a->q : s.q;
  const double* qd = a ? a->qd : s.qd;
  std::string o;
  appendf(o, "mount %s", mount_id.c_str());
  if (a) {
    appendf(o, "  %s", format_utc_iso8601(a->t_ns, 3).c_str());
    if (m.clock) appendf(o, "  t = %.3f s", static_cast<double>(a->seq) * m.clock->step_s);
  } else {
    appendf(o, "  (no AxisState from the plant; status of %s)", format_utc_iso8601(s.t_ns, 3).c_str());
  }
  appendf(o, "\n  mode %s  law %s  target %s  on target: %s\n", mode_name(s.mode),
          s.controller.empty() ? "-" : s.controller.c_str(), s.target.empty() ? "-" : s.target.c_str(),
          s.on_target ? "yes" : "no");
  appendf(o, "  %-9s %14s %14s %14s %12s\n", "axis", "q [deg]", "qd [deg/s]", "ref [deg]", "err [\"]");
  const char* names[2] = {"azimuth", "altitude"};
  for (int i = 0; i < 2; ++i)
    appendf(o, "  %-9s %14.6f %14.6f %14.6f %12.3f\n", names[i], q[i] * kRadToDeg, qd[i] * kRadToDeg,
            i == 0 ? wrap360(s.ref[0] * kRadToDeg) : s.ref[1] * kRadToDeg, s.err_arcsec[i]);
  if (a)
    appendf(o, "  loop: %llu steps, %llu deadline misses, latency p50 %.1f us, p99 %.1f us, p99.9 %.1f us, max %.1f us%s\n",
            static_cast<unsigned long long>(a->seq), static_cast<unsigned long long>(a->deadline_misses),
            a->latency_us_p50, a->latency_us_p99, a->latency_us_p999, a->latency_us_max, a->braked ? ", braked" : "");
  if (s.eta_s >= 0)
    appendf(o, "  motion: %s%s%s\n", eta_text(s.track_id != 0 ? "track" : s.target == "park" ? "park" : !s.motion_command.empty() ? "slew" : "stop",
                     s.eta_s).c_str(),
            s.motion_command.empty() ? "" : ", command ", s.motion_command.c_str());
  if (s.estop) appendf(o, "  EMERGENCY STOP latched: axes braked until 'reset'\n");
  if (s.parked) appendf(o, "  parked: motion commands refused until 'unpark'\n");
  if (s.offset_arcsec[0] != 0 || s.offset_arcsec[1] != 0)
    appendf(o, "  pointing offset: az %.3f\", alt %.3f\"\n", s.offset_arcsec[0], s.offset_arcsec[1]);
  if (s.guide_arcsec[0] != 0 || s.guide_arcsec[1] != 0)
    appendf(o, "  guiding on the sky: east %.3f\", north %.3f\"\n", s.guide_arcsec[0], s.guide_arcsec[1]);
  if (s.mode == bus::kModeFault) appendf(o, "  FAULT mode: %s\n", fault_code_name(s.fault_code));
  if (s.fault) appendf(o, "  FAULT (controller): %s\n", s.fault_reason.c_str());
  if (a && a->fault) appendf(o, "  FAULT (plant, %s): %s\n", fault_code_name(a->fault_code), a->fault_reason.c_str());
  if (!s.fault && !(a && a->fault)) appendf(o, "  fault: none\n");
  if (m.mirror) {
    const bus::MirrorStatus& v = *m.mirror;
    appendf(o,
            "  mirror: %s  rate %.6f rad/s (ref %.6f)  focal length %.6f m (target %.6f, error %.2f um, "
            "depth of focus +-%.2f um)%s\n",
            mirror_state_name(v.state), v.omega, v.omega_ref, v.focal_length, v.focal_target, v.focal_error_um,
            v.dof_um, v.fault ? ("  FAULT: " + v.fault_reason).c_str() : "");
    if (v.eta_s >= 0) appendf(o, "  mirror: %s\n", eta_text("mirror-focal-length", v.eta_s).c_str());
    if (m.mirror_age_s > 2.0) appendf(o, "  (stale: last MirrorStatus %.1f s ago)\n", m.mirror_age_s);
  } else {
    appendf(o, "  mirror: no MirrorStatus heard for %.1f s (is lmt-mirror-controller running?)\n", m.mirror_age_s);
  }
  o += sky_text(m.sky ? &*m.sky : nullptr, m.sky_age_s);
  o += recorders_text(m.recorders);
  if (m.recorders_evicted > 0)
    appendf(o, "  recorders: %llu names evicted from this client's bounded table (more recorders than it keeps: a flood?)\n",
            static_cast<unsigned long long>(m.recorders_evicted));
  for (const auto& al : m.alarms)
    appendf(o, "  alarm: %s %s %s %s%s, x%u: %s\n", al.active ? "ACTIVE" : "CLEARED",
            al.severity >= 2 ? "ERROR" : "WARNING", al.source.c_str(), al.code.c_str(),
            al.acknowledged ? (" (acknowledged by " + al.acknowledged_by + ")").c_str() : " (not acknowledged)",
            static_cast<unsigned>(al.count), al.text.c_str());
  if (m.status_age_s > 2.0) appendf(o, "  (stale: last ControllerStatus %.1f s ago)\n", m.status_age_s);
  return o;
}

std::string status_print(const Snapshot& m, const Options& o) {
  return o.json ? status_json(m, o.mount_id).dump() + "\n" : status_text(m, o.mount_id);
}

OJson fleet_json(const Fleet& f) {
  OJson j;
  j["mounts"] = OJson::array();
  for (const auto& [id, snap] : f) j["mounts"].push_back(status_json(snap, id));
  j["count"] = f.size();
  return j;
}

std::string fleet_text(const Fleet& f) {
  std::string o;
  appendf(o, "%-12s %-9s %-9s %-14s %11s %10s %10s %10s %-3s %-10s %10s %7s\n", "mount", "mode", "law", "target",
          "az [deg]", "alt [deg]", "err az\"", "err alt\"", "on", "fault", "steps", "misses");
  for (const auto& [id, m] : f) {
    const bus::ControllerStatus& s = *m.status;
    const bus::AxisState* a = m.axis ? &*m.axis : nullptr;
    const double* q = a ? a->q : s.q;
    const bool plant_fault = a && a->fault;
    const char* fault = s.mode == bus::kModeFault || s.fault ? fault_code_name(s.fault_code)
                        : plant_fault                   ? fault_code_name(a->fault_code)
                                                        : "-";
    appendf(o, "%-12s %-9s %-9s %-14s %11.5f %10.5f %10.3f %10.3f %-3s %-10s %10s %7s%s\n", id.c_str(),
            mode_name(s.mode), s.controller.empty() ? "-" : s.controller.c_str(),
            s.target.empty() ? "-" : s.target.c_str(), wrap360(q[0] * kRadToDeg), q[1] * kRadToDeg, s.err_arcsec[0],
            s.err_arcsec[1], s.on_target ? "yes" : "no", fault,
            a ? std::to_string(a->seq).c_str() : "-", a ? std::to_string(a->deadline_misses).c_str() : "-",
            m.status_age_s > 2.0 ? "  (stale)" : "");
  }
  if (f.empty()) appendf(o, "(no mount)\n");
  return o;
}

std::string fleet_print(const Fleet& f, bool json) { return json ? fleet_json(f).dump() + "\n" : fleet_text(f); }

std::string on_target_text(const bus::ControllerStatus& s, const std::string& mount_id) {
  std::string o;
  appendf(o, "mount %s on target (%s, err %.3f\", %.3f\")\n", mount_id.c_str(), mode_name(s.mode), s.err_arcsec[0],
          s.err_arcsec[1]);
  return o;
}

double wait_deadline_s(const bus::ControllerStatus& s, const Options& o, double start_s, double now_s, double deadline_s) {
  if (o.timeout_given) return start_s + o.timeout_s;
  deadline_s = std::max(deadline_s, start_s + o.timeout_s);
  if (s.eta_s >= 0 && std::isfinite(s.eta_s))
    deadline_s = std::max(deadline_s, now_s + s.eta_s * (1 + kEtaMarginFraction) + kEtaMargin_s);
  return deadline_s;
}

std::string not_on_target_message(const bus::ControllerStatus& s, const Options& opts, double waited_s) {
  std::string o;
  appendf(o, "lmtctl: mount '%s' not on target within %s s (mode %s, err %.3f\", %.3f\"%s%s)\n", opts.mount_id.c_str(),
          num(waited_s < 0 ? opts.timeout_s : waited_s).c_str(), mode_name(s.mode), s.err_arcsec[0], s.err_arcsec[1],
          s.fault ? ", fault: " : "", s.fault ? s.fault_reason.c_str() : "");
  return o;
}

std::string no_status_message(const Options& opts, bool all) {
  std::string o;
  if (all)
    appendf(o, "lmtctl: no ControllerStatus from any mount on domain %d within %s s (is lmt-axis-controller running?)\n",
            opts.domain, num(opts.timeout_s).c_str());
  else
    appendf(o, "lmtctl: no ControllerStatus from mount '%s' on domain %d within %s s (is lmt-axis-controller running?)\n",
            opts.mount_id.c_str(), opts.domain, num(opts.timeout_s).c_str());
  return o;
}

OJson event_json(const bus::Event& e) {
  OJson j = reflected<lmt_Event>("Event", e);  // every member of Event by its IDL name
  j["utc"] = utc_or_empty(e.t_ns);
  return j;
}

std::vector<bus::Event> event_history(std::vector<bus::Event> v) {
  const auto key = [](const bus::Event& e) { return std::tie(e.t_ns, e.source, e.code, e.text, e.severity); };
  std::stable_sort(v.begin(), v.end(), [&](const bus::Event& a, const bus::Event& b) { return a.t_ns < b.t_ns; });
  std::vector<bus::Event> out;
  for (auto& e : v) {
    // The same Event as a recent one and as a mark: equal times, so at most a few apart.
    bool seen = false;
    for (auto it = out.rbegin(); it != out.rend() && it->t_ns == e.t_ns; ++it) seen = seen || key(*it) == key(e);
    if (!seen) out.push_back(std::move(e));
  }
  return out;
}

std::string event_line(const bus::Event& e, bool json) {
  if (json) return event_json(e).dump() + "\n";
  std::string o;
  appendf(o, "%s %-7s %-19s %-16s %s\n", e.t_ns > 0 ? format_utc_iso8601(e.t_ns, 3).c_str() : "-",
          severity_name(e.severity), e.source.c_str(), e.code.c_str(), e.text.c_str());
  return o;
}

std::string no_events_text(const Options& opts) {
  std::string o;
  appendf(o, "no events from mount '%s' on domain %d\n", opts.mount_id.c_str(), opts.domain);
  return o;
}

std::string eta_text(const std::string& command, double eta_s) {
  const char* what = command == "park"                  ? "parked"
                     : command == "mirror-focal-length" ? "mirror READY"
                     : command == "track" || command == "slew" ? "on target"
                                                               : "done";
  std::string o;
  appendf(o, "%s in ~%.1f s", what, eta_s);
  return o;
}

OJson plan_json(const bus::PlanState& p, double heard_s_ago) {
  // Every member of PlanState by its IDL name (an ETA not known as null), then what only the
  // listener knows: how long ago it was heard, and a running plan unheard for too long as lost.
  OJson j = reflected<lmt_PlanState>("PlanState", p);
  j["eta_s"] = p.eta_s >= 0 && std::isfinite(p.eta_s) ? OJson(std::round(p.eta_s * 10) / 10) : OJson(nullptr);
  j["utc"] = utc_or_empty(p.t_ns, 0);
  j["heard_s_ago"] = std::round(heard_s_ago * 10) / 10;
  j["lost"] = p.state == bus::PlanRunState::running && heard_s_ago > kPlanLost_s;
  return j;
}

std::string progress_line(const std::string& name, const std::string& id, const bus::CommandAck& a) {
  std::string o;
  // The operator is lmtctl's own (--operator): said in --json, not repeated on each line here.
  appendf(o, "%s %s: %s by %s", name.c_str(), id.c_str(), ack_name(a.state), a.owner.c_str());
  if (a.expected_duration_s > 0 && std::isfinite(a.expected_duration_s))
    appendf(o, ", %s", eta_text(name, a.expected_duration_s).c_str());
  if (!a.reason.empty()) appendf(o, ": %s", a.reason.c_str());
  o += "\n";
  return o;
}

Outcome final_outcome(const std::string& name, const std::string& id, const bus::CommandAck& a, bool json) {
  Outcome r;
  if (json) {
    OJson j;
    j["command_id"] = id;
    j["command"] = name;
    j["state"] = ack_name(a.state);
    j["owner"] = a.owner;
    j["operator"] = a.operator_name;
    j["reason"] = a.reason;
    r.out = j.dump() + "\n";
  } else if (a.state == bus::kAckComplete) {
    appendf(r.out, "%s %s: COMPLETE by %s\n", name.c_str(), id.c_str(), a.owner.c_str());
  }
  if (a.state == bus::kAckComplete) return r;
  appendf(r.err, "lmtctl: %s %s: %s by %s: %s\n", name.c_str(), id.c_str(), ack_name(a.state), a.owner.c_str(),
          a.reason.empty() ? "(no reason given)" : a.reason.c_str());
  r.exit = a.state == bus::kAckTimeout ? kExitNothing : kExitUsage;
  return r;
}

}  // namespace lmt::client
