// lmt-drive: the plant and its controllers co-located in one process, as a drive and its
// controllers on one real-time host (issue 11):
//
//   lmt-drive PLANT_ARGS -- AXIS_CONTROLLER_ARGS [-- MIRROR_CONTROLLER_ARGS]
//
// Each part is that daemon's own command line (lmt-plant, lmt-axis-controller,
// lmt-mirror-controller; the same flags, --domain and --mode in each), run on its own thread.
// They talk on the same topics as apart; Cyclone delivers between them within the process, on
// the writer's thread: the plant's dds_write of a state runs the controller's answer (its
// data-available listener) and the answer's write the plant's listener (service::LoopGuard
// keeps that from recursing or deadlocking). SIGTERM / SIGINT stop all of them; when one ends
// with an error the others are stopped too, and the exit status is the first non-zero one.
// Secured (--keystore in the parts), the process authenticates as one identity, `drive` unless
// the parts name another: the parts must agree on --keystore and --identity.
#include <signal.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <functional>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "service/colocation.hpp"
#include "service/entries.hpp"
#include "service/notify.hpp"
#include "util/config.hpp"

using namespace lmt;

namespace {

constexpr const char* kUsage =
    "usage: lmt-drive PLANT_ARGS -- AXIS_CONTROLLER_ARGS [-- MIRROR_CONTROLLER_ARGS]\n"
    "  runs lmt-plant, lmt-axis-controller and (when given) lmt-mirror-controller in one process;\n"
    "  each part takes that daemon's flags (see its --help); secured, the parts share one --keystore\n"
    "  and authenticate as one --identity (default drive)\n";

struct Part {
  const char* program;
  int (*entry)(int, char**, service::ShutdownSignal&);
  std::vector<char*> argv;  ///< argv[0] is the program's name
};

}  // namespace

int main(int argc, char** argv) {
  service::ShutdownSignal shutdown;  // first: blocks the signals for every later thread
  static char plant[] = "lmt-plant", axis[] = "lmt-axis-controller", mirror[] = "lmt-mirror-controller";
  std::vector<Part> parts{{plant, daemons::plant_main, {plant}}};
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--help") == 0 || std::strcmp(argv[i], "-h") == 0) {
      std::fputs(kUsage, stdout);
      return 0;
    }
    if (std::strcmp(argv[i], "--") == 0) {
      if (parts.size() == 3) {
        std::fprintf(stderr, "lmt-drive: at most three parts (plant, axis controller, mirror controller)\n%s", kUsage);
        return 2;
      }
      if (parts.size() == 1) parts.push_back({axis, daemons::axis_controller_main, {axis}});
      else parts.push_back({mirror, daemons::mirror_controller_main, {mirror}});
      continue;
    }
    parts.back().argv.push_back(argv[i]);
  }
  if (parts.size() < 2) {
    std::fprintf(stderr, "lmt-drive: no axis controller part (PLANT_ARGS -- AXIS_CONTROLLER_ARGS)\n%s", kUsage);
    return 2;
  }
  // One process, one DDS Security identity (service/colocation.hpp): `drive` unless every part
  // names the same other one.
  std::vector<std::string> storage;  // the added flags' words, alive as long as the parts' argv
  storage.reserve(2 * parts.size());
  try {
    std::vector<service::ColocatedPart> lines;
    for (const auto& p : parts) lines.push_back({p.program, {p.argv.begin() + 1, p.argv.end()}});
    const char* ks = std::getenv("LMT_KEYSTORE");
    const char* id = std::getenv("LMT_IDENTITY");
    if (const auto identity = service::colocated_identity(lines, ks ? ks : "", id ? id : "")) {
      for (std::size_t i = 0; i < parts.size(); ++i) {
        if (service::flag_value(lines[i].args, "--identity")) continue;
        storage.push_back("--identity");
        parts[i].argv.push_back(storage.back().data());
        storage.push_back(*identity);
        parts[i].argv.push_back(storage.back().data());
      }
    }
  } catch (const ConfigError& e) {
    std::fprintf(stderr, "lmt-drive: %s\n%s", e.what(), kUsage);
    return 2;
  }
  service::Notifier::process().expect(static_cast<int>(parts.size()));  // systemd: READY=1 once all are ready
  std::mutex mutex;
  int status = 0;
  std::vector<std::thread> threads;
  for (auto& p : parts) {
    p.argv.push_back(nullptr);
    threads.emplace_back([&, &p = p] {
      const int st = p.entry(static_cast<int>(p.argv.size()) - 1, p.argv.data(), shutdown);
      std::lock_guard lock(mutex);
      if (st != 0 && status == 0) {
        status = st;
        std::fprintf(stderr, "lmt-drive: %s ended with status %d; stopping the others\n", p.program, st);
        ::kill(::getpid(), SIGTERM);  // the shutdown thread stops the others
      }
    });
  }
  for (auto& t : threads) t.join();
  return status;
}
