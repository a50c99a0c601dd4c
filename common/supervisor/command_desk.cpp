#include "supervisor/command_desk.hpp"

#include <spdlog/spdlog.h>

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
  }
  return "?";
}

void CommandDesk::own(const std::string& name, Handler h) { handlers_[name] = std::move(h); }

void CommandDesk::own_long(const std::string& name, LongHandler h) { long_handlers_[name] = std::move(h); }

bool CommandDesk::owns(const std::string& name) const {
  return handlers_.count(name) != 0 || long_handlers_.count(name) != 0;
}

void CommandDesk::ack(const std::string& id, AckState state, const std::string& reason, double expected_s) {
  sink_(Ack{id, state, reason, expected_s});
}

bool CommandDesk::remember(const std::string& id) {
  if (!seen_.insert(id).second) return false;
  seen_order_.push_back(id);
  if (seen_order_.size() > kRememberedIds) {
    seen_.erase(seen_order_.front());
    seen_order_.pop_front();
  }
  return true;
}

void CommandDesk::handle(const std::string& id, const std::string& name, const std::string& args_text) {
  if (!owns(name)) return;
  if (id.empty()) {
    ack(id, AckState::rejected, "command_id: empty; every command needs a unique id");
    return;
  }
  if (id.size() > kMaxIdBytes) {
    ack(id.substr(0, kMaxIdBytes), AckState::rejected,
        fmt::format("command_id: {} bytes; allowed 1 to {}", id.size(), kMaxIdBytes));
    return;
  }
  if (!remember(id)) {
    ack(id, AckState::rejected, "command_id '" + id + "': duplicate; this id was already used");
    spdlog::warn("{} {}: rejected, duplicate command id", name, id);
    return;
  }
  if (args_text.size() > kMaxArgsBytes) {
    ack(id, AckState::rejected, fmt::format("{} arguments: {} bytes; allowed at most {}", name, args_text.size(),
                                            kMaxArgsBytes));
    spdlog::warn("{} {}: rejected, {} bytes of arguments", name, id, args_text.size());
    return;
  }
  try {
    const Json args = args_text.empty() ? Json::object() : parse_json_text(args_text, name + " arguments");
    if (!args.is_object()) throw ConfigError(name + " arguments: expected a JSON object");
    if (auto it = long_handlers_.find(name); it != long_handlers_.end()) {
      const double expected_s = it->second(id, args);
      ack(id, AckState::accepted, "", expected_s);
      ack(id, AckState::in_progress, "", expected_s);
      spdlog::info("{} {} {}: in progress, expected {:.1f} s", name, id, bounded(args_text), expected_s);
      return;
    }
    handlers_.at(name)(args);
    ack(id, AckState::accepted, "");
    ack(id, AckState::complete, "");
    spdlog::info("{} {} {}: complete", name, id, bounded(args_text));
  } catch (const ConfigError& e) {
    ack(id, AckState::rejected, e.what());
    spdlog::warn("{} {} {}: rejected: {}", name, id, bounded(args_text), bounded(e.what(), 1000));
  } catch (const std::exception& e) {
    ack(id, AckState::failed, e.what());
    spdlog::error("{} {} {}: failed: {}", name, id, bounded(args_text), bounded(e.what(), 1000));
  }
}

}  // namespace lmt::supervisor
