#include "service/component.hpp"

#include <signal.h>
#include <spdlog/spdlog.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cstdio>
#include <cstdlib>
#include <mutex>
#include <thread>

#include "dds/dds.hpp"
#include "dds/security.hpp"
#include "service/colocation.hpp"
#include "service/inlet.hpp"
#include "service/notify.hpp"
#include "util/log.hpp"

namespace lmt::service {

namespace {

/// PLANT_ARGS for lmt-plant: how a part's command line is named in the runner's
/// usage.
std::string part_words(const std::string& program) {
  std::string s = program.rfind("lmt-", 0) == 0 ? program.substr(4) : program;
  for (char& c : s) c = c == '-' ? '_' : static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  return s + "_ARGS";
}

std::string process_usage(const std::string& process, const std::vector<ComponentSpec>& parts, std::size_t required) {
  std::string line = "usage: " + process;
  for (std::size_t i = 0; i < parts.size(); ++i) {
    const std::string word = (i > 0 ? "-- " : "") + part_words(parts[i].program);
    line += i < required ? " " + word : " [" + word;
  }
  line += std::string(parts.size() - required, ']') + "\n";
  line += "  runs";
  for (std::size_t i = 0; i < parts.size(); ++i)
    line += (i == 0                  ? " "
             : i + 1 == parts.size() ? " and "
                                     : ", ") +
            std::string(i < required ? "" : "(when given) ") + parts[i].program;
  line +=
      " in one process;\n  each part takes that daemon's flags (see its "
      "--help); secured, the parts share one\n"
      "  --keystore and authenticate as one --identity (default drive)\n";
  return line;
}

/// One part of the process: its command line and what was made of it.
struct Part {
  const ComponentSpec* spec = nullptr;
  std::vector<std::string> args;  ///< without argv[0]
  std::optional<CommandLine> cli;
  DaemonOptions opts;
  std::unique_ptr<Component> component;
};

/// Whether the parts hold whole loops only: every plant's mount has its axis and mirror
/// controllers here, and every controller its plant (lmt-drive, one mount or several).
bool holds_whole_loops(const std::vector<Part>& parts) {
  const auto has = [&](const char* program, const std::string& mount) {
    return std::any_of(parts.begin(), parts.end(),
                       [&](const Part& p) { return p.spec->program == program && p.opts.mount_id == mount; });
  };
  bool any = false;
  for (const auto& p : parts) {
    const std::string& prog = p.spec->program;
    if (prog != "lmt-plant" && prog != "lmt-axis-controller" && prog != "lmt-mirror-controller") continue;
    any = true;
    const std::string& m = p.opts.mount_id;
    if (!has("lmt-plant", m) || !has("lmt-axis-controller", m) || !has("lmt-mirror-controller", m)) return false;
  }
  return any;
}

}  // namespace

int run_components(const std::string& process, const std::vector<ComponentSpec>& specs, std::size_t required, int argc,
                   char** argv) {
  ShutdownSignal shutdown;  // first: blocks the signals for every later thread
  const bool several = specs.size() > 1;
  const std::string usage = several ? process_usage(process, specs, required) : std::string();

  // The command lines, split at `--` when the process has several parts.
  std::vector<Part> parts(1);
  parts.front().spec = &specs.front();
  for (int i = 1; i < argc; ++i) {
    const std::string word = argv[i];
    if (several && parts.size() == 1 && (word == "--help" || word == "-h")) {  // a later part's: its own usage
      std::fputs(usage.c_str(), stdout);
      return 0;
    }
    if (several && word == "--") {
      if (parts.size() == specs.size()) {
        std::fprintf(stderr, "%s: at most %zu parts (%s)\n%s", process.c_str(), specs.size(),
                     part_words(specs.back().program).c_str(), usage.c_str());
        return 2;
      }
      const ComponentSpec* next = &specs[parts.size()];
      parts.emplace_back().spec = next;
      continue;
    }
    parts.back().args.push_back(word);
  }
  if (parts.size() < required) {
    std::fprintf(stderr, "%s: no %s part (each part's flags after a --)\n%s", process.c_str(),
                 part_words(specs[parts.size()].program).c_str(), usage.c_str());
    return 2;
  }

  // Configure: every part's flags read and checked before any part is made.
  try {
    if (several) {
      // One process, one DDS Security identity: `drive` unless every part names
      // the same other one.
      std::vector<ColocatedPart> lines;
      for (const auto& p : parts) lines.push_back({p.spec->program, p.args});
      const char* ks = std::getenv("LMT_KEYSTORE");
      const char* id = std::getenv("LMT_IDENTITY");
      if (const auto identity = colocated_identity(lines, ks ? ks : "", id ? id : ""))
        for (auto& p : parts)
          if (!flag_value(p.args, "--identity")) p.args.insert(p.args.end(), {"--identity", *identity});
    }
  } catch (const ConfigError& e) {
    std::fprintf(stderr, "%s: %s\n%s", process.c_str(), e.what(), usage.c_str());
    return 2;
  }
  int verbose = spdlog::level::off;
  std::string log_level = "info";
  for (auto& p : parts) {
    auto flags = common_flags();
    flags.insert(flags.end(), p.spec->flags.begin(), p.spec->flags.end());
    p.cli.emplace(p.spec->program, p.spec->summary, flags);
    try {
      std::vector<char*> words{const_cast<char*>(p.spec->program.c_str())};
      for (auto& a : p.args) words.push_back(a.data());
      if (!p.cli->parse_flags(static_cast<int>(words.size()), words.data())) return 0;  // --help
      p.opts = read_common(*p.cli, p.spec->program);
      const int level = log_level_from(p.opts.log_level);
      if (level < verbose) {
        verbose = level;
        log_level = p.opts.log_level;
      }
    } catch (const std::exception& e) {
      std::fprintf(stderr, "%s: %s\n%s", p.spec->program.c_str(), e.what(), p.cli->usage().c_str());
      return 2;
    }
  }
  // One logger for the process, at the most verbose level a part asks for.
  setup_logging(process, log_level);
  const auto destroy = [&parts] {
    for (auto it = parts.rbegin(); it != parts.rend(); ++it) it->component.reset();
  };
  try {
    // Before any participant: Cyclone's receive thread and DDS Security are the
    // process's.
    if (std::any_of(parts.begin(), parts.end(), [](const Part& p) { return p.opts.realtime.receive_thread; }))
      dds::use_realtime_receive_thread();
    for (const auto& p : parts)
      if (p.opts.keystore) dds::use_security(*p.opts.keystore, p.opts.identity);
    // A process that holds its mounts' whole loops: the loop's samples reach the loop's readers
    // inside their writes, and only the recorder and the clients outside the process read them,
    // so the loop streams go out in batches (service::Outlet), the rest at once.
    if (holds_whole_loops(parts)) {
      dds::use_write_batching();
      spdlog::info("{}: each mount's loop is in this process: its streams go to other processes every {} writes",
                   process, kLoopBatchWrites);
    }
  } catch (const std::exception& e) {
    spdlog::error("{}", e.what());
    return dynamic_cast<const ConfigError*>(&e) ? 2 : 1;
  }
  for (auto& p : parts) {
    // In a process of several parts, each message names its part.
    const std::string who = several ? p.spec->program + ": " : std::string();
    try {
      p.component = p.spec->configure(*p.cli, p.opts, shutdown);
    } catch (const std::exception& e) {
      spdlog::error("{}{}", who, e.what());
      destroy();
      return dynamic_cast<const ConfigError*>(&e) ? 2 : 1;
    }
  }

  // Activate every part, then run each until stopped; the first to fail stops
  // the others.
  Notifier::process().expect(static_cast<int>(parts.size()));  // systemd: READY=1 once all are ready
  std::mutex mutex;
  int status = 0;
  const auto run = [&](Part& p) {
    const std::string who = several ? p.spec->program + ": " : std::string();
    int st = 1;
    try {
      p.component->activate();
      st = p.component->run();
    } catch (const std::exception& e) {
      spdlog::error("{}{}", who, e.what());
      st = dynamic_cast<const ConfigError*>(&e) ? 2 : 1;
    }
    try {
      p.component->deactivate();
    } catch (const std::exception& e) {
      spdlog::error("{}stopping: {}", who, e.what());
      if (st == 0) st = 1;
    }
    if (st == 0) return;
    std::lock_guard lock(mutex);
    if (status != 0) return;
    status = st;
    if (several) {
      spdlog::error("{}: {} ended with status {}; stopping the others", process, p.spec->program, st);
      ::kill(::getpid(), SIGTERM);  // the shutdown thread stops the others
    }
  };
  if (!several) {
    run(parts.front());
  } else {
    std::vector<std::thread> threads;
    for (auto& p : parts) threads.emplace_back(run, std::ref(p));
    for (auto& t : threads) t.join();
  }
  destroy();
  return status;
}

namespace {

std::string named_usage(const std::string& process, const std::vector<ComponentKind>& kinds) {
  std::string names;
  for (const auto& k : kinds) names += (names.empty() ? "" : ", ") + k.name;
  return "usage: " + process + " NAME ARGS [-- NAME ARGS ...]\n  runs the named components in one process (at most " +
         std::to_string(Notifier::kMaxParts) + "); NAME is one of " + names +
         ";\n  each part takes that daemon's flags (see its --help); secured, the parts authenticate as one "
         "--identity\n";
}

}  // namespace

int run_named_components(const std::string& process, const std::vector<ComponentKind>& kinds, int argc, char** argv) {
  const auto refuse = [&](const std::string& why) {
    std::fprintf(stderr, "%s: %s\n%s", process.c_str(), why.c_str(), named_usage(process, kinds).c_str());
    return 2;
  };
  std::vector<ComponentSpec> specs;
  std::vector<char*> rest{argv[0]};
  static char separator[] = "--";
  bool want_name = true;
  for (int i = 1; i < argc; ++i) {
    const std::string word = argv[i];
    if (want_name) {
      if (word == "--help" || word == "-h") {
        std::fputs(named_usage(process, kinds).c_str(), stdout);
        return 0;
      }
      const auto k = std::find_if(kinds.begin(), kinds.end(), [&](const ComponentKind& c) { return c.name == word; });
      if (k == kinds.end())
        return refuse("part " + std::to_string(specs.size() + 1) + ": '" + word + "' is not a component");
      if (specs.size() == static_cast<std::size_t>(Notifier::kMaxParts))
        return refuse("at most " + std::to_string(Notifier::kMaxParts) + " parts");
      specs.push_back(k->make());
      if (specs.size() > 1) rest.push_back(separator);
      want_name = false;
      continue;
    }
    if (word == "--")
      want_name = true;
    else
      rest.push_back(argv[i]);
  }
  if (specs.empty()) return refuse("no component named");
  if (want_name) return refuse("a -- with no component after it");
  return run_components(process, specs, specs.size(), static_cast<int>(rest.size()), rest.data());
}

}  // namespace lmt::service
