#pragma once
// The client's views (client/format.hpp) of the DDS samples it receives, copied out of the loans:
// lmtctl and lmt-web read ControllerStatus, AxisState, MirrorStatus, Event, CommandAck and
// RecorderHealth alike.
#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "client/format.hpp"
#include "lmt.h"

namespace lmt::client {

StatusView status_view(const lmt_ControllerStatus& s);
AxisView axis_view(const lmt_AxisState& s);
MirrorView mirror_view(const lmt_MirrorStatus& s);
ClockView clock_view(const lmt_SimClock& s);
EventView event_view(const lmt_Event& e);
EventView event_view(const lmt_EventMark& m);
AckView ack_view(const lmt_CommandAck& a);
/// age_s 0: RecorderBoard sets it.
RecorderView recorder_view(const lmt_RecorderHealth& h);

/// The latest RecorderHealth of each recorder heard, for a status print (lmtctl, lmt-web): feed it
/// every sample taken from a RecorderHealth reader, with the monotonic time it arrived.
class RecorderBoard {
 public:
  void update(const lmt_RecorderHealth& h, std::int64_t monotonic_ns);
  /// Every recorder heard, by name, with its age as of `monotonic_ns`.
  std::vector<RecorderView> views(std::int64_t monotonic_ns) const;
  bool empty() const { return latest_.empty(); }

 private:
  std::map<std::string, std::pair<RecorderView, std::int64_t>> latest_;
};

/// "<prefix><host>-<pid>-<monotonic ns>-<counter>": unique across processes and restarts
/// (lmtctl: no prefix; lmt-web "web-"; the INDI driver "indi-").
std::string new_command_id(const std::string& prefix = {});

/// A command this client sent: its mount, its id, and the GUID of the OperatorCommand writer it
/// went out on (dds::guid_of), which its owner echoes as CommandAck.sender.
struct SentCommand {
  std::string mount_id, command_id, sender;
  /// Whether `a` answers this command. Acks match on (command id, sender), on this mount: when
  /// another client reuses the id, its owner refuses that one and says so to that sender, and
  /// that REJECTED is never taken for this command's answer.
  bool answered_by(const lmt_CommandAck& a) const;
  /// An ack of this id on this mount to another sender: someone reused this command's id.
  bool reused_by_another(const lmt_CommandAck& a) const;
};

/// A char* member of a sample as a string ("" for null).
inline std::string str_or_empty(const char* s) { return s ? s : ""; }

}  // namespace lmt::client
