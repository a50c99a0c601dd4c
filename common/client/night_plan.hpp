#pragma once
// A night plan: a timeline of operator commands run against the live stack by `lmtctl plan FILE`
// (services/lmtctl), what lmt-sim runs from a scenario's "commands" (config/scenario.hpp), with
// steps that wait for the previous one and pauses of their own. Transport-free: NightPlanRun is
// told the time, each ack of its commands and the mount's state, and says what to send next, what
// to print and how the plan stands (bus::PlanState, which lmtctl publishes and lmt-web shows).
//
// The file is a JSON object {"name": ..., "commands": [STEP, ...]} or the array of steps alone.
// A STEP is {"name", "args"} (name: an operator command, or "wait") with one of
//   "t_s": T          sent T s after the plan started (a scenario's timeline), in time order;
//   "after": "previous"  sent when the previous step ended COMPLETE, "delay_s" later (default 0).
// A first step with neither starts at once. "wait" takes "duration_s" (its args): the plan pauses.
// A step ends with its command's final ack; a timed step whose command a later step of the plan
// superseded (the ack's reason names that step's command) ended as planned. A command without a
// final ack within the ack timeout beyond its last ack and announced duration stops the plan.
//
// The plan stops, saying where and why, when a step's command is REJECTED, FAILED, TIMEOUT or
// SUPERSEDED by a command that is not the plan's, and when the mount is in FAULT or its
// emergency stop is latched. It is aborted (SIGINT/SIGTERM) and then sends nothing more: the
// mount is left as it is (a track goes on), as lmtctl says.
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "bus/types.hpp"
#include "client/command.hpp"
#include "util/config.hpp"
#include "util/time.hpp"

namespace lmt::client {

struct NightPlanStep {
  enum class Start { at_time, after_previous };
  Start start = Start::after_previous;
  double t_s = 0;      ///< at_time: s from the plan's start
  double delay_s = 0;  ///< after_previous: s after the previous step's COMPLETE
  std::string name;    ///< an OperatorCommand name, or "wait"
  OJson args = OJson::object();
  double wait_s = 0;  ///< "wait": how long
  /// The step as lmtctl would write it: "track Vega", "slew az 120 alt 45", "wait 30 s".
  std::string text() const;
};

struct NightPlan {
  std::string name;  ///< "name", else the file's base name
  std::vector<NightPlanStep> steps;
  /// Parses and checks a plan; ConfigError naming the step's field ("commands[3].t_s: ...") and
  /// what is allowed. At most kMaxSteps steps; a plan's times and pauses at most 24 h each.
  static NightPlan from_json(const OJson& j, const std::string& name);
  static NightPlan load(const std::string& path);
  static constexpr std::size_t kMaxSteps = 1000;
};

/// Each step's arguments checked as its owner will check them where that needs no configuration
/// of the mount (service/operator_args: the argument-less commands, controller, gains, guide,
/// jog, pointing-load, ack_alarm, track against the default catalogue); ConfigError naming the
/// step ("plan step 3 (track Nosuchstar): ..."). slew, offset and mirror focal-length depend on
/// the mount's limits: their owners check them when sent.
void check_plan_arguments(const NightPlan& plan);

class NightPlanRun {
 public:
  /// What the run wants done now.
  struct Action {
    std::optional<std::size_t> send;  ///< send step `send` (0-based) now
    std::vector<std::string> lines;   ///< progress to print, a line each
    bool changed = false;             ///< the PlanState changed: publish it now
  };
  /// `ack_timeout_s`: how long a step's command may go without an ack beyond its announced
  /// duration before the plan stops (lmtctl's --timeout).
  NightPlanRun(NightPlan plan, std::string mount_id, std::string run_id, std::string operator_name,
               double ack_timeout_s = 5);

  /// Advances to `now_ns` (monotonic): starts the step that is due. Call it often (every 0.1 s).
  Action tick(std::int64_t now_ns);
  /// Step `step` was sent under `command_id`.
  void sent(std::size_t step, const std::string& command_id, std::int64_t now_ns);
  /// An ack of one of the plan's commands (poll()'s answers).
  Action ack(const bus::CommandAck& a, std::int64_t now_ns);
  /// Each status of the mount: going into FAULT, or its estop latching, stops the plan (not the
  /// plan's own estop step, until its own reset).
  Action status(const bus::ControllerStatus& s, std::int64_t now_ns);
  /// SIGINT/SIGTERM: nothing more is sent.
  Action abort(std::int64_t now_ns);
  /// A step could not be sent (no owner matched, a field too long): the plan stops.
  Action fail(std::size_t step, const std::string& why, std::int64_t now_ns);

  bool done() const { return state_.state != bus::PlanRunState::running; }
  /// Stopped because a command's final answer did not come in time.
  bool timed_out() const { return timed_out_; }
  /// The plan as published (t_ns left to the caller: the stack's clock).
  const bus::PlanState& state() const { return state_; }
  /// s until the plan is expected to end: the times, delays and pauses still to come and the
  /// announced ETA of the step running; the motions of steps not yet sent are not known, so it
  /// is a lower bound (< 0 before the plan starts).
  double eta_s(std::int64_t now_ns) const;
  const NightPlan& plan() const { return plan_; }

 private:
  struct Sent {
    std::string id;
    std::size_t step = 0;
    bool final = false;
    std::int64_t heard_ns = 0;  ///< sent, or its latest ack
    double expected_s = 0;      ///< its latest announced duration
  };
  std::string where(std::size_t step) const;  ///< "step 3/7 (track Vega)"
  Action stop(bus::PlanRunState how, const std::string& reason, std::int64_t now_ns);
  Action finish_step(std::size_t step, std::int64_t now_ns);
  Action begin(std::size_t step, std::int64_t now_ns);

  NightPlan plan_;
  double ack_timeout_s_;
  bool timed_out_ = false;
  bus::PlanState state_;
  std::int64_t start_ns_ = -1;
  std::size_t next_ = 0;                  ///< the next step not started
  std::int64_t previous_done_ns_ = -1;    ///< when the last step ended COMPLETE
  std::optional<std::int64_t> pause_end_ns_;  ///< a "wait" step's end
  std::vector<Sent> sent_;
  std::optional<bool> last_bad_;          ///< the last status's FAULT or estop (none: no status yet)
};

}  // namespace lmt::client
