// lmt-telemetry's recorder as a component (service/component.hpp): records every topic of
// idl/lmt.idl on its domain into SQLite (one table per topic, common/telemetry).
#include <spdlog/spdlog.h>

#include <cstdio>
#include <memory>
#include <optional>
#include <thread>
#include <unordered_map>

#include <unistd.h>

#include "dds/dds.hpp"
#include "dds/qos.hpp"
#include "lmt.h"
#include "bus/bus.hpp"
#include "bus/codec.hpp"
#include "service/daemon.hpp"
#include "services/telemetry/component.hpp"
#include "service/notify.hpp"
#include "service/events.hpp"
#include "telemetry/database.hpp"
#include "telemetry/health.hpp"
#include "telemetry/retention.hpp"
#include "util/clock.hpp"
#include "util/time.hpp"

using namespace lmt;
namespace fs = std::filesystem;

namespace {

constexpr auto kDrainPeriod = std::chrono::milliseconds(5);

/// The recorder's name on the bus (RecorderHealth's key): lmt-telemetry@<host>.
std::string recorder_name() {
  char host[256] = {0};
  if (::gethostname(host, sizeof host - 1) != 0 || host[0] == '\0') std::snprintf(host, sizeof host, "host");
  return std::string("lmt-telemetry@") + host;
}

/// Bytes available to an unprivileged writer on the file system of `p` (0 if unknown).
std::uint64_t disk_free(const fs::path& p) {
  std::error_code ec;
  const auto sp = fs::space(p.parent_path().empty() ? fs::path(".") : p.parent_path(), ec);
  return ec ? 0 : sp.available;
}

// Records every topic; publishes its own health (RecorderHealth, 1 Hz and on each change) and an
// Event on each change of state; a recording that cannot go on is said (Event, health) before
// the daemon exits with status 1.
class TelemetryDaemon final : public service::Component {
 public:
  TelemetryDaemon(const service::DaemonOptions& o, const telemetry::RecorderConfig& rc,
                  const telemetry::RecordingLimits& limits, service::ShutdownSignal& shutdown)
      : opts_(o),
        shutdown_(shutdown),
        bus_(o.domain, false),
        clock_(Clock::Source::sim),
        events_(bus_, "lmt-telemetry", o.mount_id, clock_),
        health_writer_(bus_.participant, bus_.recorder_health(), dds::qos::recorder_health()),
        name_(recorder_name()),
        monitor_(limits.min_free_bytes),
        guard_(bus_.participant),
        waitset_(bus_.participant) {
    waitset_.attach(guard_, 0);
    for (const auto& t : telemetry::topics()) {
      auto s = std::make_unique<Subscription>(bus_, t);
      waitset_.attach(s->ready, static_cast<dds_attach_t>(subs_.size() + 1));
      subs_.push_back(std::move(s));
    }
    shutdown_.on_signal([this] { guard_.trigger(); }, this);
    try {
      recorder_.emplace(rc, meta(o));
    } catch (const telemetry::TelemetryError& e) {
      open_error_ = e.what();  // said on the bus by run(), then exit 1
    }
  }
  ~TelemetryDaemon() override { shutdown_.on_signal(nullptr, this); }

  void activate() override {
    if (!recorder_) return;  // run() says why, and the process exits with status 1
    spdlog::info("lmt-telemetry ready: domain {}, {} topics, recording into {} (health as {})", opts_.domain,
                 subs_.size(), recorder_->file().string(), name_);
    notify_.ready();
  }

  int run() override {
    if (!recorder_) return stop_recording(open_error_);
    std::int64_t next_health = 0;
    try {
      while (!shutdown_.stop_requested()) {
        waitset_.wait(std::chrono::milliseconds(100));
        notify_.alive();
        drain();
        recorder_->flush_if_due();
        log_matches();
        if (Clock::monotonic_ns() >= next_health) {
          check_health();
          next_health = Clock::monotonic_ns() + kHealthPeriodNs;
        }
        events_.flush();
        // At most one drain per kDrainPeriod: the readers keep everything (keep-all), so the
        // samples wait in their caches, and acknowledged, while this thread sleeps. Woken by every
        // sample, it cost a context switch per sample on the loop's cores (tests/bench/README.md);
        // paced, a record lags by at most this period more.
        std::this_thread::sleep_for(kDrainPeriod);
      }
      drain();  // what arrived before the signal
      recorder_->flush();
    } catch (const telemetry::TelemetryError& e) {
      return stop_recording(e.what());
    }
    return 0;
  }

