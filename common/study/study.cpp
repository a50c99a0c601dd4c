#include "study/study.hpp"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <mutex>
#include <numbers>
#include <random>
#include <sstream>
#include <thread>

#include "control/design.hpp"

namespace lmt::study {
namespace {

constexpr double kArcsecPerRad = 180.0 / std::numbers::pi * 3600.0;
constexpr double kRad = std::numbers::pi / 180.0;

std::uint64_t fnv1a(const std::string& s) {
  std::uint64_t h = 1469598103934665603ull;
  for (const unsigned char c : s) h = (h ^ c) * 1099511628211ull;
  return h;
}

// splitmix64: decorrelates consecutive seeds.
std::uint64_t mix(std::uint64_t x) {
  x += 0x9e3779b97f4a7c15ull;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ull;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebull;
  return x ^ (x >> 31);
}

Json array2(const std::array<double, 2>& a) {
  auto v = [](double x) { return std::isfinite(x) ? Json(x) : Json(nullptr); };
  return Json::array({v(a[0]), v(a[1])});
}

// Sees every step of a run: the error of the true state and the commanded torque on the steady part.
class Collector final : public sim::StepObserver {
 public:
  Collector(double steady_from_s, const Eigen::Vector2d& q0) : steady_from_(steady_from_s), q_(q0) {}
  void step(long, double t, const model::AxisState&, const control::Reference& r, const Eigen::Vector2d& u,
            const sim::ClosedLoop& loop) override {
    if (t >= steady_from_) {  // q_ is the true position at t (saved after the previous step)
      for (std::size_t i = 0; i < 2; ++i) {
        const double e = std::abs(loop.sky(r.q)[static_cast<int>(i)] - q_[static_cast<int>(i)]) * kArcsecPerRad;
        err_[i].push_back(std::isfinite(e) ? e : INFINITY);
        sum_u2_[i] += u[static_cast<int>(i)] * u[static_cast<int>(i)];
      }
    }
    q_ = loop.plant().true_state().q;
  }
  void end(long, double, const model::AxisState&, const sim::ClosedLoop&) override {}

  RunMetrics result() {
    RunMetrics m;
    for (std::size_t i = 0; i < 2; ++i) {
      auto& e = err_[i];
      if (e.empty()) continue;
      double s2 = 0, mx = 0;
      for (const double x : e) {
        s2 += x * x;
        mx = std::max(mx, x);
      }
      const auto n = static_cast<double>(e.size());
      m.rms_arcsec[i] = std::sqrt(s2 / n);
      m.max_arcsec[i] = mx;
      m.torque_rms_nm[i] = std::sqrt(sum_u2_[i] / n);
      const auto k = static_cast<std::size_t>(std::ceil(0.99 * n)) - 1;
      std::nth_element(e.begin(), e.begin() + static_cast<long>(k), e.end());
      m.p99_arcsec[i] = e[k];
      if (!std::isfinite(mx) || !std::isfinite(m.torque_rms_nm[i])) m.finite = false;
    }
    return m;
  }

