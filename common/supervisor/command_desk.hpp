#pragma once
// Operator commands on the owner's side, without transport, in Rubin's acknowledgement model
// (docs/ARCHITECTURE.md §4): every command has a unique id; its owner answers ACCEPTED then COMPLETE, or
// REJECTED / FAILED with a reason a person can act on; a long command IN_PROGRESS with its expected
// duration (again when re-planned), then COMPLETE, FAILED or SUPERSEDED (a newer motion took over). A handler validates everything before it
// changes anything, so a rejected command changes nothing. One handler per command name, in the
// ts_salobj style (do_<command>). service::CommandPort carries it on DDS; lmt-sim feeds it a
// scenario's timeline.
//
// Every ack names the command's sender, so a client takes as its own only the acks of (its id,
// itself). An id already seen -- from anyone -- is refused, and that refusal goes to the sender
// who reused it: the first sender's command goes on and is answered as if nothing happened.
// The ids seen are remembered for kRememberFor_ns and at most kRememberedIds of them; a long
// command stays remembered until its final answer.
#include <cstddef>
#include <cstdint>
#include <deque>
#include <functional>
#include <map>
#include <string>
#include <unordered_map>

#include "util/clock.hpp"
#include "util/config.hpp"

namespace lmt::supervisor {

/// idl AckState, in the same order.
enum class AckState { accepted, in_progress, complete, rejected, failed, timeout, superseded };
/// COMPLETE, REJECTED, FAILED, TIMEOUT, SUPERSEDED: the command's last answer.
bool is_final(AckState s);
const char* ack_state_name(AckState s);  ///< ACCEPTED, IN_PROGRESS, ...

struct Ack {
  std::string command_id;
  std::string sender;           ///< who sent the command (CommandAck.sender)
  AckState state = AckState::accepted;
  std::string reason;           ///< for a person: what was wrong, what would work
  double expected_duration_s = 0;
  std::string operator_name;    ///< the operator the command named (CommandAck.operator_name)
};

class CommandDesk {
 public:
  /// A handler gets the command's JSON args; throwing ConfigError rejects the command (nothing
  /// changed), any other exception fails it.
  using Handler = std::function<void(const Json& args)>;
  /// A long command: the handler validates and starts it and returns its expected duration (s);
  /// the desk answers ACCEPTED and IN_PROGRESS, and the owner answers COMPLETE or FAILED later
  /// with ack(). A handler that throws after its owner answered it finally is not answered again.
  using LongHandler = std::function<double(const std::string& id, const Json& args)>;
  using AckSink = std::function<void(const Ack&)>;

  /// The ids of the last kRememberedIds commands, and at most of those of the last kRememberFor_ns,
  /// are remembered to refuse a reuse. Ten minutes is far longer than any client waits for an
  /// answer (lmtctl: its --timeout plus the expected duration; a slew takes at most a few minutes),
  /// and an id is unique per sender (client::new_command_id), so no honest client reuses one.
  static constexpr std::size_t kRememberedIds = 10000;
  static constexpr std::int64_t kRememberFor_ns = 600 * kNsPerSecond;
  /// The sender of a scenario's own timeline commands (lmt-sim, and the daemons in a scenario).
  static constexpr const char* kTimeline = "timeline";
  /// Longer ids and arguments are refused before anything else is looked at.
  static constexpr std::size_t kMaxIdBytes = 256;
  static constexpr std::size_t kMaxArgsBytes = 64 * 1024;

  /// `clock`: the system's one clock (sim time in sim modes), which ages the ids seen.
  CommandDesk(AckSink sink, const Clock& clock) : sink_(std::move(sink)), clock_(clock) {}
  void own(const std::string& name, Handler h);
  void own_long(const std::string& name, LongHandler h);
  bool owns(const std::string& name) const;
  /// Validates the id and the JSON text, then calls the command's handler and answers it, each
  /// ack to `sender` (the GUID of the command's writer, or kTimeline). A name this desk does not
  /// own is ignored (another daemon owns it).
  /// `operator_name`: who the command names as its operator (OperatorCommand.operator_name),
  /// echoed in every ack of it and named in its log lines; "" : not named.
  void handle(const std::string& id, const std::string& sender, const std::string& name,
              const std::string& args_text, const std::string& operator_name = {});
  /// The later answer of a long command, to the sender of that command.
  void ack(const std::string& id, AckState state, const std::string& reason, double expected_s = 0);

  /// Whether `id` is still remembered (a command with it would be refused).
  bool remembers(const std::string& id) const { return seen_.count(id) != 0 || open_.count(id) != 0; }
  std::size_t remembered() const { return seen_.size(); }
  /// The operator of the command whose handler runs now ("" outside a handler, or not named):
  /// what a handler that records who did something (ack_alarm) names.
  const std::string& current_operator() const { return current_operator_; }
  /// How a log line names an operator: the name, or "(unnamed)".
  /// A command naming an operator not of lmt::valid_operator_name's form is refused.
  static std::string operator_label(const std::string& operator_name);

 private:
  struct Seen {
    std::string sender, operator_name;
    TimeNs at = 0;
  };
  struct Open {
    std::string sender, operator_name;
  };
  /// Forgets the ids beyond the count and older than the time bound.
  void forget_old(TimeNs now);
  void answer(const std::string& id, const std::string& sender, const std::string& operator_name, AckState state,
              const std::string& reason, double expected_s = 0);

  AckSink sink_;
  const Clock& clock_;
  std::map<std::string, Handler> handlers_;
  std::map<std::string, LongHandler> long_handlers_;
  std::unordered_map<std::string, Seen> seen_;
  std::deque<std::string> seen_order_;  ///< the ids of seen_, oldest first
  /// Long commands not finally answered yet: id -> its sender. An owner has at most a few (a new
  /// motion supersedes the last one, answered SUPERSEDED), so this stays small.
  std::unordered_map<std::string, Open> open_;
  std::string current_operator_;
};

}  // namespace lmt::supervisor
