#include "supervisor/alarms.hpp"

#include <algorithm>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "util/config.hpp"

namespace lmt::supervisor {
namespace {

constexpr const char* kAxis = "lmt-axis-controller";
constexpr const char* kPlant = "lmt-plant";

/// A return: an INFO Event of (source, code) clears the alarms of that source named in `clears`;
/// with `latched`, every latched fault of that source (a condition that is an ERROR) too.
struct Return {
  const char* source;
  const char* code;
  std::vector<const char*> clears;
  bool latched = false;
};

const std::vector<Return>& returns() {
  static const std::vector<Return> r = {
      {kAxis, "plant_back", {"plant_lost"}},
      {kAxis, "reference_back", {"reference_lost"}},
      {kAxis, "track_resumed", {"reference_lost"}},
      {kAxis, "rearmed", {"estop_latched"}, true},
      {kPlant, "rearmed", {}, true},
      {"lmt-ephemeris", "weather_back", {"weather_stale"}},
  };
  return r;
}

}  // namespace

/// The supervisor's ERRORs that latch FAULT (axis_supervisor.cpp: each enters State::fault).
const std::vector<std::string>& axis_latches() {
  static const std::vector<std::string> v = {"soft_limit", "stall_fault", "state_jump", "plant_not_released",
                                             "illegal_transition"};
  return v;
}

bool AlarmBoard::is_condition(const std::string& source, const std::string& code, int severity) {
  for (const Return& r : returns())
    if (source == r.source && std::find(r.clears.begin(), r.clears.end(), code) != r.clears.end()) return true;
  if (severity >= bus::kEventError && source == kAxis)
    return std::find(axis_latches().begin(), axis_latches().end(), code) != axis_latches().end();
  // The plant's trips (its interlock's ERRORs), all latched until a re-arm; not the mirror's.
  return severity >= bus::kEventError && source == kPlant && code != "mirror_watchdog";
}

void AlarmBoard::clear(bus::Alarm& a, const std::string& why, TimeNs now, Change& c) {
  a.active = false;
  a.cleared_by = why;
  a.t_ns = now;
  if (a.acknowledged) {
    c.removed.push_back(a);
    alarms_.erase({a.source, a.code});
  } else {
    c.changed.push_back(a);
  }
}

AlarmBoard::Change AlarmBoard::event(const bus::Event& e, TimeNs now) {
  Change c;
  if (e.mount_id != mount_id_ || e.source.empty() || e.code.empty()) return c;
  const TimeNs at = e.t_ns > 0 ? e.t_ns : now;
  if (e.severity <= bus::kEventInfo) {
    // Its own return, and the returns it names.
    std::vector<Key> cleared;
    if (auto it = alarms_.find({e.source, e.code}); it != alarms_.end() && it->second.active) cleared.push_back(it->first);
    for (const Return& r : returns()) {
      if (e.source != r.source || e.code != r.code) continue;
      for (auto& [k, a] : alarms_) {
        if (k.first != e.source || !a.active) continue;
        const bool named = std::find(r.clears.begin(), r.clears.end(), k.second) != r.clears.end();
        if (named || (r.latched && a.severity >= bus::kEventError && is_condition(k.first, k.second, a.severity)))
          cleared.push_back(k);
      }
    }
    for (const Key& k : cleared)
      if (auto it = alarms_.find(k); it != alarms_.end() && it->second.active)
        clear(it->second, e.code + ": " + e.text, at, c);
    return c;
  }
  const Key key{e.source, e.code};
  auto it = alarms_.find(key);
  if (it == alarms_.end()) {
    if (alarms_.size() >= kMaxAlarms) {
      // The oldest cleared alarm makes room; with every one active, the new one is not listed.
      auto oldest = alarms_.end();
      for (auto j = alarms_.begin(); j != alarms_.end(); ++j)
        if (!j->second.active && (oldest == alarms_.end() || j->second.t_ns < oldest->second.t_ns)) oldest = j;
      if (oldest == alarms_.end()) {
        if (dropped_++ % 100 == 0)
          spdlog::warn("alarm {} {} of {} not listed: {} alarms, every one active ({} not listed so far)", e.source,
                       e.code, mount_id_, kMaxAlarms, dropped_);
        return c;
      }
      c.removed.push_back(oldest->second);
      alarms_.erase(oldest);
    }
    bus::Alarm a;
    a.mount_id = mount_id_;
    a.source = e.source;
    a.code = e.code;
    a.raised_t_ns = at;
    it = alarms_.emplace(key, std::move(a)).first;
  }
  bus::Alarm& a = it->second;
  const bool was_cleared = !a.active;
  a.t_ns = at;
  a.severity = e.severity;
  a.text = e.text;
  ++a.count;
  if (is_condition(e.source, e.code, e.severity)) {
    a.active = true;
    a.cleared_by.clear();
    if (was_cleared) a.acknowledged = false;  // it came back: to be acknowledged again
  } else {
    a.active = false;
    a.cleared_by = "momentary: a notice, with nothing to return";
    if (a.count > 1) a.acknowledged = false;  // it happened again
  }
  if (!a.acknowledged) {
    a.acknowledged_by.clear();
    a.acknowledged_t_ns = 0;
  }
  c.changed.push_back(a);
  return c;
}

AlarmBoard::Change AlarmBoard::acknowledge(const std::string& source, const std::string& code, const std::string& who,
                                           TimeNs now) {
  if (source.empty()) throw ConfigError("ack_alarm.source: empty; the daemon whose Event raised the alarm");
  if (code.empty()) throw ConfigError("ack_alarm.code: empty; the alarm's code");
  auto it = alarms_.find({source, code});
  if (it == alarms_.end()) {
    std::string listed;
    for (const auto& [k, a] : alarms_) listed += (listed.empty() ? "" : ", ") + k.first + " " + k.second;
    throw ConfigError(fmt::format("ack_alarm: no alarm {} {} on {} (listed: {})", source, code, mount_id_,
                                  listed.empty() ? "none" : listed));
  }
  Change c;
  bus::Alarm& a = it->second;
  if (a.acknowledged) return c;  // acknowledged already: nothing changes
  a.acknowledged = true;
  a.acknowledged_by = who;
  a.acknowledged_t_ns = now;
  a.t_ns = now;
  if (!a.active) {
    c.removed.push_back(a);
    alarms_.erase(it);
  } else {
    c.changed.push_back(a);
  }
  return c;
}

}  // namespace lmt::supervisor
