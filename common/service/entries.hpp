#pragma once
// The loop daemons' entry points, for their own main() and for lmt-drive (services/drive), which
// runs them co-located in one process: the plant, and the axis and mirror controllers, as a
// drive and its controllers on one real-time host, on the same topics (Cyclone delivers within
// the process). Each parses its own command line (run_main) and stops on `shutdown`.
#include "service/daemon.hpp"

namespace lmt::daemons {

int plant_main(int argc, char** argv, service::ShutdownSignal& shutdown);
int axis_controller_main(int argc, char** argv, service::ShutdownSignal& shutdown);
int mirror_controller_main(int argc, char** argv, service::ShutdownSignal& shutdown);

}  // namespace lmt::daemons
