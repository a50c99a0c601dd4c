#include "sim/record.hpp"

#include <lmt.h>

#include <algorithm>
#include <cctype>

#include <fmt/format.h>
#include <cmath>
#include <map>
#include <numbers>

#include "bus/bus.hpp"
#include "telemetry/database.hpp"

namespace lmt::sim {
namespace fs = std::filesystem;
using telemetry::Statement;
using telemetry::TelemetryError;

namespace {

constexpr double kArcsecPerRad = 180.0 / std::numbers::pi * 3600.0;
constexpr double kTrackPeriod_s = astro::ReferenceTrajectory::kDefaultPeriod_s;  // as the ephemeris
constexpr long kStatusEvery = 100;       // as lmt-axis-controller: a status every 100 control steps
constexpr double kOnTargetArcsec = 1.0;  // as lmt-axis-controller's on_target
constexpr double kFlatRate_rad_s = 0.1;  // as lmt-mirror-controller: below it the surface is flat

std::string text(sqlite3_stmt* s, int col) {
  const auto* p = sqlite3_column_text(s, col);
  return p ? reinterpret_cast<const char*>(p) : "";
}
double real(sqlite3_stmt* s, int col) { return sqlite3_column_double(s, col); }
std::int64_t integer(sqlite3_stmt* s, int col) { return sqlite3_column_int64(s, col); }
/// 'a', 'b', 'c' for a message.
std::string quoted_list(const std::vector<std::string>& v) {
  std::string out;
  for (const auto& s : v) out += (out.empty() ? "'" : ", '") + s + "'";
  return out;
}
void bind_text(const Statement& st, int col, const std::string& v) {
  sqlite3_bind_text(st.get(), col, v.c_str(), -1, SQLITE_TRANSIENT);
}

}  // namespace

// ---- writing -------------------------------------------------------------------------------------

RunRecorder::RunRecorder(const fs::path& file, const config::Scenario& scenario, const Json& scenario_json,
                         const astro::ReferenceTrajectory& reference, std::string target, std::string controller,
                         std::string mount_id)
    : file_(file), start_(scenario.start), mount_id_(std::move(mount_id)), target_(std::move(target)) {
  // The telemetry Recorder appends to an existing file and skips samples it already holds: a
  // second batch run into the same file would be silently merged into the first.
  if (fs::exists(file))
    throw ConfigError("telemetry record " + file.string() + " already exists: lmt-sim writes a new record, it never " +
                      "appends to one (remove the file or name another)");
  Json meta{{"source", "lmt-sim"},   {"scenario", scenario_json}, {"controller", controller},
            {"mount_id", mount_id_}, {"step_s", scenario.step_s}, {"complete", false}};
  // Large batches: a batch run has no reader waiting for fresh rows; commits are the cost.
  recorder_ = std::make_unique<telemetry::Recorder>(
      telemetry::RecorderConfig{.file = file, .dir = {}, .rotate_bytes = 0, .batch_rows = 100'000, .batch_s = 1e9},
      meta);
  law_ = controller;
  const auto& samples = reference.samples();
  const auto& topic = telemetry::topic("TrackReference");
  for (std::size_t k = 0; k < samples.size(); ++k) {
    const auto& s = samples[k];
    lmt_TrackReference r{};
    bus::put(r.mount_id, mount_id_, "mount_id");
    r.t_ns = scenario.start + seconds_to_ns(s.t_s);  // as lmt-ephemeris: the track's start + seq x 0.1 s
    r.seq = k;
    r.track_id = static_cast<std::uint64_t>(scenario.start);
    for (int i = 0; i < 2; ++i) {
      r.q[i] = s.q[i];
      r.qd[i] = s.qd[i];
      r.qdd[i] = s.qdd[i];
    }
    bus::put(r.target, target_, "target", bus::Oversize::truncate);
    r.last = k + 1 == samples.size();
    recorder_->write(topic, &r);
  }
}

RunRecorder::~RunRecorder() = default;

void RunRecorder::write_state(long k, double t, const model::AxisState& measured, const Eigen::Vector2d& tube) {
  lmt_AxisState s{};
  bus::put(s.mount_id, mount_id_, "mount_id");
  s.t_ns = start_ + seconds_to_ns(t);  // as lmt-plant: start + seconds_to_ns(k h)
  s.seq = static_cast<std::uint64_t>(k);
  for (int i = 0; i < 2; ++i) {
    s.q[i] = measured.q[i];
    s.qd[i] = measured.qd[i];
    s.tau_applied[i] = prev_u_[i];
    s.q_tube[i] = tube[i];
  }
  s.commands_received = static_cast<std::uint64_t>(k);  // commands 0..k-1 applied so far
  recorder_->write(telemetry::topic("AxisState"), &s);
}

void RunRecorder::write_status(long k, TimeNs t_ns, const model::AxisState& measured,
                               const control::Reference& reference, const ClosedLoop& loop) {
  lmt_ControllerStatus st{};
  bus::put(st.mount_id, mount_id_, "mount_id");
  st.t_ns = t_ns;
  st.mode = lmt_MODE_TRACKING;
  status_law_ = std::string(loop.bank().active());
  bus::put(st.controller, status_law_, "controller", bus::Oversize::truncate);
  bus::put(st.target, target_, "target", bus::Oversize::truncate);
  bool on_target = true;
  for (int i = 0; i < 2; ++i) {
    st.q[i] = measured.q[i];
    st.qd[i] = measured.qd[i];
    st.ref[i] = reference.q[i];
    st.err_arcsec[i] = (reference.q[i] - measured.q[i]) * kArcsecPerRad;
    on_target = on_target && std::abs(st.err_arcsec[i]) < kOnTargetArcsec;
  }
  st.on_target = on_target;
  st.eta_s = -1;  // the scenario's direct track: no planned motion
  st.steps = static_cast<std::uint64_t>(k + 1);
  st.switches = static_cast<std::uint64_t>(loop.bank().switches());
  recorder_->write(telemetry::topic("ControllerStatus"), &st);
  law_ = status_law_;
}

void RunRecorder::write_mirror(long k, TimeNs t_ns, const MirrorLoop& m, const mirror::MirrorMeasurement& measured,
                               bool status) {
  lmt_MirrorState ms{};
  bus::put(ms.mount_id, mount_id_, "mount_id");
  ms.t_ns = t_ns;
  ms.seq = static_cast<std::uint64_t>(k);
  ms.omega_rad_s = measured.w_c_rad_s;
  ms.current_a = measured.i_a;
  ms.voltage_applied = prev_voltage_;  // over the previous step, as lmt-plant reports it
  recorder_->write(telemetry::topic("MirrorState"), &ms);
  prev_voltage_ = m.drive().applied_voltage();

  // The state as lmt-mirror-controller names it, from the fluid's true focal error (no 5 s hold).
  using P = mirror::SpinController::Phase;
  const auto& law = m.law();
  const double g = m.drive().params().g_m_s2;
  const double w_f = m.drive().state().w_f;
  const bool flat = std::abs(w_f) < kFlatRate_rad_s;
  const double f_target = std::isfinite(law.target_focal_length()) ? law.target_focal_length() : 0.0;
  const double dof_um = f_target > 0 ? m.drive().params().depth_of_focus_m(f_target) * 1e6 : 0.0;
  const double err_um = f_target > 0 && !flat ? mirror::focal_error_exact(w_f, law.target_rate(), g) * 1e6 : 0.0;
  int mode = lmt_MIRROR_STOPPED;
  switch (law.phase()) {
    case P::kInactive:
    case P::kStopped:
      mode = lmt_MIRROR_STOPPED;
      break;
    case P::kStopping:
      mode = lmt_MIRROR_SPINNING_DOWN;
      break;
    case P::kSlewing:
      mode = lmt_MIRROR_SPINNING_UP;
      break;
    case P::kOnRate:
      mode = !flat && std::abs(err_um) <= dof_um ? lmt_MIRROR_READY : lmt_MIRROR_SETTLING;
      break;
  }
  if (!status && mode == mirror_mode_) return;
  mirror_mode_ = mode;
  lmt_MirrorStatus st{};
  bus::put(st.mount_id, mount_id_, "mount_id");
  st.t_ns = t_ns;
  st.state = static_cast<lmt_MirrorMode>(mode);
  st.omega_rad_s = measured.w_c_rad_s;
  st.omega_ref_rad_s = law.reference().w;
  st.omega_target_rad_s = law.target_rate();
  st.focal_length_m = flat ? 0.0 : mirror::focal_length(w_f, g);
  st.focal_length_target_m = f_target;
  st.focal_error_um = err_um;
  st.depth_of_focus_um = dof_um;
  st.ready = mode == lmt_MIRROR_READY;
  st.eta_s = -1;  // no operator command in a batch run
  recorder_->write(telemetry::topic("MirrorStatus"), &st);
}

void RunRecorder::step(long k, double t, const model::AxisState& measured, const control::Reference& reference,
                       const Eigen::Vector2d& u, const ClosedLoop& loop) {
  write_state(k, t, measured, loop.last_tube());
  const TimeNs t_ns = start_ + seconds_to_ns(t);
  lmt_AxisCommand c{};
  bus::put(c.mount_id, mount_id_, "mount_id");
  c.t_ns = t_ns;
  c.seq = static_cast<std::uint64_t>(k);
  c.tau[0] = u[0];
  c.tau[1] = u[1];
  c.enable = true;
  recorder_->write(telemetry::topic("AxisCommand"), &c);
  prev_u_ = u;
  // As lmt-axis-controller: a status after every 100 steps, and on change (here: the first step
  // and a law switch, so the record says exactly when the law changed).
  const bool periodic = (k + 1) % kStatusEvery == 0;
  if (k == 0 || periodic || loop.bank().active() != law_) write_status(k, t_ns, measured, reference, loop);
  if (loop.mirror()) write_mirror(k, t_ns, *loop.mirror(), loop.mirror()->last_measurement(), k == 0 || periodic);
}

void RunRecorder::end(long n, double t, const model::AxisState& measured, const ClosedLoop& loop) {
  write_state(n, t, measured, loop.plant().true_state().q);
  if (loop.mirror()) {
    // The mirror's last state, measured from a copy: the loop's drive is const here.
    mirror::MirrorDrive drive = loop.mirror()->drive();
    write_mirror(n, start_ + seconds_to_ns(t), *loop.mirror(), drive.measure(), true);
  }
}

void RunRecorder::finish(double wall_time_s) {
  recorder_->flush();
  recorder_.reset();  // closes the file; _meta is completed through a connection of its own
  telemetry::Database db(file_, false);
  Statement m = db.prepare("INSERT OR REPLACE INTO _meta VALUES (?, ?)");
  for (const auto& [k, v] :
       {std::pair<std::string, std::string>{"complete", "true"}, {"wall_time_s", Json(wall_time_s).dump()}}) {
    bind_text(m, 1, k);
    bind_text(m, 2, v);
    m.step();
    m.reset();
  }
}

// ---- reading -------------------------------------------------------------------------------------

Record::Record(const fs::path& db, RecordOptions options) : path_(db) {
  if (!fs::exists(db)) throw TelemetryError("telemetry record " + db.string() + " does not exist");
  if (!fs::is_regular_file(db)) throw TelemetryError("telemetry record " + db.string() + " is not a file");
  db_ = std::make_unique<telemetry::Database>(db, true);
  try {
    read_meta();
  } catch (const TelemetryError& e) {
    // SQLite says "file is not a database" at the first statement, not at open.
    throw TelemetryError(db.string() + " is not a telemetry record (" + e.what() + ")");
  }
  for (const char* t : {"AxisState", "AxisCommand", "TrackReference", "ControllerStatus"})
    if (!db_->has_table(t))
      throw TelemetryError(db.string() + ": table " + t + " is missing: not a telemetry record of idl/lmt.idl " +
                           "(written by lmt-telemetry or lmt-sim --db)");

  // The mount: the only one with AxisState rows, unless named.
  {
    Statement s = db_->prepare("SELECT DISTINCT mount_id FROM AxisState ORDER BY mount_id");
    std::vector<std::string> mounts;
    while (s.step()) mounts.push_back(text(s.get(), 0));
    if (mounts.empty()) throw TelemetryError(db.string() + ": no AxisState rows: the record holds no control step");
    if (options.mount_id) {
      if (std::find(mounts.begin(), mounts.end(), *options.mount_id) == mounts.end())
        throw ConfigError("--mount-id: no AxisState of mount '" + *options.mount_id + "' in " + db.string() +
                          " (mounts: " + quoted_list(mounts) + ")");
      mount_id_ = *options.mount_id;
    } else if (mounts.size() > 1) {
      throw ConfigError(db.string() + " holds several mounts (" + quoted_list(mounts) +
                        "): choose one with --mount-id");
    } else {
      mount_id_ = mounts.front();
    }
  }

  // Scenarios: the one the daemons ran (_meta) sets the time arithmetic; --scenario, if given,
  // the metrics' configuration.
  if (meta_.contains("scenario")) {
    const Json& j = meta_["scenario"];
    if (!j.is_object()) throw ConfigError(db.string() + ": _meta scenario is not a JSON object");
    meta_scenario_ = config::Scenario::from_json(j, db.filename().string() + " _meta scenario");
  }
  if (options.scenario) {
    scenario_ = config::Scenario::from_json(*options.scenario, options.scenario_context);
    scenario_source_ = options.scenario_context;
  } else if (meta_scenario_) {
    scenario_ = *meta_scenario_;
    scenario_source_ = "_meta";
  } else {
    scenario_source_ = "none (default metrics)";
  }
  if (options.steady_from_s) {
    scenario_.metrics.steady_from_s = *options.steady_from_s;
    scenario_source_ += ", --steady-from";
  }

  // The step: the scenario's, else SimClock's, else from the first two states.
  std::int64_t seq0 = 0, t0 = 0;
  {
    Statement s = db_->prepare("SELECT seq, t_ns FROM AxisState WHERE mount_id = ? ORDER BY rowid LIMIT 2");
    bind_text(s, 1, mount_id_);
    s.step();
    seq0 = integer(s.get(), 0);
    t0 = integer(s.get(), 1);
    if (meta_scenario_) {
      h_ = meta_scenario_->step_s;
    } else {
      std::optional<double> clock_step;
      if (db_->has_table("SimClock")) {
        Statement c = db_->prepare("SELECT step_s FROM SimClock WHERE mount_id = ? AND step_s > 0 LIMIT 1");
        bind_text(c, 1, mount_id_);
        if (c.step()) clock_step = real(c.get(), 0);
      }
      if (clock_step)
        h_ = *clock_step;
      else if (options.scenario)
        h_ = scenario_.step_s;
      else if (s.step() && integer(s.get(), 0) > seq0)
        h_ = static_cast<double>(integer(s.get(), 1) - t0) * 1e-9 / static_cast<double>(integer(s.get(), 0) - seq0);
    }
  }
  // As lmt-axis-controller: the run's start from the first state it answered.
  run_start_ns_ = t0 - seconds_to_ns(static_cast<double>(seq0) * h_);

  read_tracks(options);
  read_statuses();
  if (!meta_scenario_ && !options.scenario) {
    scenario_.name = meta_.value("source", std::string("telemetry")) + " record";
    scenario_.start = run_start_ns_;
    scenario_.step_s = h_;
    scenario_.target.star = track().target;
  }
  if (db_->has_table("MirrorStatus")) {
    Statement s = db_->prepare(
        "SELECT t_ns, state, omega_rad_s, omega_ref_rad_s, omega_target_rad_s, focal_length_m, focal_length_target_m, "
        "focal_error_um, depth_of_focus_um FROM MirrorStatus WHERE mount_id = ? ORDER BY t_ns, rowid");
    bind_text(s, 1, mount_id_);
    while (s.step()) {
      auto* p = s.get();
      mirror_statuses_.push_back({integer(p, 0), static_cast<int>(integer(p, 1)), real(p, 2), real(p, 3), real(p, 4),
                                  real(p, 5), real(p, 6), real(p, 7), real(p, 8)});
    }
  }
}

Record::~Record() = default;

void Record::read_meta() {
  if (!db_->has_table("_meta"))
    throw TelemetryError("no _meta table: written by neither lmt-telemetry nor lmt-sim --db");
  Statement s = db_->prepare("SELECT key, value FROM _meta");
  while (s.step()) {
    const std::string k = text(s.get(), 0), v = text(s.get(), 1);
    // The recorder stores JSON values as their text and strings as they are.
    Json parsed = Json::parse(v, nullptr, false);
    meta_[k] = parsed.is_discarded() ? Json(v) : parsed;
  }
  if (!meta_.contains("format") || !meta_["format"].is_string() ||
      !meta_["format"].get<std::string>().starts_with("lmt-telemetry"))
    throw TelemetryError("_meta has no format 'lmt-telemetry N'");
}

void Record::read_tracks(const RecordOptions& o) {
  Statement s = db_->prepare(
      "SELECT track_id, seq, t_ns, q_0, q_1, qd_0, qd_1, qdd_0, qdd_1, target, last FROM TrackReference "
      "WHERE mount_id = ? ORDER BY rowid");
  bind_text(s, 1, mount_id_);
  std::map<std::uint64_t, RecordedTrack> tracks;
  while (s.step()) {
    auto* p = s.get();
    const auto id = static_cast<std::uint64_t>(integer(p, 0));
    const auto seq = static_cast<std::uint64_t>(integer(p, 1));
    const TimeNs t_ns = integer(p, 2);
    astro::ReferenceSample r;
    r.t_s = static_cast<double>(seq) * kTrackPeriod_s;
    r.q = {real(p, 3), real(p, 4)};
    r.qd = {real(p, 5), real(p, 6)};
    r.qdd = {real(p, 7), real(p, 8)};
    auto [it, fresh] = tracks.try_emplace(id);
    RecordedTrack& tr = it->second;
    if (fresh) {  // the controller takes the track's start from the first sample it receives
      tr.id = id;
      tr.target = text(p, 9);
      tr.t0_ns = t_ns - seconds_to_ns(r.t_s);
    } else if (std::abs(static_cast<double>(t_ns - tr.t0_ns) * 1e-9 - r.t_s) > 1e-3) {
      ++tr.ignored;  // not the track's start + seq x 0.1 s: the controller ignores it
      continue;
    }
    if (tr.ignored > 0 && !tr.reference.samples().empty()) {
      ++tr.ignored;  // after a missing sample nothing appends (the controller's append throws too)
      continue;
    }
    try {
      tr.reference.append(r);
      if (integer(p, 10) != 0) tr.ended = true;
    } catch (const ConfigError&) {
      ++tr.ignored;
    }
  }
  for (auto& [id, tr] : tracks)
    if (tr.reference.samples().size() >= 2) tracks_.push_back(std::move(tr));
  if (tracks_.empty())
    throw TelemetryError(path_.string() + ": no track of mount '" + mount_id_ +
                         "' with two or more TrackReference samples: there is no reference to measure against");
  std::stable_sort(tracks_.begin(), tracks_.end(), [](const auto& a, const auto& b) { return a.t0_ns < b.t0_ns; });
  const auto lower = [](std::string s) {
    for (auto& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    return s;
  };
  const auto end_of = [](const RecordedTrack& t) { return t.t0_ns + seconds_to_ns(t.reference.samples().back().t_s); };
  std::optional<std::size_t> chosen;
  std::string asked;
  for (std::size_t i = 0; i < tracks_.size(); ++i) {
    const RecordedTrack& t = tracks_[i];
    const bool match = o.track_id   ? t.id == *o.track_id
                       : o.track_target ? lower(t.target) == lower(*o.track_target)
                       : o.track_utc    ? t.t0_ns <= *o.track_utc && *o.track_utc <= end_of(t)
                                        : false;
    if (match && (!chosen || t.reference.samples().size() >= tracks_[*chosen].reference.samples().size())) chosen = i;
  }
  if (o.track_id) asked = "no track " + std::to_string(*o.track_id);
  if (o.track_target) asked = "no track of '" + *o.track_target + "'";
  if (o.track_utc) asked = "no track under way at " + format_utc_iso8601(*o.track_utc, 3);
  if (!asked.empty()) {
    if (!chosen)
      throw ConfigError("--track: " + asked + " in " + path_.string() + "; its tracks (--track ID, TARGET or a UTC "
                        "instant):\n" + describe_tracks());
    selected_ = *chosen;
  } else {
    for (std::size_t i = 1; i < tracks_.size(); ++i)
      if (tracks_[i].reference.samples().size() >= tracks_[selected_].reference.samples().size()) selected_ = i;
  }
}

std::string Record::describe_tracks() const {
  std::string s;
  for (const auto& t : tracks_)
    s += fmt::format("  id {} '{}' from {} for {:.1f} s{}\n", t.id, t.target, format_utc_iso8601(t.t0_ns, 1),
                     t.reference.samples().back().t_s, t.ended ? "" : " (its end not in the record)");
  return s;
}

Json TrackSummary::to_json() const {
  Json j{{"id", id},
         {"target", target},
         {"start_utc", format_utc_iso8601(t0_ns, 3)},
         {"end_utc", format_utc_iso8601(end_ns, 3)},
         {"duration_s", static_cast<double>(end_ns - t0_ns) * 1e-9},
         {"samples", samples},
         {"ended", ended},
         {"acquire_s", acquire_s ? Json(*acquire_s) : Json(nullptr)},
         {"statuses_after_acquisition", statuses}};
  j["on_target_fraction"] = statuses > 0 ? Json(static_cast<double>(on_target) / static_cast<double>(statuses)) : Json(nullptr);
  j["on_sky_rms_arcsec"] = statuses > 0 ? Json(on_sky_rms_arcsec) : Json(nullptr);
  j["on_sky_max_arcsec"] = statuses > 0 ? Json(on_sky_max_arcsec) : Json(nullptr);
  return j;
}

std::vector<TrackSummary> Record::track_summaries() const {
  struct Row {
    TimeNs t_ns;
    int mode;
    bool on_target;
    std::uint64_t track_id;
    double e_az, e_alt, alt;
  };
  std::vector<Row> rows;
  Statement s = db_->prepare(
      "SELECT t_ns, mode, on_target, track_id, err_arcsec_0, err_arcsec_1, q_1 FROM ControllerStatus WHERE mount_id = ? "
      "ORDER BY t_ns");
  bind_text(s, 1, mount_id_);
  bool named = false;  // the rows name their track (the daemons'); a batch record's do not
  while (s.step()) {
    auto* p = s.get();
    rows.push_back({integer(p, 0), static_cast<int>(integer(p, 1)), integer(p, 2) != 0,
                    static_cast<std::uint64_t>(integer(p, 3)), real(p, 4), real(p, 5), real(p, 6)});
    named = named || rows.back().track_id != 0;
  }
  std::vector<TrackSummary> out;
  for (const auto& t : tracks_) {
    TrackSummary m;
    m.id = t.id;
    m.target = t.target;
    m.t0_ns = t.t0_ns;
    m.end_ns = t.t0_ns + seconds_to_ns(t.reference.samples().back().t_s);
    m.samples = t.reference.samples().size();
    m.ended = t.ended;
    double sum2 = 0;
    for (const Row& r : rows) {
      const bool on_it = named ? r.track_id == t.id : r.t_ns >= m.t0_ns && r.t_ns <= m.end_ns;
      if (!on_it) continue;
      if (!m.acquire_s) {
        if (r.on_target && r.mode == lmt_MODE_TRACKING) m.acquire_s = static_cast<double>(r.t_ns - m.t0_ns) * 1e-9;
        else continue;
      }
      ++m.statuses;
      m.on_target += r.on_target ? 1 : 0;
      const double e = std::hypot(r.e_az * std::cos(r.alt), r.e_alt);
      sum2 += e * e;
      m.on_sky_max_arcsec = std::max(m.on_sky_max_arcsec, e);
    }
    if (m.statuses > 0) m.on_sky_rms_arcsec = std::sqrt(sum2 / static_cast<double>(m.statuses));
    out.push_back(std::move(m));
  }
  return out;
}

void Record::read_statuses() {
  Statement s = db_->prepare("SELECT t_ns, mode, controller FROM ControllerStatus WHERE mount_id = ? ORDER BY rowid");
  bind_text(s, 1, mount_id_);
  while (s.step()) statuses_.push_back({integer(s.get(), 0), static_cast<int>(integer(s.get(), 1)), text(s.get(), 2)});
  std::stable_sort(statuses_.begin(), statuses_.end(), [](const auto& a, const auto& b) { return a.t_ns < b.t_ns; });
  std::string law;
  for (const auto& st : statuses_) {
    if (st.controller.empty()) continue;
    if (!law.empty() && st.controller != law) switches_.push_back({st.t_ns, law, st.controller});
    law = st.controller;
  }
}

std::vector<EventRow> Record::events() const {
  std::vector<EventRow> v;
  if (!db_->has_table("Event")) return v;
  Statement s = db_->prepare("SELECT t_ns, source, severity, code, text FROM Event WHERE mount_id = ? ORDER BY rowid");
  bind_text(s, 1, mount_id_);
  while (s.step())
    v.push_back({integer(s.get(), 0), text(s.get(), 1), static_cast<int>(integer(s.get(), 2)), text(s.get(), 3),
                 text(s.get(), 4)});
  return v;
}

std::optional<bool> Record::complete() const {
  if (!meta_.contains("complete") || !meta_["complete"].is_boolean()) return std::nullopt;
  return meta_["complete"].get<bool>();
}

std::string Record::law_at(TimeNs t_ns) const {
  std::string law = meta_.value("controller", std::string());
  for (const auto& st : statuses_) {
    if (st.t_ns > t_ns) break;
    if (!st.controller.empty()) law = st.controller;
  }
  if (law.empty() && !statuses_.empty()) law = statuses_.front().controller;
  return law;
}

bool Record::has_mirror() const {
  if (!db_->has_table("MirrorState")) return false;
  Statement s = db_->prepare("SELECT 1 FROM MirrorState WHERE mount_id = ? LIMIT 1");
  bind_text(s, 1, mount_id_);
  return s.step();
}

std::pair<TimeNs, TimeNs> Record::state_span() const {
  Statement s = db_->prepare("SELECT MIN(t_ns), MAX(t_ns) FROM AxisState");
  s.step();
  return {integer(s.get(), 0), integer(s.get(), 1)};
}

double Record::track_time(TimeNs t_ns) const { return static_cast<double>(t_ns - track().t0_ns) * 1e-9; }

double Record::track_time(std::uint64_t seq, TimeNs t_ns) const {
  // lmt-axis-controller's reference(): with a scenario, the law's t = seq h less the track's start
  // after the run's; otherwise the state's instant less the track's start.
  if (scenario_run()) return static_cast<double>(seq) * h_ - static_cast<double>(track().t0_ns - run_start_ns_) * 1e-9;
  return static_cast<double>(t_ns - track().t0_ns) * 1e-9;
}

StepScan Record::for_each_step(const std::function<void(const RecordedStep&)>& each) const {
  struct Row {
    std::uint64_t seq;
    TimeNs t_ns;
    model::AxisState x;
    Eigen::Vector2d tau_applied;
    bool braked;
    Eigen::Vector2d tube;
  };
  // q_tube (the optics) from records that have it, else the encoder's q.
  const bool has_tube = db_->has_column("AxisState", "q_tube_0");
  Statement s = db_->prepare(std::string("SELECT seq, t_ns, q_0, q_1, qd_0, qd_1, tau_applied_0, tau_applied_1, braked, ") +
                             (has_tube ? "q_tube_0, q_tube_1" : "q_0, q_1") + " FROM AxisState WHERE mount_id = ? ORDER BY rowid");
  bind_text(s, 1, mount_id_);
  Statement c = db_->prepare("SELECT seq, tau_0, tau_1 FROM AxisCommand WHERE mount_id = ? ORDER BY rowid");
  bind_text(c, 1, mount_id_);
  bool command_row = c.step();

  const RecordedTrack& tr = track();
  // The controller leaves a track when the next one's first sample arrives, at about its start.
  std::optional<TimeNs> next_track_t0;
  for (const auto& t : tracks_)
    if (t.id > tr.id && (!next_track_t0 || t.t0_ns < *next_track_t0)) next_track_t0 = t.t0_ns;
  std::size_t status = 0;  // statuses_[status - 1] is the newest at or before the state

  StepScan scan;
  auto reference_at = [&](const Row& r) -> std::optional<RecordedStep> {
    while (status < statuses_.size() && statuses_[status].t_ns <= r.t_ns) ++status;
    if (status > 0 && statuses_[status - 1].mode != lmt_MODE_TRACKING) return std::nullopt;
    // Not the law's doing: the plant braked (watchdog, estop; a controller stopped first).
    if (r.braked) return std::nullopt;
    if (next_track_t0 && r.t_ns >= *next_track_t0) return std::nullopt;
    const double t = track_time(r.seq, r.t_ns);
    if (!tr.reference.covers(t)) return std::nullopt;
    RecordedStep st;
    st.seq = r.seq;
    st.t_ns = r.t_ns;
    st.t_s = t;
    st.measured = r.x;
    st.tube = r.tube;
    const auto p = tr.reference.at(t);
    st.reference = {p.q, p.qd, p.qdd};
    st.braked = r.braked;
    return st;
  };
  auto read = [](sqlite3_stmt* p) {
    return Row{static_cast<std::uint64_t>(integer(p, 0)),
               integer(p, 1),
               {{real(p, 2), real(p, 3)}, {real(p, 4), real(p, 5)}},
               {real(p, 6), real(p, 7)},
               integer(p, 8) != 0,
               {real(p, 9), real(p, 10)}};
  };

  std::optional<Row> prev;
  std::optional<RecordedStep> prev_step;
  auto handle = [&](const Row& cur) {
    // prev's step is complete: cur tells the torque that acted over it.
    std::optional<Eigen::Vector2d> commanded;
    while (command_row && static_cast<std::uint64_t>(integer(c.get(), 0)) < prev->seq) command_row = c.step();
    if (command_row && static_cast<std::uint64_t>(integer(c.get(), 0)) == prev->seq)
      commanded = Eigen::Vector2d(real(c.get(), 1), real(c.get(), 2));
    std::optional<RecordedStep> cur_step = reference_at(cur);
    if (!prev_step) {
      ++scan.outside_track;
    } else if (cur.seq != prev->seq + 1) {
      ++scan.without_successor;
    } else {
      prev_step->tau_applied = cur.tau_applied;
      prev_step->tau_commanded = commanded;
      if (!commanded) ++scan.without_command;
      if (!commanded || *commanded != cur.tau_applied) ++scan.torque_not_commanded;
      ++scan.counted;
      if (each) each(*prev_step);
      if (cur_step)
        scan.final_state = cur_step;
      else
        scan.final_state = prev_step;
    }
    prev = cur;
    prev_step = std::move(cur_step);
  };
  while (s.step()) {
    Row cur = read(s.get());
    ++scan.states;
    if (!prev) {
      prev = cur;
      prev_step = reference_at(cur);
      continue;
    }
    handle(cur);
  }
  if (prev_step)
    ++scan.without_successor;  // the last state: its step's torque is not recorded
  else if (prev)
    ++scan.outside_track;
  return scan;
}

void Record::for_each_mirror_state(const std::function<void(const MirrorStateRow&)>& each) const {
  if (!db_->has_table("MirrorState")) return;
  Statement s = db_->prepare(
      "SELECT seq, t_ns, omega_rad_s, current_a, voltage_applied FROM MirrorState WHERE mount_id = ? ORDER BY rowid");
  bind_text(s, 1, mount_id_);
  while (s.step()) {
    auto* p = s.get();
    each({static_cast<std::uint64_t>(integer(p, 0)), integer(p, 1), real(p, 2), real(p, 3), real(p, 4)});
  }
}

// ---- metrics -------------------------------------------------------------------------------------

RecordAnalysis analyse(const Record& record, const std::function<void(const RecordedStep&)>& each) {
  TrackingMetrics metrics(record.scenario().metrics);
  std::optional<TimeNs> first_ns, last_ns;
  RecordAnalysis a;
  a.scan = record.for_each_step([&](const RecordedStep& s) {
    metrics.add(s.t_s, s.reference.q, s.tube, s.tau_applied);  // as ClosedLoop::step: the optics
    if (!first_ns) first_ns = s.t_ns;
    last_ns = s.t_ns;
    if (each) each(s);
  });
  RunResult& r = a.result;
  r.controller = record.meta().value("controller", std::string());
  if (r.controller.empty() && first_ns) r.controller = record.law_at(*first_ns);
  r.wall_time_s = record.meta().value("wall_time_s", 0.0);
  r.steps = a.scan.counted;
  r.axes = metrics.result();
  r.on_sky = metrics.on_sky();
  r.has_disturbance = !record.scenario().plant.disturbances.empty();
  if (a.scan.final_state) {
    r.final_state = a.scan.final_state->measured;
    r.final_error = a.scan.final_state->reference.q - r.final_state.q;
  }
  for (const auto& sw : record.switches())
    if (first_ns && sw.t_ns > *first_ns && sw.t_ns <= *last_ns) ++r.switches;
  r.mirror = mirror_metrics(record);
  return a;
}

std::optional<MirrorMetrics> mirror_metrics(const Record& record) {
  MirrorMetrics m;
  bool any = false, out = true;
  std::optional<double> in_since;
  double sum_ppm2 = 0, sum_um2 = 0;
  long n = 0;
  for (const auto& st : record.mirror_statuses()) {
    if (!(st.focal_length_target_m > 0 && st.depth_of_focus_um > 0)) continue;
    any = true;
    m.depth_of_focus_um = st.depth_of_focus_um;
    // As MirrorLoop: outside the depth of focus (or flat), spin-up and the steady part start later.
    out = !(st.focal_length_m > 0 && std::abs(st.focal_error_um) <= st.depth_of_focus_um);
    if (out) {
      in_since.reset();
      sum_ppm2 = sum_um2 = m.focal_error_max_um = 0;
      n = 0;
      continue;
    }
    if (!in_since) in_since = record.track_time(st.t_ns);
    // eq. 82: w = sqrt(g / 2f), so the fluid's relative rate error is sqrt(f_target / f) - 1.
    const double ppm = (std::sqrt(st.focal_length_target_m / st.focal_length_m) - 1.0) * 1e6;
    sum_ppm2 += ppm * ppm;
    sum_um2 += st.focal_error_um * st.focal_error_um;
    m.focal_error_max_um = std::max(m.focal_error_max_um, std::abs(st.focal_error_um));
    ++n;
  }
  if (!any) return std::nullopt;
  if (!out) m.spinup_time_s = std::max(0.0, *in_since);
  if (n > 0) {
    m.speed_rms_ppm = std::sqrt(sum_ppm2 / static_cast<double>(n));
    m.focal_error_rms_um = std::sqrt(sum_um2 / static_cast<double>(n));
  }
  record.for_each_mirror_state([&](const MirrorStateRow& r) {
    m.max_abs_voltage_v = std::max(m.max_abs_voltage_v, std::abs(r.voltage_applied));
  });
  return m;
}

Json metrics_json(const Record& record, const RunResult& result) {
  Json j = summary_json(record.scenario(), {result})["controllers"][result.controller];
  if (!record.meta().contains("wall_time_s")) {
    j["wall_time_s"] = nullptr;
    j["steps_per_s"] = nullptr;
  }
  return j;
}

}  // namespace lmt::sim
