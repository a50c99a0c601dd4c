// lmt-drive: the plant and its controllers co-located in one process, as a drive and its
// controllers on one real-time host (issue 11): one configuration of the component runner
// (service/component.hpp),
//
//   lmt-drive PLANT_ARGS -- AXIS_CONTROLLER_ARGS [-- MIRROR_CONTROLLER_ARGS]
//
// Each part is that daemon's own command line (lmt-plant, lmt-axis-controller,
// lmt-mirror-controller; the same flags, --domain and --mode in each), run on its own thread.
// They talk on the same topics as apart; Cyclone delivers between them within the process, on
// the writer's thread: the plant's dds_write of a state runs the controller's answer (its
// data-available listener) and the answer's write the plant's listener (service::LoopGuard
// keeps that from recursing or deadlocking). SIGTERM / SIGINT stop all of them; when one ends
// with an error the others are stopped too, and the exit status is the first non-zero one.
// Secured (--keystore in the parts), the process authenticates as one identity, `drive` unless
// the parts name another: the parts must agree on --keystore and --identity.
#include "plant/daemon/component.hpp"
#include "services/axis-controller/component.hpp"
#include "services/mirror-controller/component.hpp"

int main(int argc, char** argv) {
  using namespace lmt::daemons;
  return lmt::service::run_components(
      "lmt-drive", {plant_component(), axis_controller_component(), mirror_controller_component()}, 2, argc, argv);
}
