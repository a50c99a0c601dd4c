// lmt-mirror-controller: the mirror controller component alone in its process
// (service::run_components).
#include "services/mirror-controller/component.hpp"

int main(int argc, char** argv) {
  return lmt::service::run_components("lmt-mirror-controller", {lmt::daemons::mirror_controller_component()}, 1, argc,
                                      argv);
}
