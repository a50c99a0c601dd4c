// lmt-plant: the plant component alone in its process
// (service::run_components).
#include "plant/daemon/component.hpp"

int main(int argc, char** argv) {
  return lmt::service::run_components("lmt-plant", {lmt::daemons::plant_component()}, 1, argc, argv);
}
