// lmt-telemetry: the telemetry logger. `lmt-telemetry [flags]` records every topic of
// idl/lmt.idl on its domain into SQLite (one table per topic, common/telemetry); `lmt-telemetry
// export ...` and `lmt-telemetry info ...` read a record.
#include <spdlog/spdlog.h>

#include <cstdio>
#include <cstring>
#include <fstream>
#include <iostream>
#include <memory>
#include <thread>

#include "dds/dds.hpp"
#include "dds/qos.hpp"
#include "telemetry/export.hpp"
#include "service/daemon.hpp"
#include "telemetry/database.hpp"
#include "util/time.hpp"

using namespace lmt;
namespace fs = std::filesystem;

namespace {

constexpr auto kDrainPeriod = std::chrono::milliseconds(5);

class TelemetryDaemon {
 public:
  TelemetryDaemon(const service::DaemonOptions& o, telemetry::RecorderConfig rc, service::ShutdownSignal& shutdown)
      : opts_(o),
        shutdown_(shutdown),
        participant_(o.domain),
        guard_(participant_),
        waitset_(participant_),
        recorder_(std::move(rc), meta(o)) {
    waitset_.attach(guard_, 0);
    for (const auto& t : telemetry::topics()) {
      auto s = std::make_unique<Subscription>(participant_, t);
      waitset_.attach(s->ready, static_cast<dds_attach_t>(subs_.size() + 1));
      subs_.push_back(std::move(s));
    }
    shutdown_.on_signal([this] { guard_.trigger(); });
  }
  ~TelemetryDaemon() { shutdown_.on_signal(nullptr); }

  int run() {
    spdlog::info("lmt-telemetry ready: domain {}, {} topics, recording into {}", opts_.domain, subs_.size(),
                 recorder_.file().string());
    while (!shutdown_.stop_requested()) {
      waitset_.wait(std::chrono::milliseconds(100));
      drain();
      recorder_.flush_if_due();
      log_matches();
      // At most one drain per kDrainPeriod: the readers keep everything (keep-all), so the
      // samples wait in their caches, and acknowledged, while this thread sleeps. Woken by every
      // sample, it cost a context switch per sample on the loop's cores (tests/bench/README.md);
      // paced, a record lags by at most this period more.
      std::this_thread::sleep_for(kDrainPeriod);
    }
    drain();  // what arrived before the signal
    recorder_.flush();
    std::string rows, files;
    for (const auto& f : recorder_.files()) files += (files.empty() ? "" : ", ") + f.string();
    for (const auto& s : subs_) rows += fmt::format("{}{} {}", rows.empty() ? "" : ", ", s->schema.name, recorder_.rows(s->schema.name));
    spdlog::info("lmt-telemetry stopped: {} rows ({}); {} seq gaps, {} seq numbers skipped (for a command topic: "
                 "states not answered); {} samples already in the file not recorded again; files: {}",
                 recorder_.rows_total(), rows, recorder_.gap_count(), recorder_.missing(), recorder_.duplicates(), files);
    return 0;
  }

 private:
  static dds::Listeners incompatible_qos_logger(const std::string& topic) {
    dds::Listeners l;
    l.requested_incompatible_qos = [topic](const dds_requested_incompatible_qos_status_t& st) {
      // A writer the recorder can never hear: said, never silent.
      spdlog::error("telemetry: {}: a writer with incompatible QoS (policy id {}, {} so far) is not recorded", topic,
                    st.last_policy_id, st.total_count);
    };
    return l;
  }

  struct Subscription {
    Subscription(const dds::Participant& p, const telemetry::TopicSchema& t)
        : schema(t),
          listener(incompatible_qos_logger(t.name)),
          topic(p, *t.descriptor, t.name.c_str(), dds::qos::recording(t.name)),
          reader(p, topic, dds::qos::recording(t.name), &listener),
          ready(reader) {}
    const telemetry::TopicSchema& schema;
    dds::Listener listener;
    dds::Topic<void> topic;
    dds::Reader<void> reader;
    dds::ReadCondition ready;
    std::uint32_t matched = 0;
  };

  static Json meta(const service::DaemonOptions& o) {
    Json m;
    m["source"] = "lmt-telemetry";
    m["domain"] = o.domain;
    m["mode"] = o.mode;
    if (o.scenario) m["scenario"] = load_json_file(*o.scenario).dump();
    return m;
  }

  // Which writers the recorder hears, for the operator (and for a test that must know the
  // recorder is matched before a run starts).
  void log_matches() {
    for (auto& s : subs_) {
      const std::uint32_t n = s->reader.matched();
      if (n == s->matched) continue;
      spdlog::info("telemetry: {}: {} writer{} matched", s->schema.name, n, n == 1 ? "" : "s");
      s->matched = n;
    }
  }

  void drain() {
    for (auto& s : subs_) s->reader.take_each([&](const void* sample) { recorder_.write(s->schema, sample); });
  }

