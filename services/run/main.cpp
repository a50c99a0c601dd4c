// lmt-run: any of the loop daemons' components in one process, by name (the component runner,
// service/component.hpp):
//
//   lmt-run NAME ARGS [-- NAME ARGS ...]
//
// NAME is plant, axis-controller, mirror-controller, ephemeris or recorder; ARGS are that
// daemon's own flags. `lmt-drive P -- A -- M` is `lmt-run plant P -- axis-controller A --
// mirror-controller M`; a fleet's ephemerides may share one process (`lmt-run ephemeris
// --mount-id lmt1 -- ephemeris --mount-id lmt2`). Secured, the parts authenticate as one
// identity: the one they name, else the daemon's own when all are one kind, else `drive`.
#include "plant/daemon/component.hpp"
#include "services/axis-controller/component.hpp"
#include "services/ephemeris/component.hpp"
#include "services/mirror-controller/component.hpp"
#include "services/telemetry/component.hpp"

int main(int argc, char** argv) {
  using namespace lmt::daemons;
  return lmt::service::run_named_components("lmt-run",
                                            {{"plant", plant_component},
                                             {"axis-controller", axis_controller_component},
                                             {"mirror-controller", mirror_controller_component},
                                             {"ephemeris", ephemeris_component},
                                             {"recorder", recorder_component}},
                                            argc, argv);
}
