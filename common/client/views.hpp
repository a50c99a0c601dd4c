#pragma once
// The plain views of client/format.hpp filled from the IDL's samples (lmt.h), and a unique
// command id: what every client of the stack (lmtctl, the INDI driver) copies out of a DDS loan
// and sends. No DDS entity here.
#include <string>

#include "client/format.hpp"
#include "lmt.h"

namespace lmt::client {

StatusView view_of(const lmt_ControllerStatus& s);
AxisView view_of(const lmt_AxisState& s);
MirrorView view_of(const lmt_MirrorStatus& s);
ClockView view_of(const lmt_SimClock& s);
EventView view_of(const lmt_Event& e);
AckView view_of(const lmt_CommandAck& a);

/// "<host>-<pid>-<monotonic ns>-<counter>": unique across processes and restarts.
std::string new_command_id();

}  // namespace lmt::client
