// lmt-study: the robustness study. Runs every law of a study file under every condition (a
// Monte Carlo over seeds where the condition has several) on the batch closed loop, on every
// core, and writes DIR/study.json, study.md and gnuplot figures (common/study/README.md).
#include <spdlog/spdlog.h>

#include <cstdio>
#include <thread>

#include "study/study.hpp"
#include "util/cli.hpp"
#include "util/log.hpp"

int main(int argc, char** argv) {
  using namespace lmt;
  CommandLine cli("lmt-study", "The robustness study: laws x conditions on the batch closed loop, on every core.",
                  {{"study", "FILE", "study JSON (deploy/studies/*.json), required"},
                   {"out", "DIR", "output directory (default out/study-<name>)"},
                   {"threads", "N", "runs in parallel (default: hardware threads)"},
                   {"seeds", "N", "at most N seeds per condition (a reduced study; default: the file's)"},
                   {"duration", "S", "override the study's duration_s (a reduced study)"},
                   {"bandwidth", "HZ", "every condition without its own bandwidth_hz: gains of that design"},
                   {"config-dir", "DIR", "telescope.json, controllers.json, site.json, mirror.json (default deploy/config)"},
                   {"log-level", "LEVEL", "trace, debug, info, warn, error, critical, off (default info)"}});
  study::Study s;
  config::Environment env;
  std::filesystem::path out;
  unsigned threads = 1;
  try {
    if (!cli.parse_flags(argc, argv)) return 0;
    const auto file = cli.str("study");
    if (!file) throw ConfigError("--study FILE is required");
    threads = static_cast<unsigned>(cli.integer("threads", 1, 256, std::max(1u, std::thread::hardware_concurrency())));
    const long max_seeds = cli.integer("seeds", 1, 10000, 10000);
    const double duration = cli.number("duration", Range{0.0, 172800.0, true, false}, 0.0);
    setup_logging("lmt-study", cli.str("log-level", "info"));
    const auto deploy = default_deploy_dir();
    env = config::Environment::load(cli.str("config-dir", (deploy / "config").string()), deploy);
    s = study::Study::load(*file);
    for (auto& c : s.conditions) c.seeds = static_cast<int>(std::min<long>(c.seeds, max_seeds));
    const double bandwidth = cli.number("bandwidth", Range{0.0, 100.0, false, false}, 0.0);
    if (bandwidth > 0)
      for (auto& c : s.conditions)
        if (!c.bandwidth_hz) c.bandwidth_hz = bandwidth;
    if (duration > 0) {
      if (!(s.steady_from_s < duration))
        throw ConfigError("--duration: must be above the study's steady_from_s = " + std::to_string(s.steady_from_s));
      s.duration_s = duration;
    }
    out = cli.str("out", (std::filesystem::path("out") / ("study-" + s.name)).string());
  } catch (const std::exception& e) {
    std::fprintf(stderr, "lmt-study: %s\n%s", e.what(), cli.usage().c_str());
    return 2;
  }
  try {
    int runs = 0;
    for (const auto& c : s.conditions) runs += c.seeds * static_cast<int>(s.laws.size());
    spdlog::info("study '{}': {} laws x {} conditions, {} runs on {} threads", s.name, s.laws.size(),
                 s.conditions.size(), runs, threads);
    const auto result = study::run_study(s, env, threads, [](int done, int total, const std::string& line) {
      spdlog::info("[{}/{}] {}", done, total, line);
    });
    study::write_outputs(s, result, out);
    std::fputs(study::to_markdown(s, result).c_str(), stdout);
    spdlog::info("wrote {}/study.json, study.md, figures", out.string());
  } catch (const ConfigError& e) {
    spdlog::error("{}", e.what());
    return 2;
  } catch (const std::exception& e) {
    spdlog::error("{}", e.what());
    return 1;
  }
  return 0;
}