  service::DaemonOptions opts_;
  service::ShutdownSignal& shutdown_;
  dds::Participant participant_;
  dds::GuardCondition guard_;
  dds::WaitSet waitset_;
  telemetry::Recorder recorder_;
  std::vector<std::unique_ptr<Subscription>> subs_;
};

// ---- export / info ----------------------------------------------------------------------------

int tool(const std::string& verb, int argc, char** argv) {
  const bool is_export = verb == "export";
  std::vector<CommandLine::Flag> flags = {{"db", "FILE", "the record (required)"}};
  if (is_export) {
    flags.push_back({"topic", "NAME", "a topic of idl/lmt.idl (required)"});
    flags.push_back({"from", "UTC", "rows with t_ns at or after this ISO 8601 instant"});
    flags.push_back({"to", "UTC", "rows with t_ns at or before this instant"});
    flags.push_back({"format", "F", "csv or jsonl (required)"});
    flags.push_back({"out", "FILE", "write here instead of stdout"});
  }
  CommandLine cli("lmt-telemetry " + verb,
                  is_export ? "Writes one topic's rows of a record as CSV or JSON lines."
                            : "Prints a record's integrity check, metadata, rows per topic and gaps as JSON.",
                  flags);
  try {
    if (!cli.parse_flags(argc, argv, 2)) return 0;
    const auto db = cli.str("db");
    if (!db) throw ConfigError("--db FILE is required");
    if (!is_export) {
      std::cout << telemetry::describe(*db).dump(2) << "\n";
      return 0;
    }
    telemetry::ExportRequest r;
    r.db = *db;
    const auto topic = cli.str("topic");
    if (!topic) throw ConfigError("--topic NAME is required");
    r.topic = *topic;
    telemetry::topic(r.topic);  // unknown: ConfigError listing the topics
    const auto format = cli.str("format");
    if (!format) throw ConfigError("--format csv|jsonl is required");
    r.format = cli.one_of("format", {"csv", "jsonl"}, "csv");
    auto instant = [&](const char* name) -> std::optional<std::int64_t> {
      const auto v = cli.str(name);
      if (!v) return std::nullopt;
      try {
        return parse_utc_iso8601(*v);
      } catch (const std::exception& e) {
        throw ConfigError(std::string("--") + name + ": " + e.what());
      }
    };
    r.from_ns = instant("from");
    r.to_ns = instant("to");
    if (r.from_ns && r.to_ns && *r.from_ns > *r.to_ns) throw ConfigError("--from is after --to");
    if (const auto out = cli.str("out")) {
      std::ofstream f(*out);
      if (!f) throw telemetry::TelemetryError("cannot write " + *out);
      const auto n = telemetry::export_topic(r, f);
      f.close();  // a full disk shows at the flush
      if (!f) throw telemetry::TelemetryError("error writing " + *out + " (disk full?)");
      std::fprintf(stderr, "lmt-telemetry export: %llu rows of %s into %s\n", static_cast<unsigned long long>(n),
                   r.topic.c_str(), out->c_str());
    } else {
      telemetry::export_topic(r, std::cout);
      std::cout.flush();
      if (!std::cout) throw telemetry::TelemetryError("error writing the export to standard output");
    }
    return 0;
  } catch (const ConfigError& e) {
    std::fprintf(stderr, "lmt-telemetry %s: %s\n%s", verb.c_str(), e.what(), cli.usage().c_str());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "lmt-telemetry %s: %s\n", verb.c_str(), e.what());
    return 1;
  }
}

}  // namespace

int main(int argc, char** argv) {
  if (argc >= 2 && (std::strcmp(argv[1], "export") == 0 || std::strcmp(argv[1], "info") == 0)) return tool(argv[1], argc, argv);
  service::ShutdownSignal shutdown;  // first: blocks the signals for every later thread
  return service::run_main(
      "lmt-telemetry",
      "The telemetry logger: records every topic of idl/lmt.idl on the domain into SQLite, one table per topic.\n"
      "  lmt-telemetry export --db F --topic NAME [--from UTC] [--to UTC] --format csv|jsonl [--out FILE]\n"
      "  lmt-telemetry info --db F",
      {{"db", "FILE", "record into this file, carrying on in it across restarts"},
       {"dir", "DIR", "record into a new file per run in this directory (lmt-<UTC>-<pid>-NNN.db)"},
       {"rotate-mb", "N", "start the next file once the current one reaches N MiB (default 0: never)"}},
      argc, argv, [&](const CommandLine& cli, const service::DaemonOptions& o) {
        telemetry::RecorderConfig rc;
        const auto db = cli.str("db"), dir = cli.str("dir");
        if (db.has_value() == dir.has_value()) throw ConfigError("give exactly one of --db FILE or --dir DIR");
        if (db) rc.file = *db;
        if (dir) {
          if (!fs::is_directory(*dir)) throw ConfigError("--dir: " + *dir + " is not a directory");
          rc.dir = *dir;
        }
        rc.rotate_bytes = static_cast<std::uint64_t>(cli.number("rotate-mb", Range::closed(0, 1e6), 0) * 1024 * 1024);
        try {
          TelemetryDaemon d(o, rc, shutdown);
          return d.run();
        } catch (const telemetry::TelemetryError& e) {
          spdlog::critical("{}: recording stopped", e.what());
          return 1;
        }
      });
}
