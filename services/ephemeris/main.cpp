// lmt-ephemeris: the ephemeris component alone in its process
// (service::run_components).
#include "services/ephemeris/component.hpp"

int main(int argc, char** argv) {
  return lmt::service::run_components("lmt-ephemeris", {lmt::daemons::ephemeris_component()}, 1, argc, argv);
}