  void deactivate() override {
    if (!recorder_) return;  // stopped on an error: stop_recording said it all
    std::string rows, files;
    for (const auto& f : recorder_->files()) files += (files.empty() ? "" : ", ") + f.string();
    for (const auto& s : subs_) rows += fmt::format("{}{} {}", rows.empty() ? "" : ", ", s->schema.name, recorder_->rows(s->schema.name));
    spdlog::info("lmt-telemetry stopped: {} rows ({}); {} seq gaps, {} seq numbers skipped (for a command topic: "
                 "states not answered); {} samples already in the file not recorded again; {} rotated files "
                 "deleted by retention; files: {}",
                 recorder_->rows_total(), rows, recorder_->gap_count(), recorder_->missing(), recorder_->duplicates(),
                 recorder_->files_deleted(), files);
    monitor_.shutdown();
    publish_health();
    health_writer_.wait_for_acks(std::chrono::seconds(1));
  }

 private:
  static constexpr std::int64_t kHealthPeriodNs = 1'000'000'000;

  void raise(const telemetry::Alarm& a) {
    events_.publish(static_cast<lmt_EventSeverity>(a.severity), a.code, a.text);
  }

  void check_health() {
    const auto alarm = monitor_.update(*recorder_, disk_free(recorder_->file()), Clock::monotonic_ns(),
                                       Clock::wall_now(), newest_written_ns_);
    if (alarm) raise(*alarm);
    publish_health();
  }

  /// Recording cannot go on: commits what it holds if it can, says so (Event, health), and waits
  /// (at most a few seconds) for the readers to have it before the daemon exits with status 1.
  int stop_recording(const std::string& why) {
    spdlog::critical("{}: recording stopped", why);
    if (recorder_) {
      try {
        recorder_->flush();
      } catch (const std::exception& e) {
        spdlog::error("telemetry: the open transaction could not be committed either: {}", e.what());
      }
    }
    // At start-up nobody else may be matched yet (the one reader matched at once is the
    // recorder's own): give discovery a moment, so the news reaches the readers on the domain.
    const std::int64_t until = Clock::monotonic_ns() + 2'000'000'000;
    while (events_.matched() <= 1 && Clock::monotonic_ns() < until && !shutdown_.stop_requested())
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    if (const auto alarm = monitor_.stopped(why, recorder_ ? &*recorder_ : nullptr)) raise(*alarm);
    publish_health();
    events_.wait_for_acks(std::chrono::seconds(2));
    health_writer_.wait_for_acks(std::chrono::seconds(2));
    recorder_.reset();  // before the exit status: its own last commit attempt is logged, not thrown
    return 1;
  }

  void publish_health() {
    telemetry::Health h = monitor_.health();
    h.name = name_;
    h.t_ns = clock_.started() ? clock_.now() : Clock::wall_now();
    lmt_RecorderHealth s;
    bus::encode(h, s);
    health_writer_.write(s);
  }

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
    Subscription(const bus::Bus& bus, const telemetry::TopicSchema& t)
        : schema(t),
          listener(incompatible_qos_logger(t.name)),
          reader(bus.participant, bus.untyped(*t.descriptor, t.name), dds::qos::recording(t.name), &listener),
          ready(reader) {}
    const telemetry::TopicSchema& schema;
    dds::Listener listener;
    dds::Reader<void> reader;
    dds::ReadCondition ready;
    std::uint32_t matched = 0;
    /// The GUID of the writer of a sample (its row's _writer), looked up once per writer: at
    /// most kWritersKept are remembered (a flood of writers costs look-ups, not memory).
    const std::string& writer(dds_instance_handle_t publication) {
      static constexpr std::size_t kWritersKept = 1024;
      const auto it = writers.find(publication);
      if (it != writers.end()) return it->second;
      if (writers.size() >= kWritersKept) writers.clear();
      return writers.emplace(publication, dds::writer_guid(reader.handle(), publication)).first->second;
    }
    std::unordered_map<dds_instance_handle_t, std::string> writers;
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
    for (auto& s : subs_) {
      const bool sim_clock = s->schema.name == "SimClock";
      s->reader.take_each_with_info([&](const void* sample, const dds_sample_info_t& info) {
        if (sim_clock) clock_.set_sim_time(static_cast<const lmt_SimClock*>(sample)->t_ns);  // the Events' time
        newest_written_ns_ = std::max<std::int64_t>(newest_written_ns_, info.source_timestamp);
        recorder_->write(s->schema, sample, s->writer(info.publication_handle));
      });
    }
  }

