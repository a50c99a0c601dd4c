#pragma once
// A daemon as a component, and the one runner that assembles components into a process.
//
// Each loop daemon (the plant, the axis and mirror controllers, the ephemeris, the recorder) is a
// class in a library with one lifecycle, after ros2_control's managed nodes and ts_salobj's
// BaseCsc:
//
//   configure   the constructor, from its command line: configuration read and checked, DDS
//               entities made; anything wrong throws (ConfigError: exit status 2) before any
//               part of the process has been activated
//   activate    once every part of the process is configured: "ready" logged, READY=1
//   run         steps (the plant) or answers (the others) until stopped (SIGTERM / SIGINT) or
//               the run's end; returns the exit status
//   deactivate  the orderly stop's last acts: final status, disposed commands, saved state, the
//               summary in the log
//
// run_components is every loop daemon's main(): lmt-plant is {plant}, lmt-drive is {plant, axis
// controller, mirror controller}, lmt-run whatever its command line names. Several parts take
// their command lines separated by `--` (PART_ARGS -- PART_ARGS ...), run each on its own
// thread, share one DDS Security identity (service/colocation.hpp) and stop together: when one
// ends with a non-zero status the others are stopped, and the exit status is the first non-zero
// one. The process logs through one logger named after it, at the most verbose level a part asks.
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "service/daemon.hpp"

namespace lmt::service {

class Component {
 public:
  virtual ~Component() = default;
  /// The part's loop may start: logs that it is ready and tells systemd (Notifier::Part::ready).
  virtual void activate() = 0;
  /// The loop, on the runner's thread for this part, until shutdown or the run's end: the status.
  virtual int run() = 0;
  /// After run() returned (or threw): the orderly stop's last acts.
  virtual void deactivate() = 0;
};

/// How a component is made: its program name (lmt-plant; its default identity "plant"), the
/// usage's summary, its flags beyond common_flags(), and its configure step.
struct ComponentSpec {
  using Configure =
      std::function<std::unique_ptr<Component>(const CommandLine&, const DaemonOptions&, ShutdownSignal&)>;
  std::string program;
  std::string summary;
  std::vector<CommandLine::Flag> flags;
  Configure configure;
};

/// The runner: `process` (its name in messages and the log), the parts it may hold in order, of
/// which the first `required` must be given. Constructs the ShutdownSignal (call it first in
/// main(), before any other thread). Bad flags or configuration in any part: status 2, nothing
/// activated; every part's flags are read before any part is made.
int run_components(const std::string& process, const std::vector<ComponentSpec>& parts, std::size_t required,
                   int argc, char** argv);

/// A component by the name a command line gives it (lmt-run: plant, ephemeris, ...).
struct ComponentKind {
  std::string name;
  ComponentSpec (*make)();
};

/// The runner with the parts named on the command line, `NAME ARGS [-- NAME ARGS ...]`, each
/// NAME one of `kinds` (lmt-run): at most Notifier::kMaxParts parts; an unknown name, no name,
/// or a `--` with none after it is refused with status 2, naming the part.
int run_named_components(const std::string& process, const std::vector<ComponentKind>& kinds, int argc, char** argv);

}  // namespace lmt::service
