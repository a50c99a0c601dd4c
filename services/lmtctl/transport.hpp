#pragma once
// lmtctl's transport: one DDS participant on the domain, the mount's status (ControllerStatus,
// AxisState, SimClock, MirrorStatus), its Events, and OperatorCommand sent with its CommandAcks
// collected (Rubin's acknowledgement model). What it prints comes from client/format.hpp.
// --timeout bounds each wait: for a status, for a matched OperatorCommand reader, and for the
// final ack (extended by the expected_duration_s an ACCEPTED / IN_PROGRESS ack announces).
#include "client/command.hpp"
#include "service/daemon.hpp"

namespace lmt::lmtctl {

/// Runs the plan; returns the exit status (client::kExit*). A signal (SIGINT/SIGTERM) wakes every
/// wait through on_signal().
int execute(const client::Plan& plan, const client::Options& o, service::ShutdownSignal& shutdown);
/// For the signal thread: triggers the running execute()'s stop guard.
void on_signal();

}  // namespace lmt::lmtctl
