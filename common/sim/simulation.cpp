#include "sim/simulation.hpp"

#include <spdlog/spdlog.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <mutex>
#include <numbers>
#include <sstream>
#include <thread>

namespace lmt::sim {
namespace {

constexpr double kDeg = 180.0 / std::numbers::pi;

control::Reference to_control(const astro::ReferencePoint& p) { return {p.q, p.qd, p.qdd}; }

control::ControllersConfig with_initial(control::ControllersConfig c, std::string_view controller) {
  c.initial = std::string(controller);
  return c;
}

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

ClosedLoop::ClosedLoop(const Scenario& scenario, const Environment& env, const astro::ReferenceTrajectory& reference,
                       std::string_view controller)
    : reference_(reference),
      controller_model_(env.telescope.params),
      bank_(controller_model_, with_initial(controllers_for(scenario, env), controller), env.telescope.limits.u_max),
      plant_(env.telescope.params, scenario.plant, scenario.x0),
      metrics_(scenario.metrics),
      h_(scenario.step_s) {
  if (scenario.mirror_focal_length_m) mirror_.emplace(env.mirror, *scenario.mirror_focal_length_m);
  if (scenario.limits) limits_.emplace(env.telescope.limits);
}

const Eigen::Vector2d& ClosedLoop::step() {
  const double t = plant_.t();
  measured_ = plant_.measure();
  r_ = to_control(reference_.at(t));
  u_ = bank_.update(t, measured_, r_);
  if (limits_ && !limit_trip_) {
    if (auto why = limits_->violation(measured_)) limit_trip_ = {t, *why};
  }
  if (limit_trip_) u_.setZero();
  metrics_.add(t, r_.q, plant_.true_state().q, u_);
  if (limit_trip_) plant_.step_braked();
  else plant_.step(u_);  // zero-order hold over [t, t + h]
  if (mirror_) mirror_->step(t, h_);
  return u_;
}

RunResult run_closed_loop(const Scenario& scenario, const Environment& env, const astro::ReferenceTrajectory& reference,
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
  res.has_disturbance = !scenario.plant.disturbances.empty();
  res.final_state = loop.plant().true_state();
  const Eigen::Vector2d r_end = reference.at(loop.t()).q;
  res.final_error = r_end - res.final_state.q;
  res.switches = loop.bank().switches();
  if (loop.mirror()) res.mirror = loop.mirror()->result();
  res.limit_trip = loop.limit_trip();
  return res;
}

std::vector<RunResult> run_all(const Scenario& scenario, const Environment& env,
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

Json summary_json(const Scenario& scenario, const std::vector<RunResult>& results) {
  Json j;
  j["scenario"] = scenario.name;
  j["start_utc"] = format_utc_iso8601(scenario.start, 3);
  j["target"] = scenario.target.to_json();
  j["steps"] = scenario.steps();
  j["step_s"] = scenario.step_s;
  j["steady_from_s"] = scenario.metrics.steady_from_s;
  Json ctrls = Json::object();
  for (const auto& r : results) {
    Json c;
    c["wall_time_s"] = r.wall_time_s;
    c["steps_per_s"] = static_cast<double>(r.steps) / r.wall_time_s;
    c["axes"] = {{"q1", to_json(r.axes[0])}, {"q2", to_json(r.axes[1])}};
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
    c["soft_limit"] = r.limit_trip ? Json{{"t_s", r.limit_trip->first}, {"reason", r.limit_trip->second}} : Json(nullptr);
    ctrls[r.controller] = c;
  }
  j["controllers"] = ctrls;
  return j;
}

std::string format_table(const Scenario& scenario, const std::vector<RunResult>& results) {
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
  line("wall time (s)", [&](const RunResult& r) { return num(r.wall_time_s, "%.3f"); });
  line("steps per second", [&](const RunResult& r) { return num(static_cast<double>(r.steps) / r.wall_time_s, "%.3e"); });
  return o.str();
}

}  // namespace lmt::sim