 private:
  double steady_from_;
  Eigen::Vector2d q_;
  std::array<std::vector<double>, 2> err_;
  std::array<double, 2> sum_u2_{};
};

Condition condition_from_json(const Json& j, const std::string& context) {
  ObjectReader r(j, context);
  Condition c;
  c.name = r.string("name");
  if (c.name.empty() || c.name.find_first_of(" \t\n/\\\"") != std::string::npos)
    throw ConfigError(r.field("name") + ": must be a non-empty word without spaces, slashes or quotes");
  c.why = r.string("_why");
  if (r.has("plant")) {
    c.plant = r.object("plant");
    // Validated here, named; a null removes a part of the scenario's plant (JSON merge patch),
    // so what is checked is the patch with its nulls merged away.
    Json patched = Json::object();
    patched.merge_patch(c.plant);
    (void)plant::PlantConfig::from_json(patched, r.field("plant"));
  }
  c.mismatch = r.number_or("mismatch", Range{0.0, 0.5, false, false}, 0.0);
  if (r.has("u_max_nm")) {
    const auto u = r.numbers("u_max_nm", 2, Range::positive());
    c.u_max_nm = Eigen::Vector2d(u[0], u[1]);
  }
  if (r.has("bandwidth_hz")) c.bandwidth_hz = r.number("bandwidth_hz", Range{0.0, 100.0, true, false});
  if (r.has("gains")) c.gains = r.object("gains");
  c.seeds = static_cast<int>(r.integer_or("seeds", 1, 10000, 1));
  if (r.has("limits")) c.limits = r.boolean_or("limits", true);
  r.finish();
  return c;
}

}  // namespace

Study Study::from_json(const Json& j, const std::string& context, const std::filesystem::path& base_dir) {
  ObjectReader r(j, context);
  Study s;
  s.name = r.string("name");
  s.scenario = base_dir / r.string("scenario");
  if (r.has("duration_s")) s.duration_s = r.number("duration_s", Range{0.0, 172800.0, true, false});
  s.steady_from_s = r.number_or("steady_from_s", Range::non_negative(), s.steady_from_s);
  if (s.duration_s && !(s.steady_from_s < *s.duration_s))
    throw ConfigError(r.field("steady_from_s") + ": must be below duration_s");
  s.start_on_track = r.boolean_or("start_on_track", false);
  s.seed = static_cast<std::uint64_t>(r.integer_or("seed", 0, INT64_MAX, 1));
  const Json& laws = r.raw("laws");
  if (!laws.is_array() || laws.empty()) throw ConfigError(r.field("laws") + ": expected a non-empty array of law names");
  for (const auto& l : laws) {
    const auto& names = control::controller_names();
    if (!l.is_string() || std::find(names.begin(), names.end(), l.get<std::string>()) == names.end())
      throw ConfigError(r.field("laws") + ": each must be one of " + control::controller_names_text());
    s.laws.push_back(l.get<std::string>());
  }
  const Json& conds = r.raw("conditions");
  if (!conds.is_array() || conds.empty()) throw ConfigError(r.field("conditions") + ": expected a non-empty array");
  for (std::size_t i = 0; i < conds.size(); ++i) {
    s.conditions.push_back(condition_from_json(conds[i], r.field("conditions") + "[" + std::to_string(i) + "]"));
    for (std::size_t k = 0; k + 1 < s.conditions.size(); ++k)
      if (s.conditions[k].name == s.conditions.back().name)
        throw ConfigError(r.field("conditions") + "[" + std::to_string(i) + "].name: '" + s.conditions.back().name +
                          "' is used twice");
  }
  r.finish();
  return s;
}

Study Study::load(const std::filesystem::path& path) {
  return from_json(load_json_file(path), path.filename().string(), path.parent_path());
}

std::uint64_t run_seed(std::uint64_t study_seed, const std::string& condition, int index) {
  return mix(mix(study_seed) ^ fnv1a(condition) ^ mix(static_cast<std::uint64_t>(index) + 1));
}

RunSetup make_run(const Study& study, const Json& scenario_json, const config::Environment& env, const Condition& c,
                  int index) {
  RunSetup run;
  run.seed = run_seed(study.seed, c.name, index);
  Json j = scenario_json;
  if (study.duration_s) j["duration_s"] = *study.duration_s;
  Json plant = j.contains("plant") ? j["plant"] : Json::object();
  plant.merge_patch(c.plant);
  // The run's seed drives its encoder noise and its gusts (different seeds: independent draws).
  if (plant.contains("encoder")) plant["encoder"]["seed"] = run.seed & 0x7fffffffffffffffull;
  if (plant.contains("wind")) plant["wind"]["seed"] = mix(run.seed) & 0x7fffffffffffffffull;
  j["plant"] = plant;
  const std::string context = study.name + ": condition '" + c.name + "'";
  if (c.limits) j["limits"] = *c.limits;
  run.scenario = config::Scenario::from_json(j, context);
  run.env = env;
  if (c.u_max_nm) run.env.telescope.limits.u_max = *c.u_max_nm;
  if (c.mismatch > 0) {
    // The controllers' model is wrong by 1 + U(-m, m) on each mass, inertia and length; the plant
    // stays the nominal mount (its params_scale undoes the controllers' factors).
    std::mt19937_64 rng(mix(run.seed ^ 0x6d69736d61746368ull));
    std::uniform_real_distribution<double> f(1.0 - c.mismatch, 1.0 + c.mismatch);
    plant::ParamsScale& k = run.controller_scale;
    k.m1 = f(rng), k.m2 = f(rng), k.lcm1 = f(rng), k.lcm2 = f(rng), k.I1 = f(rng), k.I2 = f(rng), k.l1 = f(rng),
    k.B2 = f(rng);
    run.env.telescope.params = k.apply(env.telescope.params);
    plant::ParamsScale& p = run.scenario.plant.params_scale;
    p.m1 /= k.m1, p.m2 /= k.m2, p.lcm1 /= k.lcm1, p.lcm2 /= k.lcm2, p.I1 /= k.I1, p.I2 /= k.I2, p.l1 /= k.l1,
        p.B2 /= k.B2;
  }
  // Gains: controllers.json < the scenario's gain_design < the condition's bandwidth < its gains.
  try {
    run.env.controllers = config::controllers_for(run.scenario, run.env);
  } catch (const ConfigError& e) {
    throw ConfigError(context + ": " + e.what());
  }
  run.scenario.bandwidth_hz.reset();
  if (c.bandwidth_hz) {
    const model::MountModel m(run.env.telescope.params);
    const double alt = run.scenario.design_altitude_deg * kRad;
    try {
      run.env.controllers.gains.merge_patch(
          control::bandwidth_gains(m, Eigen::Vector2d::Constant(*c.bandwidth_hz), alt));
    } catch (const ConfigError& e) {
      throw ConfigError(context + ": " + e.what());
    }
  }
  if (!c.gains.empty()) run.env.controllers.gains.merge_patch(c.gains);
  // Validate the gains now, naming the condition (a bank checks every law's gains).
  try {
    const model::MountModel m(run.env.telescope.params);
    control::ControllerBank bank(m, run.env.controllers, run.env.telescope.limits.u_max);
  } catch (const ConfigError& e) {
    throw ConfigError(context + ": " + e.what());
  }
  return run;
}

RunMetrics run_one(const RunSetup& setup, const astro::ReferenceTrajectory& reference, const std::string& law,
                   double steady_from_s) {
  Collector collector(steady_from_s, config::initial_state(setup.scenario, reference).q);  // where the run starts
  sim::RunOptions o;
  o.observer = &collector;
  const sim::RunResult r = sim::run_closed_loop(setup.scenario, setup.env, reference, law, o);
  RunMetrics m = collector.result();
  m.steps = r.steps;
  m.wall_s = r.wall_time_s;
  if (!r.final_state.q.allFinite()) m.finite = false;
  // The transient is the run's own (ClosedLoop's sim::TrackingMetrics: lmt-sim's summary.json);
  // none of the three depends on the steady part's start.
  for (std::size_t i = 0; i < 2; ++i) {
    m.max_abs_error_deg[i] = r.axes[i].max_abs_error_deg;
    m.overshoot_deg[i] = r.axes[i].overshoot_deg;
    m.settling_time_s[i] = r.axes[i].settling_time_s.value_or(NAN);
  }
  // Braked: the soft limits' brake (the controller's, RunResult::limit_trip) or the first fault
  // the plant's interlock latched (an ERROR Event of lmt-plant: end-stop, speed or acceleration
  // envelope), whichever came first.
  if (r.limit_trip) {
    m.braked_at_s = r.limit_trip->first;
    m.braked_why = r.limit_trip->second;
  }
  for (const auto& e : r.events)
    if (e.source == "lmt-plant" && e.severity == supervisor::Severity::error) {
      if (std::isnan(m.braked_at_s) || e.t_s < m.braked_at_s) {
        m.braked_at_s = e.t_s;
        m.braked_why = e.code + ": " + e.text;
      }
      break;
    }
  return m;
}

StudyResult run_study(const Study& study, const config::Environment& env, unsigned threads,
                      const std::function<void(int, int, const std::string&)>& progress) {
  const Json scenario_json = load_json_file(study.scenario);
  // Every run built (and validated) before any runs.
  struct Job {
    std::size_t law, cond;
    int index;
    RunSetup setup;
    RunMetrics metrics;
  };
  std::vector<Job> jobs;
  for (std::size_t c = 0; c < study.conditions.size(); ++c)
    for (int i = 0; i < study.conditions[c].seeds; ++i) {
      RunSetup s = make_run(study, scenario_json, env, study.conditions[c], i);
      for (std::size_t l = 0; l < study.laws.size(); ++l) jobs.push_back({l, c, i, s, {}});
    }
  // One reference for all: the target's track does not depend on the plant.
  config::Scenario base = jobs.front().setup.scenario;
  const astro::ReferenceTrajectory reference = config::make_reference(base, env);
  if (study.start_on_track) {
    const auto r0 = reference.at(0.0);
    for (auto& j : jobs) j.setup.scenario.x0 = {r0.q, r0.qd};
  }
  StudyResult result;
  result.threads = std::max(1u, std::min<unsigned>(threads, static_cast<unsigned>(jobs.size())));
  std::atomic<std::size_t> next{0};
  std::atomic<int> done{0};
  std::mutex mu;
  std::string error;
  const auto t0 = std::chrono::steady_clock::now();
  auto worker = [&] {
    for (std::size_t k = next++; k < jobs.size(); k = next++) {
      Job& j = jobs[k];
      try {
        j.metrics = run_one(j.setup, reference, study.laws[j.law], study.steady_from_s);
      } catch (const std::exception& e) {
        std::lock_guard lock(mu);
        error = study.laws[j.law] + " / " + study.conditions[j.cond].name + ": " + e.what();
        next = jobs.size();
        return;
      }
      const int n = ++done;
      if (progress) {
        char line[256];
        std::snprintf(line, sizeof line, "%-9s %-16s seed %2d: RMS %.3g / %.3g arcsec%s", study.laws[j.law].c_str(),
                      study.conditions[j.cond].name.c_str(), j.index, j.metrics.rms_arcsec[0], j.metrics.rms_arcsec[1],
                      j.metrics.finite ? "" : " (diverged)");
        std::lock_guard lock(mu);
        progress(n, static_cast<int>(jobs.size()), line);
      }
    }
  };
  std::vector<std::thread> pool;
  for (unsigned i = 0; i < result.threads; ++i) pool.emplace_back(worker);
  for (auto& t : pool) t.join();
  if (!error.empty()) throw std::runtime_error(error);
  result.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  // Aggregate in a fixed order (independent of which thread finished first).
  for (const Job& j : jobs) {
    CellResult& c = result.cells[study.laws[j.law]][study.conditions[j.cond].name];
    const RunMetrics& m = j.metrics;
    for (std::size_t i = 0; i < 2; ++i) {
      c.rms_arcsec[i] += m.rms_arcsec[i] * m.rms_arcsec[i];
      c.torque_rms_nm[i] += m.torque_rms_nm[i] * m.torque_rms_nm[i];
      c.p99_arcsec[i] = std::max(c.p99_arcsec[i], m.p99_arcsec[i]);
      c.max_arcsec[i] = std::max(c.max_arcsec[i], m.max_arcsec[i]);
      if (!m.finite) c.max_arcsec[i] = c.p99_arcsec[i] = INFINITY;
      c.max_abs_error_deg[i] = std::max(c.max_abs_error_deg[i], m.max_abs_error_deg[i]);
      c.overshoot_deg[i] = std::max(c.overshoot_deg[i], m.overshoot_deg[i]);
      // The worst run's settling time; NaN (never settled) wins.
      if (std::isnan(m.settling_time_s[i]) || std::isnan(c.settling_time_s[i]))
        c.settling_time_s[i] = NAN;
      else
        c.settling_time_s[i] = std::max(c.settling_time_s[i], m.settling_time_s[i]);
    }
    if (!std::isnan(m.braked_at_s)) {
      ++c.braked;
      if (std::isnan(c.first_braked_s) || m.braked_at_s < c.first_braked_s) {
        c.first_braked_s = m.braked_at_s;
        c.first_braked_why = m.braked_why;
      }
    }
    ++c.runs;
    if (!m.finite) ++c.diverged;
    result.steps += m.steps;
    result.cpu_s += m.wall_s;
  }
  for (auto& [law, conds] : result.cells)
    for (auto& [name, c] : conds)
      for (std::size_t i = 0; i < 2; ++i) {
        c.rms_arcsec[i] = c.diverged ? INFINITY : std::sqrt(c.rms_arcsec[i] / c.runs);
        c.torque_rms_nm[i] = c.diverged ? INFINITY : std::sqrt(c.torque_rms_nm[i] / c.runs);
      }
  return result;
}

namespace {
/// A condition in which the limits braked a run ranks nothing: its error is that of an axis held
/// by the brake, not of a law tracking.
bool ranked(const Study& study, const StudyResult& result, const Condition& c) {
  for (const auto& law : study.laws)
    if (result.cells.at(law).at(c.name).braked > 0) return false;
  return true;
}
}  // namespace

std::vector<std::pair<std::string, double>> overall_ranking(const Study& study, const StudyResult& result) {
  std::map<std::string, double> rank_sum;
  int n = 0;
  for (const auto& c : study.conditions) {
    if (!ranked(study, result, c)) continue;
    ++n;
    std::vector<std::pair<double, std::string>> order;
    for (const auto& law : study.laws) {
      const CellResult& r = result.cells.at(law).at(c.name);
      order.emplace_back(std::max(r.rms_arcsec[0], r.rms_arcsec[1]), law);
    }
    std::stable_sort(order.begin(), order.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
    for (std::size_t k = 0; k < order.size(); ++k) rank_sum[order[k].second] += static_cast<double>(k + 1);
  }
  std::vector<std::pair<std::string, double>> out;
  for (const auto& law : study.laws) out.emplace_back(law, n ? rank_sum[law] / n : NAN);
  std::stable_sort(out.begin(), out.end(), [](const auto& a, const auto& b) { return a.second < b.second; });
  return out;
}

Json to_json(const Study& study, const StudyResult& result) {
  Json j;
  j["study"] = study.name;
  j["scenario"] = study.scenario.filename().string();
  j["steady_from_s"] = study.steady_from_s;
  j["seed"] = study.seed;
  j["laws"] = study.laws;
  Json conds = Json::array();
  for (const auto& c : study.conditions) {
    Json cj{{"name", c.name}, {"why", c.why}, {"plant", c.plant}, {"mismatch", c.mismatch}, {"seeds", c.seeds}};
    if (c.u_max_nm) cj["u_max_nm"] = {(*c.u_max_nm)[0], (*c.u_max_nm)[1]};
    if (c.bandwidth_hz) cj["bandwidth_hz"] = *c.bandwidth_hz;
    if (!c.gains.empty()) cj["gains"] = c.gains;
    if (c.limits) cj["limits"] = *c.limits;
    conds.push_back(cj);
  }
  j["conditions"] = conds;
  Json res = Json::object();
  for (const auto& law : study.laws)
    for (const auto& c : study.conditions) {
      const CellResult& r = result.cells.at(law).at(c.name);
      res[law][c.name] = {{"rms_arcsec", array2(r.rms_arcsec)}, {"p99_arcsec", array2(r.p99_arcsec)},
                          {"max_arcsec", array2(r.max_arcsec)}, {"torque_rms_nm", array2(r.torque_rms_nm)},
                          {"max_abs_error_deg", array2(r.max_abs_error_deg)},
                          {"overshoot_deg", array2(r.overshoot_deg)},
                          {"settling_time_s", array2(r.settling_time_s)},  // null: a run never settled
                          {"braked", r.braked},
                          {"runs", r.runs},                     {"diverged", r.diverged}};
      if (r.braked) res[law][c.name]["first_braked"] = {{"t_s", r.first_braked_s}, {"why", r.first_braked_why}};
    }
  j["results"] = res;
  Json rank = Json::array();
  for (const auto& [law, mean] : overall_ranking(study, result)) rank.push_back({{"law", law}, {"mean_rank", mean}});
  j["ranking"] = rank;
  j["speed"] = {{"steps", result.steps},
                {"threads", result.threads},
                {"wall_s", result.wall_s},
                {"steps_per_s_per_core", static_cast<double>(result.steps) / result.cpu_s}};
  return j;
}

namespace {
std::string fmt_num(double v) {
  if (!std::isfinite(v)) return "diverged";
  char b[32];
  std::snprintf(b, sizeof b, v != 0 && (std::abs(v) < 1e-3 || std::abs(v) >= 1e5) ? "%.2e" : "%.4g", v);
  return b;
}
}  // namespace

std::string to_markdown(const Study& study, const StudyResult& result) {
  std::ostringstream o;
  o << "# Study '" << study.name << "'\n\n"
    << "Base scenario `" << study.scenario.filename().string() << "`, metrics over t >= " << study.steady_from_s
    << " s, error = reference - true position. RMS pooled over a condition's runs; p99 and max: the worst run.\n\n";
  for (int i = 0; i < 2; ++i) {
    o << "## q" << i + 1 << (i == 0 ? " (azimuth)" : " (altitude)") << ": RMS / p99 / max error (arcsec), torque RMS (N m)\n\n";
    o << "| condition | runs |";
    for (const auto& law : study.laws) o << " " << law << " |";
    o << "\n|---|---|";
    for (std::size_t k = 0; k < study.laws.size(); ++k) o << "---|";
    o << "\n";
    for (const auto& c : study.conditions) {
      o << "| " << c.name << " | " << result.cells.at(study.laws.front()).at(c.name).runs << " |";
      for (const auto& law : study.laws) {
        const CellResult& r = result.cells.at(law).at(c.name);
        const auto a = static_cast<std::size_t>(i);
        o << " " << fmt_num(r.rms_arcsec[a]) << " / " << fmt_num(r.p99_arcsec[a]) << " / " << fmt_num(r.max_arcsec[a])
          << "; " << fmt_num(r.torque_rms_nm[a]) << " |";
      }
      o << "\n";
    }
    o << "\n";
  }
  o << "## The transient: overshoot / largest error (deg), 1 % settling time (s), azimuth ; altitude\n\n"
    << "Over the whole run (not only t >= " << study.steady_from_s
    << " s): the worst run's; 'never': a run still outside the 1 % band at its end; with the limits on, "
       "the runs the soft limits or the interlock braked (after which the axis is held, not tracking).\n\n";
  o << "| condition | limits |";
  for (const auto& law : study.laws) o << " " << law << " |";
  o << "\n|---|---|";
  for (std::size_t k = 0; k < study.laws.size(); ++k) o << "---|";
  o << "\n";
  const auto settle = [](double t) { return std::isnan(t) ? std::string("never") : fmt_num(t); };
  for (const auto& c : study.conditions) {
    o << "| " << c.name << " | " << (c.limits ? (*c.limits ? "on" : "off") : "scenario's") << " |";
    for (const auto& law : study.laws) {
      const CellResult& r = result.cells.at(law).at(c.name);
      for (std::size_t a = 0; a < 2; ++a)
        o << (a ? " ;" : "") << " " << fmt_num(r.overshoot_deg[a]) << " / " << fmt_num(r.max_abs_error_deg[a]) << ", "
          << settle(r.settling_time_s[a]);
      if (r.braked) o << "; braked in " << r.braked << " of " << r.runs << " runs, first at " << fmt_num(r.first_braked_s) << " s";
      o << " |";
    }
    o << "\n";
  }
  bool any_braked = false;
  for (const auto& c : study.conditions)
    for (const auto& law : study.laws) {
      const CellResult& r = result.cells.at(law).at(c.name);
      if (!r.braked) continue;
      if (!any_braked) o << "\nWhy the limits braked (the first run of each):\n\n";
      any_braked = true;
      o << "* " << law << " / " << c.name << " at " << fmt_num(r.first_braked_s) << " s: " << r.first_braked_why << "\n";
    }
  o << "\n## Ranking\n\nPer condition, the laws ordered by their worse axis's RMS:\n\n";
  int n_ranked = 0;
  for (const auto& c : study.conditions) {
    if (!ranked(study, result, c)) {
      o << "* " << c.name << ": not ranked (the limits braked)\n";
      continue;
    }
    ++n_ranked;
    std::vector<std::pair<double, std::string>> order;
    for (const auto& law : study.laws) {
      const CellResult& r = result.cells.at(law).at(c.name);
      order.emplace_back(std::max(r.rms_arcsec[0], r.rms_arcsec[1]), law);
    }
    std::stable_sort(order.begin(), order.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
    o << "* " << c.name << ":";
    for (std::size_t k = 0; k < order.size(); ++k) o << (k ? " <" : "") << " " << order[k].second;
    o << "\n";
  }
  o << "\nOverall (mean rank over " << n_ranked << " conditions):";
  for (const auto& [law, mean] : overall_ranking(study, result)) o << " " << law << " " << fmt_num(mean) << ";";
  o << "\n\nConditions and why their values were chosen:\n\n";
  for (const auto& c : study.conditions) o << "* **" << c.name << "** (" << c.seeds << " seeds): " << c.why << "\n";
  char b[256];
  std::snprintf(b, sizeof b, "\n%ld steps in %.1f s on %u threads: %.3g steps/s per core.\n", result.steps, result.wall_s,
                result.threads, static_cast<double>(result.steps) / result.cpu_s);
  o << b;
  return o.str();
}

void write_outputs(const Study& study, const StudyResult& result, const std::filesystem::path& dir) {
  std::filesystem::create_directories(dir);
  auto write = [&](const std::string& name, const std::string& text) {
    std::ofstream f(dir / name);
    f << text;
    if (!f) throw ConfigError("cannot write " + (dir / name).string());
  };
  write("study.json", to_json(study, result).dump(2) + "\n");
  write("study.md", to_markdown(study, result));
  // rms.dat: one row per condition, the laws' RMS on q1 then q2 (arcsec; 1e6 marks a divergence).
  std::ostringstream dat;
  dat << "# condition";
  for (const auto& law : study.laws) dat << " " << law << "_q1";
  for (const auto& law : study.laws) dat << " " << law << "_q2";
  dat << "\n";
  for (const auto& c : study.conditions) {
    dat << c.name;
    for (int i = 0; i < 2; ++i)
      for (const auto& law : study.laws) {
        const double v = result.cells.at(law).at(c.name).rms_arcsec[static_cast<std::size_t>(i)];
        dat << " " << (std::isfinite(v) ? std::max(v, 1e-9) : 1e6);
      }
    dat << "\n";
  }
  write("rms.dat", dat.str());
  std::ostringstream gp;
  gp << "# gnuplot study.gp (in this directory): RMS error per condition and law, log scale\n"
     << "set terminal svg size 1000,500 dynamic\nset style data histograms\nset style histogram clustered gap 1\n"
     << "set style fill solid 0.8 border -1\nset logscale y\nset format y '10^{%L}'\nset grid ytics\n"
     << "set xtics rotate by -35\nset key top left\nset ylabel 'RMS error (arcsec)'\n";
  const auto n = study.laws.size();
  for (int i = 0; i < 2; ++i) {
    gp << "set output 'rms_q" << i + 1 << ".svg'\nset title '" << study.name << ": q" << i + 1
       << (i == 0 ? " (azimuth)" : " (altitude)") << " RMS error over the steady part'\nplot ";
    for (std::size_t k = 0; k < n; ++k)
      gp << (k ? ", " : "") << "'rms.dat' using " << 2 + i * n + k << (k == 0 ? ":xtic(1)" : "") << " title '"
         << study.laws[k] << "'";
    gp << "\n";
  }
  // A sweep of the gain design: the largest deviation against the bandwidth, per law and axis.
  const bool sweep = std::all_of(study.conditions.begin(), study.conditions.end(),
                                 [](const Condition& c) { return c.bandwidth_hz.has_value(); });
  if (sweep) {
    std::ostringstream dev;
    dev << "# bandwidth_hz, then per law max |error| on q1 and q2 over the metrics' window (arcsec)\n# bandwidth";
    for (const auto& law : study.laws) dev << " " << law << "_q1 " << law << "_q2";
    dev << "\n";
    for (const auto& c : study.conditions) {
      dev << *c.bandwidth_hz;
      for (const auto& law : study.laws)
        for (std::size_t i = 0; i < 2; ++i) {
          const double v = result.cells.at(law).at(c.name).max_arcsec[i];
          dev << " " << (std::isfinite(v) ? v : 1e9);
        }
      dev << "\n";
    }
    write("deviation.dat", dev.str());
    gp << "set style data linespoints\nunset style histogram\nset logscale xy\nset xtics auto norotate\n"
       << "set format x '%g'\nset xlabel 'position-loop bandwidth (Hz)'\nset ylabel 'max |error| (arcsec)'\n"
       << "set key top right\nset output 'deviation.svg'\nset title '" << study.name
       << ": largest deviation against the bandwidth of the gain design'\nplot ";
    for (std::size_t k = 0; k < n; ++k)
      for (int i = 0; i < 2; ++i)
        gp << (k || i ? ", " : "") << "'deviation.dat' using 1:" << 2 + 2 * k + static_cast<std::size_t>(i) << " title '"
           << study.laws[k] << " q" << i + 1 << "' lw 2 dt " << (i + 1);
    gp << "\n";
  }
  write("study.gp", gp.str());
  draw_with_gnuplot(dir, "study.gp");
}

void draw_with_gnuplot(const std::filesystem::path& dir, const std::string& script) {
  if (std::system("command -v gnuplot >/dev/null 2>&1") == 0) {
    const std::string cmd = "cd '" + dir.string() + "' && gnuplot " + script;
    if (std::system(cmd.c_str()) != 0) spdlog::warn("gnuplot failed on {}/{}", dir.string(), script);
  } else {
    spdlog::warn("gnuplot not found: {}/{} written, figures not drawn", dir.string(), script);
  }
}

}  // namespace lmt::study
