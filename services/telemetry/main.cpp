// lmt-telemetry: the telemetry logger. `lmt-telemetry [flags]` runs the
// recorder component (services/telemetry/recorder.cpp) alone in its process;
// `lmt-telemetry export ...` and `lmt-telemetry info ...` read a record.
#include <cstdio>
#include <cstring>
#include <fstream>
#include <iostream>

#include "services/telemetry/component.hpp"
#include "telemetry/database.hpp"
#include "telemetry/export.hpp"
#include "util/cli.hpp"
#include "util/time.hpp"

using namespace lmt;

namespace {

// ---- export / info
// ----------------------------------------------------------------------------

int tool(const std::string &verb, int argc, char **argv) {
  const bool is_export = verb == "export";
  std::vector<CommandLine::Flag> flags = {
      {"db", "FILE", "the record (required)"}};
  if (is_export) {
    flags.push_back({"topic", "NAME", "a topic of idl/lmt.idl (required)"});
    flags.push_back(
        {"from", "UTC", "rows with t_ns at or after this ISO 8601 instant"});
    flags.push_back({"to", "UTC", "rows with t_ns at or before this instant"});
    flags.push_back({"format", "F", "csv or jsonl (required)"});
    flags.push_back({"out", "FILE", "write here instead of stdout"});
  }
  CommandLine cli(
      "lmt-telemetry " + verb,
      is_export ? "Writes one topic's rows of a record as CSV or JSON lines."
                : "Prints a record's integrity check, metadata, rows per topic "
                  "and gaps as JSON.",
      flags);
  try {
    if (!cli.parse_flags(argc, argv, 2))
      return 0;
    const auto db = cli.str("db");
    if (!db)
      throw ConfigError("--db FILE is required");
    if (!is_export) {
      std::cout << telemetry::describe(*db).dump(2) << "\n";
      return 0;
    }
    telemetry::ExportRequest r;
    r.db = *db;
    const auto topic = cli.str("topic");
    if (!topic)
      throw ConfigError("--topic NAME is required");
    r.topic = *topic;
    telemetry::topic(r.topic); // unknown: ConfigError listing the topics
    const auto format = cli.str("format");
    if (!format)
      throw ConfigError("--format csv|jsonl is required");
    r.format = cli.one_of("format", {"csv", "jsonl"}, "csv");
    auto instant = [&](const char *name) -> std::optional<std::int64_t> {
      const auto v = cli.str(name);
      if (!v)
        return std::nullopt;
      try {
        return parse_utc_iso8601(*v);
      } catch (const std::exception &e) {
        throw ConfigError(std::string("--") + name + ": " + e.what());
      }
    };
    r.from_ns = instant("from");
    r.to_ns = instant("to");
    if (r.from_ns && r.to_ns && *r.from_ns > *r.to_ns)
      throw ConfigError("--from is after --to");
    if (const auto out = cli.str("out")) {
      std::ofstream f(*out);
      if (!f)
        throw telemetry::TelemetryError("cannot write " + *out);
      const auto n = telemetry::export_topic(r, f);
      f.close(); // a full disk shows at the flush
      if (!f)
        throw telemetry::TelemetryError("error writing " + *out +
                                        " (disk full?)");
      std::fprintf(stderr, "lmt-telemetry export: %llu rows of %s into %s\n",
                   static_cast<unsigned long long>(n), r.topic.c_str(),
                   out->c_str());
    } else {
      telemetry::export_topic(r, std::cout);
      std::cout.flush();
      if (!std::cout)
        throw telemetry::TelemetryError(
            "error writing the export to standard output");
    }
    return 0;
  } catch (const ConfigError &e) {
    std::fprintf(stderr, "lmt-telemetry %s: %s\n%s", verb.c_str(), e.what(),
                 cli.usage().c_str());
    return 2;
  } catch (const std::exception &e) {
    std::fprintf(stderr, "lmt-telemetry %s: %s\n", verb.c_str(), e.what());
    return 1;
  }
}

} // namespace

int main(int argc, char **argv) {
  if (argc >= 2 && (std::strcmp(argv[1], "export") == 0 ||
                    std::strcmp(argv[1], "info") == 0))
    return tool(argv[1], argc, argv);
  return service::run_components(
      "lmt-telemetry", {daemons::recorder_component()}, 1, argc, argv);
}
