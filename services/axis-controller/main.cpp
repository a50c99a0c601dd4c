// lmt-axis-controller: the axis controller component alone in its process
// (service::run_components).
#include "services/axis-controller/component.hpp"

int main(int argc, char** argv) {
  return lmt::service::run_components("lmt-axis-controller", {lmt::daemons::axis_controller_component()}, 1, argc,
                                      argv);
}
