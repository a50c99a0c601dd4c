// lmt-sim: the batch simulator. Runs the plant, the controller bank and the reference in one
// process, one law per thread, prints a Table-2-like table and writes summary.json and CSVs.
// With --db it also records the run of one law in the telemetry format of the distributed system
// (common/sim/record.hpp), which lmt-report reads.
#include <spdlog/spdlog.h>

#include <cstdio>
#include <fstream>
#include <iostream>
#include <thread>

#include "astro/eop.hpp"
#include "sim/record.hpp"
#include "sim/simulation.hpp"
#include "telemetry/database.hpp"
#include "util/cli.hpp"
#include "util/log.hpp"

namespace {

lmt::CommandLine command_line() {
  return lmt::CommandLine(
      "lmt-sim", "The batch simulator: plant, control laws and reference in one process, one law per thread.",
      {{"scenario", "FILE", "scenario JSON (deploy/scenarios/*.json), required"},
       {"controller", "NAME", "tida-pbc, idc, nbc-stsm, tida-pbc-i, idc-i, nbc-stsm-d or all (default: the scenario's \"controller\", else all)"},
       {"out", "DIR", "output directory (default out/<scenario name>)"},
       {"csv-every", "N", "one CSV row every N steps, 0 for no CSV (default 100)"},
       {"config-dir", "DIR", "telescope.json, controllers.json, site.json, mirror.json (default deploy/config)"},
       {"threads", "N", "laws run in parallel (default: hardware threads)"},
       {"db", "FILE", "also record the run into this new telemetry database (one law only; lmt-report reads it)"},
       {"eop", "FILE", "IERS finals2000A table for UT1-UTC and the pole (default: site.json's eop_file, else its constants)"},
       {"check-eop", "", "parse the --eop FILE, say what it covers, and exit (2: refused, naming the line and field)", false},
       {"log-level", "LEVEL", "trace, debug, info, warn, error, critical, off (default info)"}});
}

/// The Earth orientation of the run, for summary.json; says (WARN) where the table does not cover it.
lmt::Json eop_summary(const lmt::astro::Site& site, lmt::TimeNs from, lmt::TimeNs to) {
  const auto fallback = lmt::astro::eop_fallback(site, from, to);
  if (site.eop) spdlog::info("EOP: {}", site.eop->describe());
  if (fallback) spdlog::warn("{}", fallback->text);
  const lmt::astro::EarthOrientation e = site.earth_orientation(from);
  return {{"file", site.eop ? lmt::Json(site.eop->name()) : lmt::Json(nullptr)},
          {"source", site.eop && !fallback ? "table" : site.eop ? "table and constants" : "constants"},
          {"at_start", {{"dut1_s", e.dut1_s}, {"xp_arcsec", e.xp_arcsec}, {"yp_arcsec", e.yp_arcsec}}},
          {"fallback", fallback ? lmt::Json(fallback->text) : lmt::Json(nullptr)}};
}

}  // namespace

