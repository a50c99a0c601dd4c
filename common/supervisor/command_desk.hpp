#pragma once
// Operator commands on the owner's side, without transport, in Rubin's acknowledgement model
// (DESIGN.md §4): every command has a unique id; its owner answers ACCEPTED then COMPLETE, or
// REJECTED / FAILED with a reason a person can act on. A handler validates everything before it
// changes anything, so a rejected command changes nothing. One handler per command name, in the
// ts_salobj style (do_<command>). service::CommandPort carries it on DDS; lmt-sim feeds it a
// scenario's timeline.
#include <cstddef>
#include <cstdint>
#include <deque>
#include <functional>
#include <map>
#include <string>
#include <unordered_set>

#include "util/config.hpp"

namespace lmt::supervisor {

/// idl AckState, in the same order.
enum class AckState { accepted, in_progress, complete, rejected, failed, timeout };
const char* ack_state_name(AckState s);  ///< ACCEPTED, IN_PROGRESS, ...

struct Ack {
  std::string command_id;
  AckState state = AckState::accepted;
  std::string reason;           ///< for a person: what was wrong, what would work
  double expected_duration_s = 0;
};

class CommandDesk {
 public:
  /// A handler gets the command's JSON args; throwing ConfigError rejects the command (nothing
  /// changed), any other exception fails it.
  using Handler = std::function<void(const Json& args)>;
  /// A long command: the handler validates and starts it and returns its expected duration (s);
  /// the desk answers ACCEPTED and IN_PROGRESS, and the owner answers COMPLETE or FAILED later
  /// with ack().
  using LongHandler = std::function<double(const std::string& id, const Json& args)>;
  using AckSink = std::function<void(const Ack&)>;

  /// The ids of the last kRememberedIds commands are remembered to refuse a duplicate.
  static constexpr std::size_t kRememberedIds = 10000;
  /// Longer ids and arguments are refused before anything else is looked at.
  static constexpr std::size_t kMaxIdBytes = 256;
  static constexpr std::size_t kMaxArgsBytes = 64 * 1024;

  explicit CommandDesk(AckSink sink) : sink_(std::move(sink)) {}
  void own(const std::string& name, Handler h);
  void own_long(const std::string& name, LongHandler h);
  bool owns(const std::string& name) const;
  /// Validates the id and the JSON text, then calls the command's handler and answers it.
  /// A name this desk does not own is ignored (another daemon owns it).
  void handle(const std::string& id, const std::string& name, const std::string& args_text);
  /// The later answer of a long command.
  void ack(const std::string& id, AckState state, const std::string& reason, double expected_s = 0);

 private:
  bool remember(const std::string& id);

  AckSink sink_;
  std::map<std::string, Handler> handlers_;
  std::map<std::string, LongHandler> long_handlers_;
  std::unordered_set<std::string> seen_;
  std::deque<std::string> seen_order_;
};

}  // namespace lmt::supervisor
