#include "sim/simulation.hpp"

#include <spdlog/spdlog.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <memory>
#include <mutex>
#include <numbers>
#include <sstream>
#include <limits>
#include <thread>

#include "service/operator_args.hpp"
#include "util/log.hpp"

namespace lmt::sim {
namespace {

constexpr double kDeg = 180.0 / std::numbers::pi;


class CsvWriter {
 public:
  CsvWriter(const std::filesystem::path& path, TimeNs start) : start_(start) {
    file_ = std::fopen(path.c_str(), "w");
    if (file_ == nullptr) throw ConfigError("cannot write CSV '" + path.string() + "'");
    std::setvbuf(file_, nullptr, _IOFBF, 1 << 20);
    std::fputs("t_s,utc,ref_az_deg,ref_alt_deg,q1_deg,q2_deg,err_q1_deg,err_q2_deg,tau1_nm,tau2_nm\n", file_);
  }
  ~CsvWriter() {
    if (file_ != nullptr) std::fclose(file_);
  }
  CsvWriter(const CsvWriter&) = delete;
  CsvWriter& operator=(const CsvWriter&) = delete;

  void row(double t, const Eigen::Vector2d& ref, const Eigen::Vector2d& q, const Eigen::Vector2d& u) {
    const std::string utc = format_utc_iso8601(start_ + seconds_to_ns(t), 3);
    double az = std::fmod(ref[0] * kDeg, 360.0);
    if (az < 0) az += 360.0;
    std::fprintf(file_, "%.3f,%s,%.9f,%.9f,%.9f,%.9f,%.6e,%.6e,%.6e,%.6e\n", t, utc.c_str(), az, ref[1] * kDeg,
                 q[0] * kDeg, q[1] * kDeg, (ref[0] - q[0]) * kDeg, (ref[1] - q[1]) * kDeg, u[0], u[1]);  // unwrapped
  }

  void close() {
    if (file_ != nullptr && std::fclose(file_) != 0) {
      file_ = nullptr;
      throw ConfigError("error writing CSV (disk full?)");
    }
    file_ = nullptr;
  }