int main(int argc, char** argv) {
  using namespace lmt;
  CommandLine cli = command_line();
  config::Scenario scenario;
  config::Environment env;
  std::vector<std::string> laws;
  std::filesystem::path out;
  long csv_every = 100;
  unsigned threads = 1;
  std::optional<std::filesystem::path> db;
  Json scenario_json;
  try {
    if (!cli.parse_flags(argc, argv)) return 0;
    if (cli.flag("check-eop")) {  // the file alone, without the configuration (a refresh checks a download)
      const auto f = cli.str("eop");
      if (!f) throw ConfigError("--check-eop: give the file with --eop FILE");
      astro::Site s;
      s.load_eop(*f, "--eop");
      std::printf("%s\n", s.eop->describe().c_str());
      return 0;
    }
    const auto deploy_dir = default_deploy_dir();
    env = config::Environment::load(cli.str("config-dir", (deploy_dir / "config").string()), deploy_dir);
    if (const auto f = cli.str("eop")) env.site.load_eop(*f, "--eop");
    const auto scenario_file = cli.str("scenario");
    if (!scenario_file) throw ConfigError("--scenario FILE is required");
    std::vector<std::string> allowed = control::controller_names();
    allowed.push_back("all");
    const std::string controller = cli.one_of("controller", allowed, "");
    csv_every = cli.integer("csv-every", 0, 1'000'000'000, 100);
    threads = static_cast<unsigned>(cli.integer("threads", 1, 256, std::max(1u, std::thread::hardware_concurrency())));
    setup_logging("lmt-sim", cli.str("log-level", "info"));
    scenario = config::Scenario::load(*scenario_file);
    scenario_json = load_json_file(*scenario_file);
    const std::string which = !controller.empty() ? controller : scenario.controller.value_or("all");
    laws = which == "all" ? control::controller_names() : std::vector<std::string>{which};
    if (const auto f = cli.str("db")) {
      if (laws.size() != 1)
        throw ConfigError("--db records the run of one law, but " + std::to_string(laws.size()) +
                          " would run: choose one with --controller (" +
                          fmt::format("{}", fmt::join(control::controller_names(), ", ")) + ")");
      if (!scenario.direct_track())
        throw ConfigError("--db: a scenario with a timeline (\"commands\") cannot be recorded yet; run it without --db");
      db = *f;
    }
    out = cli.str("out", (std::filesystem::path("out") / scenario.name).string());
  } catch (const std::exception& e) {
    std::fprintf(stderr, "lmt-sim: %s\n%s", e.what(), cli.usage().c_str());
    return 2;
  }
  bool recording = false;  // a record of ours exists and is not yet complete
  auto say_incomplete = [&] {
    if (recording) spdlog::error("the record {} is incomplete (_meta complete = false)", db->string());
  };
  try {
    std::filesystem::create_directories(out);
    spdlog::info("scenario '{}': {} steps of {} s from {}, laws: {}", scenario.name, scenario.steps(), scenario.step_s,
                 format_utc_iso8601(scenario.start, 3), fmt::join(laws, ", "));
    const Json eop = eop_summary(env.site, scenario.start, scenario.start + seconds_to_ns(scenario.duration_s));
    spdlog::info("axis angles: {}", env.site.describe_pointing_model());
    // Without a timeline the scenario's own track; with one, the timeline's tracks are made as
    // lmt-ephemeris makes them, when they are commanded.
    const auto reference = scenario.direct_track() ? config::make_reference(scenario, env)
                                                   : astro::ReferenceTrajectory::empty(supervisor::Track::kPeriod_s);
    if (scenario.direct_track())
      spdlog::info("reference: {} samples at {} Hz", reference.samples().size(), 1.0 / reference.period_s());
    else
      spdlog::info("timeline: {} operator commands", scenario.commands.size());
    sim::RunOptions options;
    options.csv_every = csv_every;
    if (scenario.steps() >= 1'000'000)
      options.progress = [](std::string_view law, double f) { spdlog::info("{}: {:.0f} %", law, 100.0 * f); };
    std::unique_ptr<sim::RunRecorder> recorder;
    if (db) {
      try {
        recorder =
            std::make_unique<sim::RunRecorder>(*db, scenario, scenario_json, reference,
                                               config::resolve_target(scenario.target, env.catalogue).name, laws.front());
      } catch (const ConfigError& e) {
        throw ConfigError(std::string("--db: ") + e.what());
      } catch (const telemetry::TelemetryError& e) {
        throw telemetry::TelemetryError(std::string("--db: ") + e.what());
      }
      options.observer = recorder.get();
      recording = true;
    }
    const auto results = sim::run_all(scenario, env, reference, laws, options, out, threads);
    if (recorder) {
      recorder->finish(results.front().wall_time_s);
      recording = false;
      spdlog::info("recorded the run of {} into {}", laws.front(), db->string());
    }
    for (const auto& r : results)
      if (r.limit_trip)
        spdlog::warn("{}: braked by the soft limits at t = {:.3f} s: {}", r.controller, r.limit_trip->first,
                     r.limit_trip->second);
    Json summary = sim::summary_json(scenario, results);
    summary["eop"] = eop;
    // The axis angles' pointing model (site.json's "pointing_model"): its name, or null.
    summary["pointing_model"] = env.site.pointing_model ? Json(env.site.pointing_model->name()) : Json(nullptr);
    std::ofstream(out / "summary.json") << summary.dump(2) << "\n";
    std::fputs(sim::format_table(scenario, results).c_str(), stdout);
    spdlog::info("wrote {}", (out / "summary.json").string());
  } catch (const ConfigError& e) {
    spdlog::error("{}", e.what());
    say_incomplete();
    return 2;
  } catch (const std::exception& e) {
    spdlog::error("{}", e.what());
    say_incomplete();
    return 1;
  }
  return 0;
}
