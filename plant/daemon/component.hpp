#pragma once
// lmt-plant as a component (service/component.hpp): the simulated mount and its
// drive, run by lmt-plant alone and by lmt-drive beside the controllers
// (plant/daemon/plant_daemon.cpp).
#include "service/component.hpp"

namespace lmt::daemons {

service::ComponentSpec plant_component();

}  // namespace lmt::daemons