 private:
  std::FILE* file_ = nullptr;
  TimeNs start_;
};

}  // namespace

const std::map<std::string, std::array<std::array<double, 2>, 2>>& paper_table2() {
  static const std::map<std::string, std::array<std::array<double, 2>, 2>> t{
      {"tida-pbc", {{{0.0083, 2.2150}, {0.0025, 2.6890}}}},
      {"idc", {{{0.0055, 2.1140}, {0.0004, 2.1140}}}},
      {"nbc-stsm", {{{0.0108, 2.3030}, {0.0312, 2.2430}}}}};
  return t;
}

MirrorLoop::MirrorLoop(const mirror::MirrorConfig& config, double focal_length_m)
    : drive_(config.params),
      law_(config.params, config.control),
      w_target_(mirror::rate_for_focal_length(focal_length_m, config.params.g_m_s2)),
      f_target_(focal_length_m),
      dof_(config.params.depth_of_focus_m(focal_length_m)) {
  law_.set_target_focal_length(focal_length_m);  // ConfigError when the drive cannot reach it
}

void MirrorLoop::step(double t, double h) {
  measured_ = drive_.measure();
  const double V = law_.update(t, measured_);
  drive_.step(V, h);
  max_v_ = std::max(max_v_, std::abs(drive_.applied_voltage()));
  // Figures of the fluid (what sets the focus, eq. 82) after the step.
  const double w_f = drive_.state().w_f;
  const double err = mirror::focal_error_exact(w_f, w_target_, drive_.params().g_m_s2);
  h_ = h;
  const bool out = !(std::abs(err) <= dof_);
  out_at_end_ = out;
  if (out) {  // outside the depth of focus: spin-up (and the steady part) start after it
    last_out_t_ = t + h;
    sum_ppm2_ = sum_um2_ = max_um_ = 0;
    n_ = 0;
    return;
  }
  const double ppm = (w_f - w_target_) / w_target_ * 1e6;
  sum_ppm2_ += ppm * ppm;
  sum_um2_ += err * err * 1e12;
  max_um_ = std::max(max_um_, std::abs(err) * 1e6);
  ++n_;
}

MirrorMetrics MirrorLoop::result() const {
  MirrorMetrics m;
  if (!out_at_end_) m.spinup_time_s = last_out_t_ < 0 ? 0.0 : last_out_t_;
  if (n_ > 0) {
    m.speed_rms_ppm = std::sqrt(sum_ppm2_ / static_cast<double>(n_));
    m.focal_error_rms_um = std::sqrt(sum_um2_ / static_cast<double>(n_));
  }
  m.focal_error_max_um = max_um_;
  m.depth_of_focus_um = dof_ * 1e6;
  m.max_abs_voltage_v = max_v_;
  return m;
}


void ClosedLoop::Log::event(TimeNs, supervisor::Severity severity, const std::string& code, const std::string& text) {
  events.push_back({t_s, "lmt-axis-controller", severity, code, text});
}

void ClosedLoop::Log::plant_event(const std::optional<plant::InterlockEvent>& e) {
  if (e) events.push_back({t_s, "lmt-plant", static_cast<supervisor::Severity>(e->level), e->code, e->text});
}

ClosedLoop::ClosedLoop(const config::Scenario& scenario, const config::Environment& env, const astro::ReferenceTrajectory& reference,
                       std::string_view controller)
    : scenario_(scenario),
      env_(env),
      desk_([this](const supervisor::Ack& a) {
        std::string name;
        for (const auto& c : scenario_.commands)
          if (c.id == a.command_id) name = c.name;
        log_.acks.push_back({log_.t_s, a.command_id, name, a.state, a.reason, a.expected_duration_s});
      },
            clock_),
      controller_model_(env.telescope.params),
      supervisor_(
          [&] {
            supervisor::SupervisorConfig c = config::supervisor_config(env, &scenario);
            c.controllers.initial = std::string(controller);
            return c;
          }(),
          controller_model_, desk_, log_),
      plant_(env.telescope.params, scenario.plant, config::initial_state(scenario, reference)),
      interlock_(false),
      metrics_(scenario.metrics),
      h_(scenario.step_s) {
  log_.track_acks = &track_acks_;
  if (scenario.mirror_focal_length_m) mirror_.emplace(env.mirror, *scenario.mirror_focal_length_m);
  config::arm_interlock(interlock_, env, scenario.limits, scenario.step_s);
  interlock_.set_controller("lmt-axis-controller");
  if (!scenario.direct_track()) {
    tracking::PlaceModel places{env.site, scenario.ephemeris};
    if (scenario.refraction) places.site.refraction = *scenario.refraction;
    tracks_.emplace(places, env.telescope.limits);
    desk_.own_long("track", [this](const std::string& id, const Json& a) { return do_track(id, a); });
  } else {
    // The paper's experiment: the scenario's whole track, as lmt-ephemeris streams it.
    const auto& v = reference.samples();
    for (std::size_t k = 0; k < v.size(); ++k) {
      supervisor::TrackSample t;
      t.track_id = static_cast<std::uint64_t>(scenario.start);
      t.seq = k;
      t.t_ns = scenario.start + seconds_to_ns(static_cast<double>(k) * supervisor::Track::kPeriod_s);
      t.q = v[k].q + flexure(v[k].q);
      t.qd = v[k].qd;
      t.qdd = v[k].qdd;
      t.target = "scenario";
      t.last = k + 1 == v.size();
      supervisor_.reference(t);
    }
  }
}


Eigen::Vector2d ClosedLoop::flexure(const Eigen::Vector2d& q) const { return config::static_flexure(plant_, q); }

Eigen::Vector2d ClosedLoop::sky(const Eigen::Vector2d& q_encoder) const {
  if (!plant_.structure_stiffness().any()) return q_encoder;
  Eigen::Vector2d q = q_encoder;  // q + flexure(q) = q_encoder by fixed point (|d flexure / dq| < 0.01)
  for (int i = 0; i < 6; ++i) q = q_encoder - flexure(q);
  return q;
}

/// The timeline's commands due at this step (t_s <= k h), as lmt-axis-controller feeds them.
void ClosedLoop::feed_timeline() {
  const auto& cmds = scenario_.commands;
  while (next_command_ < cmds.size() && cmds[next_command_].t_s <= plant_.t()) {
    const auto& c = cmds[next_command_++];
    clock_.set_sim_time(scenario_.start + seconds_to_ns(plant_.t()));
    // The plant hears the operator itself (its estop and re-arm), as lmt-plant does.
    std::string why;
    const std::string args = c.args.dump();
    log_.plant_event(interlock_.operator_command(
        config::drive_action(c.name, args, env_, why), config::operator_label(c.name, c.id, supervisor::CommandDesk::kTimeline)));
    desk_.handle(c.id, supervisor::CommandDesk::kTimeline, c.name, args, supervisor::CommandDesk::kTimeline);
  }
}

/// The timeline's "track", as lmt-ephemeris answers it: validated against the sky and the
/// mount's status, then streamed kHorizon_s ahead. In progress until the mount is on target
/// (TrackAcks, from the supervisor's status); its duration is the join's, unknown until planned.
double ClosedLoop::do_track(const std::string& id, const Json& args) {
  const supervisor::Status& st = supervisor_.status();
  tracks_->set_status({st.t_ns, st.q[0], st.parked, st.estop});
  track_acks_.started(id, tracks_->track(service::parse_track(args, env_.catalogue, measured_.t_ns), measured_.t_ns));
  return 0;
}

void ClosedLoop::feed_track_samples() {
  bool more = false;
  for (const tracking::Sample& s :
       tracks_->due(measured_.t_ns + seconds_to_ns(kHorizon_s), std::numeric_limits<std::size_t>::max(), more))
    supervisor_.reference({s.track_id, s.seq, s.t_ns, s.q, s.qd, s.qdd, s.target, s.last});
}

const Eigen::Vector2d& ClosedLoop::step() {
  const double t = plant_.t();
  log_.t_s = t;
  measured_.t_ns = scenario_.start + seconds_to_ns(t);
  measured_.seq = static_cast<std::uint64_t>(plant_.steps());
  measured_.x = plant_.measure();
  tube_ = plant_.true_state().q;
  measured_.fault = interlock_.fault().latched();
  measured_.fault_code = interlock_.fault().code;
  measured_.fault_reason = interlock_.fault().reason;
  measured_.operator_needed = interlock_.fault().operator_needed;
  measured_.commands_received = measured_.seq;
  measured_.braked = interlock_.braked();
  interlock_.set_time(t);
  const std::size_t n_events = log_.events.size();
  if (stall_steps_ > 0) {  // the controller stalled: no answer; the plant's watchdog
    --stall_steps_;
    if (!interlock_.braked() && static_cast<double>(++stalled_steps_) * h_ >= kWatchdog_s - 1e-12)
      log_.plant_event(interlock_.watchdog("no valid AxisCommand for 50 ms (controller stalled)"));
  } else {
    stalled_steps_ = 0;
    feed_timeline();
    if (tracks_) feed_track_samples();
    const auto answer = supervisor_.step(measured_, true);
    if (answer.outcome == supervisor::AxisSupervisor::Outcome::answered) {
      const auto& d = answer.drive;
      log_.plant_event(interlock_.apply({d.tau, d.enable, d.clear_fault, d.estop}));
    }
  }
  if (!limit_trip_)
    for (std::size_t i = n_events; i < log_.events.size(); ++i)
      if (log_.events[i].code == "soft_limit" && log_.events[i].severity == supervisor::Severity::error)
        limit_trip_ = {t, log_.events[i].text};
  u_ = interlock_.torque();
  metrics_.add(t, sky(supervisor_.last_reference().q), plant_.true_state().q, u_);
  if (interlock_.braked()) {
    plant_.step_braked();
  } else {
    plant_.step(u_);  // zero-order hold over [t, t + h]
    const model::AxisState& x = plant_.true_state();
    log_.plant_event(interlock_.check_end_stops(x.q, x.qd));
    log_.plant_event(interlock_.check_envelope(x.qd));
  }
  if (mirror_) mirror_->step(t, h_);
  return u_;
}

RunResult run_closed_loop(const config::Scenario& scenario, const config::Environment& env, const astro::ReferenceTrajectory& reference,
                          std::string_view controller, const RunOptions& options) {
  ClosedLoop loop(scenario, env, reference, controller);
  std::unique_ptr<CsvWriter> csv;
  if (!options.csv_path.empty()) csv = std::make_unique<CsvWriter>(options.csv_path, scenario.start);

  const long n = scenario.steps();
  const long progress_every = std::max(1L, n / 10);
  std::size_t next_switch = 0;
  const auto t_wall0 = std::chrono::steady_clock::now();
  for (long k = 0; k < n; ++k) {
    const double t = loop.t();
    while (next_switch < options.switches.size() && options.switches[next_switch].t_s <= t)
      loop.bank().request_switch(options.switches[next_switch++].controller);
    const model::Vec2 q = loop.plant().true_state().q;
    const Eigen::Vector2d& u = loop.step();
    if (csv && k % options.csv_every == 0) csv->row(t, loop.last_reference().q, q, u);
    if (options.observer) options.observer->step(k, t, loop.last_measured(), loop.last_reference(), u, loop);
    if (options.progress && k > 0 && k % progress_every == 0) options.progress(controller, static_cast<double>(k) / n);
  }
  if (csv) csv->close();
  if (options.observer) {
    // The state after the last step as the encoders report it (lmt-plant publishes it too). The
    // loop's plant is const here; a copy draws the encoder noise the real one would have drawn next.
    plant::MountPlant final_plant = loop.plant();
    options.observer->end(n, loop.t(), final_plant.measure(), loop);
  }
  RunResult res;
  res.wall_time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_wall0).count();
  res.controller = std::string(controller);
  res.steps = n;
  res.axes = loop.metrics().result();
  res.on_sky = loop.metrics().on_sky();
  res.has_disturbance = !scenario.plant.disturbances.empty();
  res.final_state = loop.plant().true_state();
  // The scenario's track at the end; with a timeline, the reference the supervisor followed last.
  const Eigen::Vector2d r_end = scenario.direct_track() ? reference.at(loop.t()).q : loop.last_reference().q;
  res.final_error = r_end - res.final_state.q;
  res.switches = loop.bank().switches();
  if (loop.mirror()) res.mirror = loop.mirror()->result();
  res.limit_trip = loop.limit_trip();
  res.acks = loop.acks();
  res.events = loop.events();
  return res;
}

