#include "supervisor/command_desk.hpp"

#include <spdlog/spdlog.h>

#include "vocab/operator_name.hpp"

#include "util/log.hpp"

namespace lmt::supervisor {

const char* ack_state_name(AckState s) {
  switch (s) {
    case AckState::accepted: return "ACCEPTED";
    case AckState::in_progress: return "IN_PROGRESS";
    case AckState::complete: return "COMPLETE";
    case AckState::rejected: return "REJECTED";
    case AckState::failed: return "FAILED";
    case AckState::timeout: return "TIMEOUT";
    case AckState::superseded: return "SUPERSEDED";
  }
  return "?";
}

bool is_final(AckState s) { return s != AckState::accepted && s != AckState::in_progress; }

void CommandDesk::own(const std::string& name, Handler h) { handlers_[name] = std::move(h); }

void CommandDesk::own_long(const std::string& name, LongHandler h) { long_handlers_[name] = std::move(h); }

bool CommandDesk::owns(const std::string& name) const {
  return handlers_.count(name) != 0 || long_handlers_.count(name) != 0;
}

std::string CommandDesk::operator_label(const std::string& operator_name) {
  if (operator_name.empty()) return "(unnamed)";
  return valid_operator_name(operator_name) ? operator_name : "(not an operator's name)";
}

void CommandDesk::answer(const std::string& id, const std::string& sender, const std::string& operator_name,
                         AckState state, const std::string& reason, double expected_s) {
  sink_(Ack{id, sender, state, reason, expected_s, operator_name});
}

void CommandDesk::ack(const std::string& id, AckState state, const std::string& reason, double expected_s) {
  Open who;
  if (auto it = open_.find(id); it != open_.end()) {
    who = it->second;
    if (is_final(state)) open_.erase(it);
  } else if (auto s = seen_.find(id); s != seen_.end()) {
    who = Open{s->second.sender, s->second.operator_name};
  }
  answer(id, who.sender, who.operator_name, state, reason, expected_s);
}

void CommandDesk::forget_old(TimeNs now) {
  while (!seen_order_.empty()) {
    const auto it = seen_.find(seen_order_.front());
    if (seen_order_.size() <= kRememberedIds && now - it->second.at <= kRememberFor_ns) break;
    seen_.erase(it);
    seen_order_.pop_front();
  }
}

void CommandDesk::handle(const std::string& id, const std::string& sender, const std::string& name,
                         const std::string& args_text, const std::string& operator_name) {
  if (!owns(name)) return;
  auto refuse = [&](const std::string& ack_id, const std::string& reason) {
    answer(ack_id, sender, operator_name, AckState::rejected, reason);
  };
  const std::string by = operator_label(operator_name);
  if (id.empty()) {
    refuse(id, "command_id: empty; every command needs a unique id");
    return;
  }
  // The name goes into log lines, Events and the alarm list: the form lmtctl and lmt-web check
  // (client::check_operator_name), or none.
  if (!operator_name.empty() && !lmt::valid_operator_name(operator_name)) {
    answer(id.substr(0, kMaxIdBytes), sender, "", AckState::rejected,
           "operator_name: not an operator's name: 1 to 64 characters of A-Z a-z 0-9 . _ @ - (or none)");
    spdlog::warn("{} {}: rejected, an operator_name not of the form", bounded(name, 64), bounded(id, 64));
    return;
  }
  if (id.size() > kMaxIdBytes) {
    refuse(id.substr(0, kMaxIdBytes), fmt::format("command_id: {} bytes; allowed 1 to {}", id.size(), kMaxIdBytes));
    return;
  }
  const TimeNs now = clock_.now();
  forget_old(now);
  if (auto it = seen_.find(id); it != seen_.end() || open_.count(id) != 0) {
    const std::string& first = it != seen_.end() ? it->second.sender : open_.at(id).sender;
    const char* whose = first == sender ? "this sender" : "another sender";
    refuse(id, fmt::format("command_id '{}' already used (by {}); send each command under a new id", id, whose));
    spdlog::warn("{} {} by {}: rejected, command id already used by {}; sent again by {}", name, id, by,
                 bounded(first, 64), bounded(sender, 64));
    return;
  }
  seen_.emplace(id, Seen{sender, operator_name, now});
  seen_order_.push_back(id);
  forget_old(now);
  if (args_text.size() > kMaxArgsBytes) {
    refuse(id, fmt::format("{} arguments: {} bytes; allowed at most {}", name, args_text.size(), kMaxArgsBytes));
    spdlog::warn("{} {} by {}: rejected, {} bytes of arguments", name, id, by, args_text.size());
    return;
  }
  auto ack = [&](AckState state, const std::string& reason, double expected_s = 0) {
    answer(id, sender, operator_name, state, reason, expected_s);
  };
  // The handler may ask who commands (current_operator); it is "" again however the handler ends.
  struct Current {
    std::string& slot;
    ~Current() { slot.clear(); }
  } current{current_operator_};
  current_operator_ = operator_name;
  try {
    const Json args = args_text.empty() ? Json::object() : parse_json_text(args_text, name + " arguments");
    if (!args.is_object()) throw ConfigError(name + " arguments: expected a JSON object");
    if (auto it = long_handlers_.find(name); it != long_handlers_.end()) {
      open_.emplace(id, Open{sender, operator_name});  // its later answers go to its sender, however long it lasts
      double expected_s = 0;
      try {
        expected_s = it->second(id, args);
      } catch (const std::exception& e) {
        if (open_.erase(id) == 0) {  // its owner gave it its final answer already (ack()): that one stands
          spdlog::error("{} {} by {} {}: failed after its final answer: {}", name, id, by, bounded(args_text),
                        bounded(e.what(), 1000));
          return;
        }
        throw;
      } catch (...) {
        open_.erase(id);
        throw;
      }
      ack(AckState::accepted, "", expected_s);
      ack(AckState::in_progress, "", expected_s);
      spdlog::info("{} {} by {} {}: in progress, expected {:.1f} s", name, id, by, bounded(args_text), expected_s);
      return;
    }
    handlers_.at(name)(args);
    ack(AckState::accepted, "");
    ack(AckState::complete, "");
    spdlog::info("{} {} by {} {}: complete", name, id, by, bounded(args_text));
  } catch (const ConfigError& e) {
    ack(AckState::rejected, e.what());
    spdlog::warn("{} {} by {} {}: rejected: {}", name, id, by, bounded(args_text), bounded(e.what(), 1000));
  } catch (const std::exception& e) {
    ack(AckState::failed, e.what());
    spdlog::error("{} {} by {} {}: failed: {}", name, id, by, bounded(args_text), bounded(e.what(), 1000));
  }
}

}  // namespace lmt::supervisor