  service::DaemonOptions opts_;
  service::ShutdownSignal& shutdown_;
  bus::Bus bus_;  ///< one participant: the recorder's voice (its Events and RecorderHealth) and its ears
  Clock clock_;
  service::EventPort events_;
  dds::Writer<lmt_RecorderHealth> health_writer_;
  std::string name_;
  telemetry::HealthMonitor monitor_;
  dds::GuardCondition guard_;
  dds::WaitSet waitset_;
  std::vector<std::unique_ptr<Subscription>> subs_;
  service::Notifier::Part notify_{"lmt-telemetry"};  ///< systemd: READY=1, WATCHDOG=1 from the loop
  std::optional<telemetry::Recorder> recorder_;
  std::string open_error_;
  std::int64_t newest_written_ns_ = 0;  ///< wall time the newest recorded sample was written (source timestamp)
};

}  // namespace

service::ComponentSpec lmt::daemons::recorder_component() {
  return {
      "lmt-telemetry",
      "The telemetry logger: records every topic of idl/lmt.idl on the domain into SQLite, one table per topic.\n"
      "  lmt-telemetry export --db F --topic NAME [--from UTC] [--to UTC] --format csv|jsonl [--out FILE]\n"
      "  lmt-telemetry info --db F",
      {{"db", "FILE", "record into this file, carrying on in it across restarts"},
       {"dir", "DIR", "record into a new file per run in this directory (lmt-<UTC>-<pid>-NNN.db)"},
       {"rotate-mb", "N", "close the file once it reaches N MiB (fractions allowed) and start the next (default 0: never)"},
       {"keep-gib", "G", "retention: keep at most G GiB of rotated files, deleting the oldest (default 0: keep all; "
                         "needs --rotate-mb, and G >= one file)"},
       {"min-free-mb", "M", "below M MiB free on the record's file system: DEGRADED and an ERROR Event disk_low "
                            "(default 1024; 0: not checked)"}},
      [](const CommandLine& cli, const service::DaemonOptions& o,
         service::ShutdownSignal& shutdown) -> std::unique_ptr<service::Component> {
        telemetry::RecorderConfig rc;
        const auto db = cli.str("db"), dir = cli.str("dir");
        if (db.has_value() == dir.has_value()) throw ConfigError("give exactly one of --db FILE or --dir DIR");
        if (db) rc.file = *db;
        if (dir) {
          if (!fs::is_directory(*dir)) throw ConfigError("--dir: " + *dir + " is not a directory");
          rc.dir = *dir;
        }
        const auto limits = telemetry::recording_limits(
            cli.number("rotate-mb", Range::closed(0, telemetry::kMaxRotateMb), 0),
            cli.number("keep-gib", Range::closed(0, telemetry::kMaxKeepGib), 0),
            cli.number("min-free-mb", Range::closed(0, telemetry::kMaxMinFreeMb), telemetry::kDefaultMinFreeMb));
        rc.rotate_bytes = limits.rotate_bytes;
        rc.keep_bytes = limits.keep_bytes;
        return std::make_unique<TelemetryDaemon>(o, rc, limits, shutdown);
      }};
}