std::vector<RunResult> run_all(const config::Scenario& scenario, const config::Environment& env,
                               const astro::ReferenceTrajectory& reference, const std::vector<std::string>& controllers,
                               const RunOptions& options, const std::filesystem::path& out_dir, unsigned threads) {
  std::vector<RunResult> results(controllers.size());
  std::vector<std::string> errors(controllers.size());
  std::atomic<std::size_t> next{0};
  auto worker = [&] {
    for (std::size_t i = next++; i < controllers.size(); i = next++) {
      RunOptions o = options;
      if (!out_dir.empty() && options.csv_every > 0) o.csv_path = out_dir / (controllers[i] + ".csv");
      try {
        results[i] = run_closed_loop(scenario, env, reference, controllers[i], o);
      } catch (const std::exception& e) {
        errors[i] = e.what();
      }
    }
  };
  std::vector<std::thread> pool;
  const unsigned n = std::max(1u, std::min<unsigned>(threads, static_cast<unsigned>(controllers.size())));
  for (unsigned i = 0; i < n; ++i) pool.emplace_back(worker);
  for (auto& t : pool) t.join();
  for (std::size_t i = 0; i < controllers.size(); ++i)
    if (!errors[i].empty()) throw std::runtime_error(controllers[i] + ": " + errors[i]);
  return results;
}

