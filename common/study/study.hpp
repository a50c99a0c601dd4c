#pragma once
// The robustness study (issue 12): laws x conditions, a condition being a plant (friction, wind,
// encoder, ripple, delay, ...), a model mismatch of the controllers, a torque limit or a gain
// design, possibly a Monte Carlo over seeds. Runs the batch simulator's closed loop
// (sim::run_closed_loop) on both cores, reproducibly by seed, and writes study.json, study.md
// and gnuplot figures. lmt-study is a thin adapter over this.
#include <array>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "sim/simulation.hpp"

namespace lmt::study {

/// One condition of the study file's "conditions" array.
struct Condition {
  std::string name;
  std::string why;                    ///< "_why": the justification of its values
  Json plant = Json::object();        ///< merged (JSON merge patch) over the scenario's "plant"
  double mismatch = 0;                ///< controllers' model parameters scaled by 1 + U(-m, m) each
  std::optional<Eigen::Vector2d> u_max_nm;  ///< the torque limit, instead of telescope.json's
  std::optional<double> bandwidth_hz;       ///< gains of every law from control::bandwidth_gains
  Json gains = Json::object();        ///< per-law gains merged over controllers.json (after the design)
  int seeds = 1;                      ///< runs; each run's noise, gusts and mismatch from its own seed
  /// "limits": the controller's soft limits and the plant's end-stops on or off, instead of the
  /// scenario's (the paper's scenario has them off; issue 24: saturation measured with them on).
  std::optional<bool> limits;
};

/// The study file (deploy/studies/*.json).
struct Study {
  std::string name;
  std::filesystem::path scenario;     ///< the base scenario, relative to the study file
  std::optional<double> duration_s;   ///< overrides the scenario's
  double steady_from_s = 20;          ///< the metrics cover t >= this
  bool start_on_track = false;        ///< x0 = the reference at t = 0 instead of the scenario's x0
  std::vector<std::string> laws;
  std::uint64_t seed = 1;
  std::vector<Condition> conditions;

  static Study load(const std::filesystem::path& path);
  static Study from_json(const Json& j, const std::string& context, const std::filesystem::path& base_dir);
};

/// What one run (law, condition, seed) is: the scenario and the environment it runs with.
struct RunSetup {
  config::Scenario scenario;
  config::Environment env;
  std::uint64_t seed = 0;
  /// The factors the controllers' model parameters were scaled by (all 1 without mismatch).
  plant::ParamsScale controller_scale;
};

/// The seed of run `index` of condition `c` in a study with seed `study_seed` (stable under
/// reordering of the conditions: it hashes the condition's name).
std::uint64_t run_seed(std::uint64_t study_seed, const std::string& condition, int index);

/// Builds a run: the base scenario JSON with the condition's plant merged in and the run's seed
/// in the encoder and the wind; the mismatch applied to the controllers' model (the plant stays
/// the nominal mount); the torque limit and gains. ConfigError names the condition's field.
RunSetup make_run(const Study& study, const Json& scenario_json, const config::Environment& env, const Condition& c,
                  int index);

/// Per axis, over the steady part: |reference - q| (true state) in arcsec and the commanded torque;
/// over the whole run, the transient (sim::AxisMetrics' definitions): the largest |error|, the
/// overshoot past the reference against the first error, and the paper's 1 % settling time
/// (NaN: still outside the band at the end).
struct RunMetrics {
  std::array<double, 2> rms_arcsec{}, p99_arcsec{}, max_arcsec{}, torque_rms_nm{};
  std::array<double, 2> max_abs_error_deg{}, overshoot_deg{}, settling_time_s{};
  /// With the limits on: when the soft limits or the plant's interlock (its first latched fault)
  /// braked the mount (NaN: never), and why.
  double braked_at_s = NAN;
  std::string braked_why;
  bool finite = true;  ///< false: the run diverged (a non-finite state)
  long steps = 0;
  double wall_s = 0;
};

RunMetrics run_one(const RunSetup& setup, const astro::ReferenceTrajectory& reference, const std::string& law,
                   double steady_from_s);

/// Aggregate of a condition's runs for one law: RMS pooled over runs; p99, max and the transient
/// the worst run's (a settling time NaN when a run never settled).
struct CellResult {
  std::array<double, 2> rms_arcsec{}, p99_arcsec{}, max_arcsec{}, torque_rms_nm{};
  std::array<double, 2> max_abs_error_deg{}, overshoot_deg{}, settling_time_s{};
  int braked = 0;              ///< runs the limits braked
  double first_braked_s = NAN; ///< the earliest of them, and why
  std::string first_braked_why;
  int runs = 0;
  int diverged = 0;
};

struct StudyResult {
  std::map<std::string, std::map<std::string, CellResult>> cells;  ///< law -> condition -> result
  long steps = 0;        ///< simulated steps in all runs
  double cpu_s = 0;      ///< sum of the runs' wall times (per core)
  double wall_s = 0;     ///< the study's wall time
  unsigned threads = 1;
};

/// Runs every law x condition x seed on `threads` threads; `progress(done, total, line)` after each run.
StudyResult run_study(const Study& study, const config::Environment& env, unsigned threads,
                      const std::function<void(int, int, const std::string&)>& progress = {});

/// study.json: {"laws", "conditions": [{"name", "why", ...}], "results": {LAW: {COND: {...}}}, "speed"}.
Json to_json(const Study& study, const StudyResult& result);
/// study.md: a table per axis (RMS, p99, max in arcsec; torque RMS), the transient's table and the ranking.
std::string to_markdown(const Study& study, const StudyResult& result);
/// The ranking: per condition, laws ordered by their worse axis RMS; overall by mean rank.
std::vector<std::pair<std::string, double>> overall_ranking(const Study& study, const StudyResult& result);
/// DIR/study.json, study.md, rms.dat, study.gp and, when gnuplot is installed, rms_q1.svg, rms_q2.svg.
void write_outputs(const Study& study, const StudyResult& result, const std::filesystem::path& dir);

/// Runs `gnuplot script` in dir when gnuplot is installed (a warning when it is not or fails).
void draw_with_gnuplot(const std::filesystem::path& dir, const std::string& script);

}  // namespace lmt::study
