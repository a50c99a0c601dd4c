// lmt-rejection: why a scenario's laws reach the on-sky error they do (issue 24 item 6). The
// plant's wind torque spectrum against each law's disturbance rejection on the scenario's plant,
// the stick-slip breakaway error, and the integral laws' design swept over bandwidth with its
// margins at 3 ms (common/study/rejection.hpp). Writes DIR/rejection.json, *.dat, rejection.gp and,
// with gnuplot, rejection.svg and bandwidth.svg.
#include <spdlog/spdlog.h>

#include <cstdio>

#include "study/rejection.hpp"
#include "util/cli.hpp"
#include "util/log.hpp"

int main(int argc, char** argv) {
  using namespace lmt;
  CommandLine cli("lmt-rejection", "Disturbance spectra against each law's rejection on a scenario's plant.",
                  {{"scenario", "FILE", "scenario JSON with wind (deploy/scenarios/regulus-realistic.json), required"},
                   {"out", "DIR", "output directory (default out/rejection-<name>)"},
                   {"record", "S", "seconds of wind analysed (default 655.36: 2^16 samples of its 10 ms grid)"},
                   {"config-dir", "DIR", "telescope.json, controllers.json, site.json, mirror.json (default deploy/config)"},
                   {"log-level", "LEVEL", "trace, debug, info, warn, error, critical, off (default info)"}});
  try {
    if (!cli.parse_flags(argc, argv)) return 0;
    const auto file = cli.str("scenario");
    if (!file) throw ConfigError("--scenario FILE is required");
    const double record = cli.number("record", Range{10.0, 10000.0, true, true}, 655.36);
    setup_logging("lmt-rejection", cli.str("log-level", "info"));
    const auto deploy = default_deploy_dir();
    const auto env = config::Environment::load(cli.str("config-dir", (deploy / "config").string()), deploy);
    const auto s = config::Scenario::load(*file);
    const std::filesystem::path out = cli.str("out", (std::filesystem::path("out") / ("rejection-" + s.name)).string());
    const auto r = study::analyse_rejection(s, env, control::controller_names(), record);
    study::write_rejection(r, out);
    std::printf("%s", study::to_json(r).dump(2).c_str());
    std::printf("\nwritten to %s\n", out.string().c_str());
  } catch (const std::exception& e) {
    std::fprintf(stderr, "lmt-rejection: %s\n%s", e.what(), cli.usage().c_str());
    return 2;
  }
  return 0;
}