Json summary_json(const config::Scenario& scenario, const std::vector<RunResult>& results) {
  Json j;
  j["scenario"] = scenario.name;
  j["start_utc"] = format_utc_iso8601(scenario.start, 3);
  j["target"] = scenario.direct_track() ? scenario.target.to_json() : Json(nullptr);
  j["steps"] = scenario.steps();
  j["step_s"] = scenario.step_s;
  j["steady_from_s"] = scenario.metrics.steady_from_s;
  Json ctrls = Json::object();
  for (const auto& r : results) {
    Json c;
    c["wall_time_s"] = r.wall_time_s;
    c["steps_per_s"] = static_cast<double>(r.steps) / r.wall_time_s;
    c["axes"] = {{"q1", to_json(r.axes[0])}, {"q2", to_json(r.axes[1])}};
    c["rms_on_sky_arcsec"] = r.on_sky.rms_arcsec;
    c["max_on_sky_arcsec"] = r.on_sky.max_arcsec;
    c["final_error_arcsec"] = {r.final_error[0] * kDeg * 3600.0, r.final_error[1] * kDeg * 3600.0};
    if (r.has_disturbance) {
      Json d;
      for (int i = 0; i < 2; ++i) {
        const auto& a = r.axes[static_cast<std::size_t>(i)];
        d[i == 0 ? "q1" : "q2"] = {
            {"max_deviation_deg", a.max_deviation_deg},
            {"recovery_time_s", a.recovery_time_s ? Json(*a.recovery_time_s) : Json(nullptr)},
            {"settled_under_disturbance_s",
             a.settled_under_disturbance_s ? Json(*a.settled_under_disturbance_s) : Json(nullptr)}};
      }
      d["recovery_band_arcsec"] = scenario.metrics.recovery_band_arcsec;
      c["disturbance"] = d;
    } else {
      c["disturbance"] = nullptr;
    }
    if (r.mirror) {
      const auto& m = *r.mirror;
      c["mirror"] = {{"spinup_time_s", m.spinup_time_s ? Json(*m.spinup_time_s) : Json(nullptr)},
                     {"speed_rms_ppm", m.speed_rms_ppm},
                     {"focal_error_rms_um", m.focal_error_rms_um},
                     {"focal_error_max_um", m.focal_error_max_um},
                     {"depth_of_focus_um", m.depth_of_focus_um},
                     {"max_abs_voltage_v", m.max_abs_voltage_v}};
    } else {
      c["mirror"] = nullptr;
    }
    c["final_q_deg"] = {r.final_state.q[0] * kDeg, r.final_state.q[1] * kDeg};
    c["final_qd_deg_s"] = {r.final_state.qd[0] * kDeg, r.final_state.qd[1] * kDeg};
    if (!scenario.direct_track()) {
      // Per command: its final acknowledgement (COMPLETE, REJECTED, FAILED) and reason.
      Json acks = Json::array();
      for (const auto& cmd : scenario.commands) {
        Json a{{"id", cmd.id}, {"name", cmd.name}, {"t_s", cmd.t_s}, {"state", nullptr}, {"reason", ""}};
        for (const auto& k : r.acks)
          if (k.command_id == cmd.id) {
            a["state"] = supervisor::ack_state_name(k.state);
            a["reason"] = k.reason;
          }
        acks.push_back(a);
      }
      c["acks"] = acks;
    }
    Json events = Json::array();
    for (const auto& e : r.events)
      events.push_back({{"t_s", e.t_s},
                        {"source", e.source},
                        {"severity", e.severity == supervisor::Severity::info      ? "INFO"
                                     : e.severity == supervisor::Severity::warning ? "WARNING"
                                                                                   : "ERROR"},
                        {"code", e.code},
                        {"text", e.text}});
    c["events"] = events;
    c["soft_limit"] = r.limit_trip ? Json{{"t_s", r.limit_trip->first}, {"reason", r.limit_trip->second}} : Json(nullptr);
    ctrls[r.controller] = c;
  }
  j["controllers"] = ctrls;
  return j;
}

