#pragma once
// A mount's alarm list, kept by its axis controller from the Events of every daemon of the mount
// and published as AlarmState (idl/lmt.idl), in the manner of ISA-18.2 (ANSI/ISA-18.2-2016,
// "Management of Alarm Systems for the Process Industries", the alarm states): an alarm is
// active or returned to normal (cleared), and acknowledged or not; it leaves the list once it is
// both cleared and acknowledged. Transport-free: lmt-axis-controller feeds it and publishes what
// changed.
//
// The rules, on Events (source = the daemon, code = the Event's code):
// * A WARNING or ERROR Event raises the alarm (source, code), or raises it again (count + 1, its
//   latest text and severity; an acknowledged one is unacknowledged again only if it had cleared).
// * Conditions, which stay active until their return: an alarm that a return below names, the
//   ERRORs of lmt-axis-controller that latch FAULT (soft_limit, stall_fault, state_jump,
//   plant_not_released, illegal_transition), every ERROR of lmt-plant's axes (its interlock's
//   trips), and estop_latched.
//   Any other alarm is momentary: a notice of something that happened, listed cleared at once,
//   until acknowledged. (The mirror's latch, mirror_watchdog, is momentary here: its release
//   has no Event; MirrorStatus shows the latch.)
// * Returns: a later INFO Event of the same source and code; plant_back (plant_lost);
//   reference_back and track_resumed (reference_lost); weather_back (weather_stale); the axis
//   controller's `rearmed` (its latched faults and estop_latched: an operator's reset, or a
//   command that re-arms a FAULT); the plant's `rearmed` (its latched trips).
// * ack_alarm (source, code) by an operator acknowledges a listed alarm; an alarm not listed is
//   refused, naming the ones that are.
#include <cstddef>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include "bus/types.hpp"
#include "util/time.hpp"

namespace lmt::supervisor {

class AlarmBoard {
 public:
  /// At most this many alarms are listed; a new one beyond it takes the place of the oldest
  /// cleared one, else it is not listed (counted in dropped()).
  static constexpr std::size_t kMaxAlarms = 64;

  /// What a call changed: alarms to publish, and alarms that left the list (to dispose).
  struct Change {
    std::vector<bus::Alarm> changed, removed;
    bool empty() const { return changed.empty() && removed.empty(); }
  };

  explicit AlarmBoard(std::string mount_id) : mount_id_(std::move(mount_id)) {}

  /// An Event of this mount (another mount's is ignored). `now`: the stack's clock.
  Change event(const bus::Event& e, TimeNs now);
  /// ack_alarm: acknowledges the listed alarm (source, code) by `who`; ConfigError naming the
  /// alarms listed when it is not one, or naming the field when source or code is empty.
  Change acknowledge(const std::string& source, const std::string& code, const std::string& who, TimeNs now);

  /// The listed alarms, by (source, code).
  const std::map<std::pair<std::string, std::string>, bus::Alarm>& alarms() const { return alarms_; }
  std::size_t dropped() const { return dropped_; }

  /// Whether an alarm of (source, code) stays active until a return (a condition), or is
  /// momentary.
  static bool is_condition(const std::string& source, const std::string& code, int severity);

 private:
  using Key = std::pair<std::string, std::string>;
  void clear(bus::Alarm& a, const std::string& why, TimeNs now, Change& c);

  std::string mount_id_;
  std::map<Key, bus::Alarm> alarms_;
  std::size_t dropped_ = 0;
};

}  // namespace lmt::supervisor
