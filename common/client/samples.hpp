#pragma once
// The client's views (client/format.hpp) of the DDS samples it receives, copied out of the loans:
// lmtctl and lmt-web read ControllerStatus, AxisState, MirrorStatus, Event and CommandAck alike.
#include <string>

#include "client/format.hpp"
#include "lmt.h"

namespace lmt::client {

StatusView status_view(const lmt_ControllerStatus& s);
AxisView axis_view(const lmt_AxisState& s);
MirrorView mirror_view(const lmt_MirrorStatus& s);
ClockView clock_view(const lmt_SimClock& s);
EventView event_view(const lmt_Event& e);
AckView ack_view(const lmt_CommandAck& a);

/// "<prefix><host>-<pid>-<monotonic ns>-<counter>": unique across processes and restarts
/// (lmtctl: no prefix; lmt-web "web-"; the INDI driver "indi-").
std::string new_command_id(const std::string& prefix = {});

/// A char* member of a sample as a string ("" for null).
inline std::string str_or_empty(const char* s) { return s ? s : ""; }

}  // namespace lmt::client