namespace {

/// A timeline's run: each command's final acknowledgement per law, the Events, the final state.
std::string format_timeline(const config::Scenario& scenario, const std::vector<RunResult>& results) {
  std::ostringstream o;
  o << fmt::format("{}: {} steps of {:.4g} s, {} operator commands\n", scenario.name, scenario.steps(), scenario.step_s,
                   scenario.commands.size());
  o << fmt::format("{:>8} {:<12}", "t (s)", "command");
  for (const auto& r : results) o << fmt::format(" {:>12}", r.controller);
  o << "\n";
  for (const auto& c : scenario.commands) {
    o << fmt::format("{:>8.3f} {:<12}", c.t_s, c.name);
    for (const auto& r : results) {
      std::string state = "-";
      for (const auto& a : r.acks)
        if (a.command_id == c.id) state = supervisor::ack_state_name(a.state);
      o << fmt::format(" {:>12}", state);
    }
    o << "\n";
  }
  for (const auto& r : results)
    o << fmt::format("{}: {} Events; final q = ({:.6f}, {:.6f}) deg; wall time {:.3f} s\n", r.controller,
                     r.events.size(), r.final_state.q[0] * kDeg, r.final_state.q[1] * kDeg, r.wall_time_s);
  return o.str();
}

}  // namespace

std::string format_table(const config::Scenario& scenario, const std::vector<RunResult>& results) {
  if (!scenario.direct_track()) return format_timeline(scenario, results);
  std::ostringstream o;
  char buf[256];
  std::snprintf(buf, sizeof buf, "%s: %ld steps of %.4g s, steady part t >= max(settling, %.0f s)\n",
                scenario.name.c_str(), scenario.steps(), scenario.step_s, scenario.metrics.steady_from_s);
  o << buf;
  std::snprintf(buf, sizeof buf, "%-30s", "");
  o << buf;
  for (const auto& r : results) {
    std::snprintf(buf, sizeof buf, "%16s", r.controller.c_str());
    o << buf;
  }
  o << "\n";
  auto line = [&](const char* label, auto value) {
    std::snprintf(buf, sizeof buf, "%-30s", label);
    o << buf;
    for (const auto& r : results) {
      std::snprintf(buf, sizeof buf, "%16s", value(r).c_str());
      o << buf;
    }
    o << "\n";
  };
  auto num = [](double v, const char* f) {
    char b[64];
    std::snprintf(b, sizeof b, f, v);
    return std::string(b);
  };
  for (int i = 0; i < 2; ++i) {
    const auto ax = static_cast<std::size_t>(i);
    const std::string q = i == 0 ? "q1" : "q2";
    line((q + " RMS error (deg)").c_str(), [&](const RunResult& r) { return num(r.axes[ax].rms_error_deg, "%.3e"); });
    line((q + " RMS error (arcsec)").c_str(),
         [&](const RunResult& r) { return num(r.axes[ax].rms_error_deg * 3600.0, "%.3e"); });
    line((q + "   paper Table 2 (deg)").c_str(), [&](const RunResult& r) {
      auto it = paper_table2().find(r.controller);
      return it == paper_table2().end() ? std::string("-") : num(it->second[ax][0], "%.4f");
    });
    line((q + " settling time 1% (s)").c_str(), [&](const RunResult& r) {
      return r.axes[ax].settling_time_s ? num(*r.axes[ax].settling_time_s, "%.4f") : std::string("not settled");
    });
    line((q + "   paper Table 2 (s)").c_str(), [&](const RunResult& r) {
      auto it = paper_table2().find(r.controller);
      return it == paper_table2().end() ? std::string("-") : num(it->second[ax][1], "%.4f");
    });
    line((q + " RMS from settling (deg)").c_str(),
         [&](const RunResult& r) { return num(r.axes[ax].rms_error_deg_from_settling, "%.3e"); });
    line((q + " max |error| steady (as)").c_str(),
         [&](const RunResult& r) { return num(r.axes[ax].max_abs_error_deg_steady * 3600.0, "%.3e"); });
    line((q + " max |torque| (N m)").c_str(),
         [&](const RunResult& r) { return num(r.axes[ax].max_abs_torque_nm, "%.3f"); });
    if (!results.empty() && results.front().has_disturbance) {
      line((q + " max deviation (deg)").c_str(),
           [&](const RunResult& r) { return num(r.axes[ax].max_deviation_deg, "%.4f"); });
      line((q + " recovery after end (s)").c_str(), [&](const RunResult& r) {
        return r.axes[ax].recovery_time_s ? num(*r.axes[ax].recovery_time_s, "%.3f") : std::string("not recovered");
      });
      line((q + " settled under dist. (s)").c_str(), [&](const RunResult& r) {
        return r.axes[ax].settled_under_disturbance_s ? num(*r.axes[ax].settled_under_disturbance_s, "%.3f")
                                                      : std::string("no");
      });
    }
  }
  if (!results.empty() && results.front().mirror) {
    line("mirror spin-up, in focus (s)", [&](const RunResult& r) {
      return r.mirror->spinup_time_s ? num(*r.mirror->spinup_time_s, "%.2f") : std::string("never");
    });
    line("mirror rate RMS (ppm)", [&](const RunResult& r) { return num(r.mirror->speed_rms_ppm, "%.3f"); });
    line("mirror focal error RMS (um)", [&](const RunResult& r) { return num(r.mirror->focal_error_rms_um, "%.3f"); });
    line("mirror depth of focus (+-um)", [&](const RunResult& r) { return num(r.mirror->depth_of_focus_um, "%.2f"); });
  }
  line("on-sky RMS, optics (as)", [&](const RunResult& r) { return num(r.on_sky.rms_arcsec, "%.3e"); });
  line("on-sky max, optics (as)", [&](const RunResult& r) { return num(r.on_sky.max_arcsec, "%.3e"); });
  line("wall time (s)", [&](const RunResult& r) { return num(r.wall_time_s, "%.3f"); });
  line("steps per second", [&](const RunResult& r) { return num(static_cast<double>(r.steps) / r.wall_time_s, "%.3e"); });
  return o.str();
}

}  // namespace lmt::sim
